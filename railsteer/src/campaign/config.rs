//! `[campaign]`: the fault campaigns' budgets and onsets.

use rt_core::param::{check_range, ParamError};
use serde::{Deserialize, Serialize};
use stack::faults::FaultKind;

/// Budgets and the matrix's onsets (`[campaign]` in the config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct CampaignConfig {
    /// Detection budget of plausibility faults visible in one sample (NaN,
    /// a bias step, a noise burst).
    pub detect_sample_ms: f64,
    /// Detection budget for the loss of data or of a node.
    pub detect_loss_ms: f64,
    /// Detection budget of faults that take time to show (a stuck channel,
    /// a drift, a gyro off, an actuator that stops following).
    pub detect_developing_ms: f64,
    /// After detection, the force of every withdrawn actuator is below 1 %
    /// of its limit within this.
    pub passive_ms: f64,
    /// Onsets: on straight track (after arming), in the entry transition,
    /// in the circular curve (simulated seconds on the baseline track).
    pub onsets_s: [f64; 3],
    /// How long each case runs after its onset.
    pub after_s: f64,
    /// The process-mode campaign runs a case the host spoiled (a fault
    /// latched before the onset, or an outage of the host around the
    /// detection of a case that failed) again, at most this many times;
    /// a case spoiled on every run is inconclusive, neither passed nor
    /// failed.
    pub reruns: u32,
}

impl Default for CampaignConfig {
    fn default() -> Self {
        Self {
            detect_sample_ms: 10.0,
            detect_loss_ms: 20.0,
            detect_developing_ms: 250.0,
            passive_ms: 50.0,
            onsets_s: [1.5, 4.5, 20.0],
            after_s: 1.0,
            reruns: 2,
        }
    }
}

impl CampaignConfig {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |n: &str| format!("{prefix}.{n}");
        check_range(&k("detect-sample-ms"), self.detect_sample_ms, 1.0, 10_000.0)?;
        check_range(&k("detect-loss-ms"), self.detect_loss_ms, 1.0, 10_000.0)?;
        check_range(
            &k("detect-developing-ms"),
            self.detect_developing_ms,
            1.0,
            60_000.0,
        )?;
        check_range(&k("passive-ms"), self.passive_ms, 1.0, 10_000.0)?;
        for (i, t) in self.onsets_s.iter().enumerate() {
            check_range(&format!("{}[{i}]", k("onsets-s")), *t, 0.0, 86_400.0)?;
        }
        check_range(&k("after-s"), self.after_s, 0.05, 600.0)?;
        check_range(&k("reruns"), self.reruns as f64, 0.0, 20.0)?;
        Ok(())
    }

    /// The detection budget of a kind.
    pub fn budget_ms(&self, kind: FaultKind) -> f64 {
        match class(kind) {
            Class::Sample => self.detect_sample_ms,
            Class::Loss => self.detect_loss_ms,
            Class::Developing => self.detect_developing_ms,
        }
    }
}

enum Class {
    Sample,
    Loss,
    Developing,
}

fn class(kind: FaultKind) -> Class {
    match kind {
        FaultKind::Nan | FaultKind::BiasStep | FaultKind::NoiseBurst => Class::Sample,
        FaultKind::Dropout
        | FaultKind::StopsPublishing
        | FaultKind::Killed
        | FaultKind::Frozen
        | FaultKind::Late
        | FaultKind::SupervisorKilled => Class::Loss,
        _ => Class::Developing,
    }
}
