//! `[bench]`: what the benchmark's verdict asks of the loop.

use rt_core::param::{check_range, ParamError};
use serde::{Deserialize, Serialize};

/// `[bench]`: what the verdict asks for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct BenchConfig {
    /// The percentile of end-to-end latency the verdict is taken at.
    pub percentile: f64,
    /// The phase margin every loop crossover must keep with that delay.
    pub min_phase_margin_deg: f64,
    /// The frequency the design is judged at (phase lag, bandwidth).
    pub requirement_hz: f64,
    /// Length of one round of each measurement; `--duration` is split
    /// into rounds of at most this. Short rounds, many of them: the
    /// interval of the overhead ratio comes from the spread between rounds.
    pub round_s: f64,
    /// The stack's end-to-end p99 may be at most this many times the bare
    /// chain's (the stack's own overhead must be small): the upper bound of
    /// the ratio's interval is judged.
    pub max_overhead_ratio: f64,
    /// Bootstrap resamples of the rounds for the ratios' intervals.
    pub bootstrap_resamples: usize,
    /// The intervals' confidence.
    pub confidence: f64,
    /// Seed of the rounds' shuffled order and of the bootstrap.
    pub seed: u64,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            percentile: 99.9,
            min_phase_margin_deg: 30.0,
            requirement_hz: 3.0,
            round_s: 2.0,
            max_overhead_ratio: 1.25,
            bootstrap_resamples: 2000,
            confidence: 0.95,
            seed: 1,
        }
    }
}

impl BenchConfig {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |n: &str| format!("{prefix}.{n}");
        check_range(&k("percentile"), self.percentile, 50.0, 100.0)?;
        check_range(
            &k("min-phase-margin-deg"),
            self.min_phase_margin_deg,
            0.0,
            90.0,
        )?;
        check_range(&k("requirement-hz"), self.requirement_hz, 0.01, 100.0)?;
        check_range(&k("round-s"), self.round_s, 1.0, 3600.0)?;
        check_range(
            &k("max-overhead-ratio"),
            self.max_overhead_ratio,
            1.0,
            100.0,
        )?;
        check_range(
            &k("bootstrap-resamples"),
            self.bootstrap_resamples as f64,
            100.0,
            100_000.0,
        )?;
        check_range(&k("confidence"), self.confidence, 0.5, 0.999)?;
        Ok(())
    }
}
