//! JSON for the samples' floats that keeps every value, bit for bit.
//!
//! JSON has no NaN and no infinity, and serde_json writes both as `null`,
//! which reads back as nothing: a recording of a NaN fault could not be
//! read. The samples' float fields go through this module instead: a
//! finite value is a JSON number (serde_json's shortest representation,
//! which reads back bit for bit); a non-finite one is a string:
//! `"Infinity"`, `"-Infinity"`, `"NaN"` for the canonical quiet NaN
//! (`f64::NAN`, what the faults inject) and `"NaN:0x<16 hex digits>"` for
//! any other NaN, its bits. JavaScript's `Number()` reads the first three
//! (the Foxglove app shows them as such). Reading also takes `null` as the
//! canonical NaN: recordings made before this encoding wrote every NaN so.

use serde::de::{self, Visitor};
use serde::{Deserializer, Serializer};

/// The string of a non-finite `v` (`None` for a finite one).
pub fn non_finite(v: f64) -> Option<String> {
    if v.is_finite() {
        None
    } else if v == f64::INFINITY {
        Some("Infinity".into())
    } else if v == f64::NEG_INFINITY {
        Some("-Infinity".into())
    } else if v.to_bits() == f64::NAN.to_bits() {
        Some("NaN".into())
    } else {
        Some(format!("NaN:0x{:016x}", v.to_bits()))
    }
}

/// The value of a string [`non_finite`] wrote.
pub fn parse_non_finite(s: &str) -> Option<f64> {
    match s {
        "Infinity" => Some(f64::INFINITY),
        "-Infinity" => Some(f64::NEG_INFINITY),
        "NaN" => Some(f64::NAN),
        _ => {
            let hex = s.strip_prefix("NaN:0x")?;
            let v = f64::from_bits(u64::from_str_radix(hex, 16).ok()?);
            v.is_nan().then_some(v)
        }
    }
}

/// Serialises one float (`#[serde(with = "crate::json_float")]`).
pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
    match non_finite(*v) {
        Some(text) => s.serialize_str(&text),
        None => s.serialize_f64(*v),
    }
}

struct FloatVisitor;

impl Visitor<'_> for FloatVisitor {
    type Value = f64;
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("a number, or \"NaN\", \"Infinity\", \"-Infinity\" or \"NaN:0x<bits>\"")
    }
    fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
        Ok(v)
    }
    fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
        Ok(v as f64)
    }
    fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
        Ok(v as f64)
    }
    fn visit_str<E: de::Error>(self, v: &str) -> Result<f64, E> {
        parse_non_finite(v).ok_or_else(|| E::invalid_value(de::Unexpected::Str(v), &self))
    }
    fn visit_unit<E: de::Error>(self) -> Result<f64, E> {
        Ok(f64::NAN)
    }
    fn visit_none<E: de::Error>(self) -> Result<f64, E> {
        Ok(f64::NAN)
    }
}

/// Reads one float [`serialize`] wrote.
pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    d.deserialize_any(FloatVisitor)
}

/// The same for arrays of floats (`#[serde(with =
/// "crate::json_float::array")]`).
pub mod array {
    use serde::de::{self, SeqAccess, Visitor};
    use serde::ser::SerializeTuple;
    use serde::{Deserializer, Serializer};

    struct One(f64);

    impl serde::Serialize for One {
        fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            super::serialize(&self.0, s)
        }
    }

    impl<'de> serde::Deserialize<'de> for One {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            super::deserialize(d).map(One)
        }
    }

    /// Serialises `[f64; N]` as a JSON array.
    pub fn serialize<S: Serializer, const N: usize>(v: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for x in v {
            t.serialize_element(&One(*x))?;
        }
        t.end()
    }

    struct ArrayVisitor<const N: usize>;

    impl<'de, const N: usize> Visitor<'de> for ArrayVisitor<N> {
        type Value = [f64; N];
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "an array of {N} numbers")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[f64; N], A::Error> {
            let mut out = [0.0; N];
            for (i, slot) in out.iter_mut().enumerate() {
                *slot = seq
                    .next_element::<One>()?
                    .ok_or_else(|| de::Error::invalid_length(i, &self))?
                    .0;
            }
            if seq.next_element::<de::IgnoredAny>()?.is_some() {
                return Err(de::Error::invalid_length(N + 1, &self));
            }
            Ok(out)
        }
    }

    /// Reads `[f64; N]`.
    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[f64; N], D::Error> {
        d.deserialize_tuple(N, ArrayVisitor::<N>)
    }
}

#[cfg(test)]
mod tests {

    #[derive(serde::Serialize, serde::Deserialize, Debug)]
    struct S {
        #[serde(with = "crate::json_float")]
        x: f64,
        #[serde(with = "crate::json_float::array")]
        a: [f64; 5],
    }

    #[test]
    fn every_float_reads_back_bit_for_bit_and_the_json_stays_json() {
        let odd_nan = f64::from_bits(0xfff8_0000_0000_0123);
        let v = S {
            x: f64::NAN,
            a: [0.1 + 0.2, f64::INFINITY, f64::NEG_INFINITY, odd_nan, -0.0],
        };
        let text = serde_json::to_string(&v).unwrap();
        assert_eq!(
            text,
            r#"{"x":"NaN","a":[0.30000000000000004,"Infinity","-Infinity","NaN:0xfff8000000000123",-0.0]}"#
        );
        // Plain JSON: any parser takes it.
        let _: serde_json::Value = serde_json::from_str(&text).unwrap();
        let back: S = serde_json::from_str(&text).unwrap();
        assert_eq!(back.x.to_bits(), v.x.to_bits());
        for (b, a) in back.a.iter().zip(&v.a) {
            assert_eq!(b.to_bits(), a.to_bits());
        }
    }

    #[test]
    fn an_old_null_reads_as_nan_and_a_wrong_string_or_length_is_an_error() {
        let old: S = serde_json::from_str(r#"{"x":null,"a":[1,2,3,4,5]}"#).unwrap();
        assert!(old.x.is_nan());
        assert_eq!(old.a, [1.0, 2.0, 3.0, 4.0, 5.0]);
        let e = serde_json::from_str::<S>(r#"{"x":"nan","a":[1,2,3,4,5]}"#).unwrap_err();
        assert!(e.to_string().contains("\"NaN\""), "{e}");
        assert!(serde_json::from_str::<S>(r#"{"x":1,"a":[1,2,3,4]}"#).is_err());
        assert!(serde_json::from_str::<S>(r#"{"x":1,"a":[1,2,3,4,5,6]}"#).is_err());
        // A bit pattern that is no NaN is refused.
        assert!(
            serde_json::from_str::<S>(r#"{"x":"NaN:0x3ff0000000000000","a":[1,2,3,4,5]}"#).is_err()
        );
    }
}
