//! `[envelope]`: the operating envelope the loop is judged over.

use serde::{Deserialize, Serialize};

/// The grid and what each point must meet (`[envelope]`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct EnvelopeConfig {
    /// Running speeds.
    pub speeds_kmh: Vec<f64>,
    /// Curve radii (straight track is always a point too).
    pub radii_m: Vec<f64>,
    /// Cant of every curve.
    pub cant_mm: f64,
    /// Points above this uncompensated lateral acceleration are left out.
    pub max_uncompensated_mps2: f64,
    /// Friction coefficients.
    pub friction: Vec<f64>,
    /// Conicities of the active bogie's wheels.
    pub conicities: Vec<f64>,
    /// Least gain margin at any phase crossover.
    pub min_gain_margin_db: f64,
    /// Least phase margin at any gain crossover.
    pub min_phase_margin_deg: f64,
    /// Least extra loop delay every crossover must stand.
    pub min_delay_margin_ms: f64,
    /// Least reference bandwidth (-3 dB of DC, strict).
    pub min_bandwidth_hz: f64,
    /// Highest resonance peak of the reference response.
    pub max_peak_db: f64,
    /// A wheel whose creep force uses more of its friction limit than this
    /// at the operating point leaves its actuator no authority.
    pub authority_utilisation: f64,
}

impl Default for EnvelopeConfig {
    fn default() -> Self {
        Self {
            speeds_kmh: vec![20.0, 40.0, 60.0, 75.0, 90.0],
            radii_m: vec![150.0, 300.0, 600.0],
            cant_mm: 150.0,
            max_uncompensated_mps2: 1.0,
            friction: vec![0.15, 0.3, 0.45],
            conicities: vec![0.1, 0.2, 0.3],
            min_gain_margin_db: 6.0,
            min_phase_margin_deg: 45.0,
            min_delay_margin_ms: 5.0,
            min_bandwidth_hz: 3.0,
            max_peak_db: 3.0,
            authority_utilisation: 0.95,
        }
    }
}

impl EnvelopeConfig {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), rt_core::param::ParamError> {
        use rt_core::param::check_range;
        let k = |n: &str| format!("{prefix}.{n}");
        for (name, list, lo, hi) in [
            ("speeds-kmh", &self.speeds_kmh, 5.0, 200.0),
            ("radii-m", &self.radii_m, 50.0, 1e5),
            ("friction", &self.friction, 0.02, 1.0),
            ("conicities", &self.conicities, 0.01, 0.6),
        ] {
            for (i, v) in list.iter().enumerate() {
                check_range(&format!("{prefix}.{name}[{i}]"), *v, lo, hi)?;
            }
        }
        check_range(&k("cant-mm"), self.cant_mm, 0.0, 200.0)?;
        check_range(
            &k("max-uncompensated-mps2"),
            self.max_uncompensated_mps2,
            0.0,
            5.0,
        )?;
        check_range(&k("min-gain-margin-db"), self.min_gain_margin_db, 0.0, 40.0)?;
        check_range(
            &k("min-phase-margin-deg"),
            self.min_phase_margin_deg,
            0.0,
            90.0,
        )?;
        check_range(
            &k("min-delay-margin-ms"),
            self.min_delay_margin_ms,
            0.0,
            1000.0,
        )?;
        check_range(&k("min-bandwidth-hz"), self.min_bandwidth_hz, 0.0, 100.0)?;
        check_range(&k("max-peak-db"), self.max_peak_db, 0.0, 40.0)?;
        check_range(
            &k("authority-utilisation"),
            self.authority_utilisation,
            0.1,
            1.0,
        )?;
        Ok(())
    }
}
