//! Checking user-supplied parameters.
//!
//! Every crate validates its own parameters after deserialisation and reports
//! a [`ParamError`] naming the full key (as the user writes it in the TOML
//! file), the value and what was expected.

use std::fmt;

/// A parameter with a value outside what it may physically hold.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    /// The full key, e.g. `vehicle.primary.lateral-stiffness-n-per-m`.
    pub key: String,
    /// The offending value, as text.
    pub value: String,
    /// What would have been accepted.
    pub expected: String,
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "`{}` = {} is out of range: expected {}",
            self.key, self.value, self.expected
        )
    }
}

impl std::error::Error for ParamError {}

/// Checks `min <= value <= max` (and that it is finite).
pub fn check_range(key: &str, value: f64, min: f64, max: f64) -> Result<(), ParamError> {
    if value.is_finite() && value >= min && value <= max {
        Ok(())
    } else {
        Err(ParamError {
            key: key.to_string(),
            value: format!("{value:?}"),
            expected: format!("a number from {min} to {max}"),
        })
    }
}

/// Checks `min < value <= max` (and that it is finite).
pub fn check_positive(key: &str, value: f64, max: f64) -> Result<(), ParamError> {
    if value.is_finite() && value > 0.0 && value <= max {
        Ok(())
    } else {
        Err(ParamError {
            key: key.to_string(),
            value: format!("{value:?}"),
            expected: format!("a number above 0 and at most {max}"),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn range_checks_name_the_key_and_reject_nan() {
        assert!(check_range("a.b", 1.0, 0.0, 2.0).is_ok());
        let e = check_range("a.b", 3.0, 0.0, 2.0).unwrap_err();
        assert_eq!(e.key, "a.b");
        assert!(e.to_string().contains("`a.b` = 3"));
        assert!(check_range("a.b", f64::NAN, 0.0, 2.0).is_err());
        assert!(check_positive("k", 0.0, 1.0).is_err());
        assert!(check_positive("k", 1.0, 1.0).is_ok());
    }
}
