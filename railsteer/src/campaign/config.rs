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
    /// Detection budget of a jammed mechanism, in metres of track at the
    /// run's speed (10 m: 480 ms at 75 km/h, 1.8 s at 20 km/h): its
    /// stroke must stand under a changing force for longer than the rails
    /// can hold a healthy one (the supervisor's `jam-ms`, 200 ms) before
    /// it is told from one, and that force changes as the curvature does,
    /// per metre. A jam is seen when its force has changed by 400 N, after
    /// 5 to 8 m of an entry transition on the baseline at 20 to 90 km/h
    /// (334 and 377 ms at 75 km/h, 0.57 and 1.1 s at 20 km/h).
    pub detect_jam_m: f64,
    /// Detection budget of a map (or odometer) offset, in metres of track
    /// at the run's speed (30 m: 1.44 s at 75 km/h): the gyros see the
    /// actual rails' curvature and the map the design's, so on real track
    /// the check must average over metres of track (its 10 m filter)
    /// before it can tell a 20 m offset (7.8e-4 1/m in a transition of the
    /// baseline, 1.3 mm of reference) from the rails' irregularity; the
    /// baseline's are caught after 11 to 13 m at 40 to 90 km/h, and an
    /// offset large enough to matter (a whole curve's curvature) in about
    /// 130 ms at 75 km/h.
    pub detect_map_m: f64,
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
            detect_jam_m: 10.0,
            detect_map_m: 30.0,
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
        check_range(&k("detect-jam-m"), self.detect_jam_m, 0.1, 10_000.0)?;
        check_range(&k("detect-map-m"), self.detect_map_m, 0.1, 10_000.0)?;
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

    /// What each onset's label promises: the kind of track the car is on
    /// at `onsets-s[i]`, in report order.
    pub const ONSET_LABELS: [&'static str; 3] = ["straight", "transition", "curve"];

    /// Checks that at each onset the car (its body's centre, at the run's
    /// speed from its start position) is on the kind of track its label
    /// names. The onsets are times, set for the paper's run at 75 km/h: at
    /// another speed or on another track "transition" can fall on the
    /// straight, and the report would say where a fault was that it was
    /// not.
    pub fn check_onsets(
        &self,
        run: &stack::config::RunConfig,
        track: &plant::Track,
    ) -> Result<(), ParamError> {
        let v = run.speed_kmh / 3.6;
        let kind_of = |k0: f64, k1: f64| match (k0 == 0.0 && k1 == 0.0, k0 == k1) {
            (true, _) => "straight",
            (false, false) => "transition",
            (false, true) => "curve",
        };
        let pieces: Vec<(f64, f64, &str)> = track
            .curvature_pieces()
            .map(|(s0, len, k0, k1)| (s0, s0 + len, kind_of(k0, k1)))
            .collect();
        let at = |s: f64| {
            pieces
                .iter()
                .find(|&&(s0, s1, _)| s >= s0 && s < s1)
                .map_or(
                    if s < 0.0 {
                        pieces[0].2
                    } else {
                        pieces[pieces.len() - 1].2
                    },
                    |p| p.2,
                )
        };
        for (i, (&t, label)) in self.onsets_s.iter().zip(Self::ONSET_LABELS).enumerate() {
            let s = run.start_position_m + v * t;
            let found = at(s);
            if found == label {
                continue;
            }
            let span = pieces
                .iter()
                .find(|&&(_, s1, kind)| kind == label && s1 > run.start_position_m)
                .map_or(
                    format!("the track has no {label} ahead of the start"),
                    |&(s0, s1, _)| {
                        format!(
                            "at {} km/h the car is on it from {:.2} to {:.2} s",
                            run.speed_kmh,
                            ((s0 - run.start_position_m) / v).max(0.0),
                            (s1 - run.start_position_m) / v
                        )
                    },
                );
            return Err(ParamError {
                key: format!("campaign.onsets-s[{i}]"),
                value: t.to_string(),
                expected: format!(
                    "a time at which the car is on the {label} its cases are reported at ({span}); \
                     at {t} s it is on the {found}, at {s:.1} m"
                ),
            });
        }
        Ok(())
    }

    /// The detection budget of a kind, ms, at `speed_kmh` (the jam's and
    /// the map offset's are distances of track).
    pub fn budget_ms(&self, kind: FaultKind, speed_kmh: f64) -> f64 {
        let over = |m: f64| m / (speed_kmh / 3.6) * 1e3;
        match class(kind) {
            Class::Sample => self.detect_sample_ms,
            Class::Loss => self.detect_loss_ms,
            Class::Developing => self.detect_developing_ms,
            Class::Jam => over(self.detect_jam_m),
            Class::Map => over(self.detect_map_m),
        }
    }

    /// How long a case of `kind` runs after its onset at `speed_kmh`:
    /// `after-s`, or its budget and half a second more when that is
    /// longer (a case must be able to see its detection to judge it).
    pub fn run_after_s(&self, kind: FaultKind, speed_kmh: f64) -> f64 {
        self.after_s
            .max(self.budget_ms(kind, speed_kmh) * 1e-3 + 0.5)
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The onsets are times set for the paper's run at 75 km/h: there each
    /// lands on its label's kind of track; at 40 km/h "transition" falls on
    /// the straight and is refused, naming the times that would do; the
    /// same track positions at 40 km/h pass.
    #[test]
    fn an_onset_that_misses_its_labels_track_is_refused_with_the_times_that_fit() {
        let cfg = crate::config::Config::baseline();
        let c = CampaignConfig::default();
        c.check_onsets(&cfg.run, &cfg.build_track()).unwrap();
        let mut slow = cfg.clone();
        slow.run.speed_kmh = 40.0;
        let e = c.check_onsets(&slow.run, &slow.build_track()).unwrap_err();
        assert_eq!(e.key, "campaign.onsets-s[1]");
        assert!(
            e.expected.contains("from 5.40 to 13.05 s") && e.expected.contains("on the straight"),
            "{}",
            e.expected
        );
        let same_places = CampaignConfig {
            onsets_s: c.onsets_s.map(|t| t * 75.0 / 40.0),
            ..c
        };
        same_places
            .check_onsets(&slow.run, &slow.build_track())
            .unwrap();
    }
}
