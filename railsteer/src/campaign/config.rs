//! `[campaign]`: the fault campaigns' budgets and onsets.

use super::hazard::HazardKind;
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
    /// Detection budget of a jammed mechanism: its stroke must stand under
    /// a changing force for longer than the rails can hold a healthy one
    /// (the supervisor's `jam-ms`, 200 ms) before it is told from one; the
    /// baseline's jams are caught in 320-410 ms.
    pub detect_jam_ms: f64,
    /// Detection budget of a map (or odometer) offset: the gyros see the
    /// actual rails' curvature and the map the design's, so on real track
    /// the check must average over metres of track before it can tell a
    /// 20 m offset (7.8e-4 1/m in a transition of the baseline, 1.3 mm of
    /// reference) from the rails' irregularity; an offset large enough to
    /// matter (a whole curve's curvature) is caught in about 130 ms.
    pub detect_map_ms: f64,
    /// After detection, the force of every withdrawn actuator is below 1 %
    /// of its limit within this.
    pub passive_ms: f64,
    /// Onsets: on straight track (after arming), in the entry transition,
    /// in the circular curve (simulated seconds on the baseline track).
    pub onsets_s: [f64; 3],
    /// How long each case runs after its onset.
    pub after_s: f64,
    /// How long after its onset a case's fault, with no reaction at all,
    /// is watched for a hazard: its fault tolerance time, when one comes
    /// within this.
    pub ftti_horizon_s: f64,
    /// The hazards the fault tolerance time counts to (`derailment-quotient`,
    /// `wheel-climb`, `track-shift`, `end-stop`); all four by default.
    pub hazards: Vec<HazardKind>,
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
            detect_jam_ms: 500.0,
            detect_map_ms: 1500.0,
            passive_ms: 50.0,
            onsets_s: [1.5, 4.5, 20.0],
            after_s: 1.0,
            ftti_horizon_s: 5.0,
            hazards: HazardKind::ALL.to_vec(),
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
        check_range(&k("detect-jam-ms"), self.detect_jam_ms, 1.0, 60_000.0)?;
        check_range(&k("detect-map-ms"), self.detect_map_ms, 1.0, 60_000.0)?;
        check_range(&k("passive-ms"), self.passive_ms, 1.0, 10_000.0)?;
        for (i, t) in self.onsets_s.iter().enumerate() {
            check_range(&format!("{}[{i}]", k("onsets-s")), *t, 0.0, 86_400.0)?;
        }
        check_range(&k("after-s"), self.after_s, 0.05, 600.0)?;
        // A run without a reaction keeps its permits for 10 s.
        check_range(&k("ftti-horizon-s"), self.ftti_horizon_s, 0.1, 9.0)?;
        check_range(&k("reruns"), self.reruns as f64, 0.0, 20.0)?;
        Ok(())
    }

    /// The detection budget of a kind.
    pub fn budget_ms(&self, kind: FaultKind) -> f64 {
        match class(kind) {
            Class::Sample => self.detect_sample_ms,
            Class::Loss => self.detect_loss_ms,
            Class::Developing => self.detect_developing_ms,
            Class::Jam => self.detect_jam_ms,
            Class::Map => self.detect_map_ms,
        }
    }

    /// How long a case of `kind` runs after its onset: `after-s`, or its
    /// budget and half a second more when that is longer (a case must be
    /// able to see its detection to judge it).
    pub fn run_after_s(&self, kind: FaultKind) -> f64 {
        self.after_s.max(self.budget_ms(kind) * 1e-3 + 0.5)
    }
}

enum Class {
    Sample,
    Loss,
    Developing,
    Jam,
    Map,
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
        FaultKind::ActuatorJammed => Class::Jam,
        FaultKind::MapOffset => Class::Map,
        _ => Class::Developing,
    }
}
