//! Fault campaigns in simulation mode: every fault kind, at an onset on
//! straight track, in the entry transition and in the circular curve, on a
//! front and a rear target, each case measured in ticks against its budget.

pub mod config;
mod launch;
pub mod rule;
mod sim;

pub use config::CampaignConfig;
pub use launch::run_launch;
use rt_core::NodeKind;
use serde::Serialize;
pub use sim::run;
use stack::faults::{FaultKind, Target};

/// The kinds of the matrix: every kind.
pub fn matrix_kinds() -> impl Iterator<Item = FaultKind> {
    FaultKind::ALL.into_iter()
}

/// The targets of a kind: a front and a rear one where the kind has them.
fn targets(kind: FaultKind) -> Vec<Target> {
    match kind {
        FaultKind::Stuck
        | FaultKind::Nan
        | FaultKind::BiasStep
        | FaultKind::Drift
        | FaultKind::NoiseBurst => vec![
            Target::Channel { w: 0, b: false },
            Target::Channel { w: 3, b: true },
        ],
        FaultKind::Gyro => vec![Target::Gyro(0), Target::Gyro(1)],
        FaultKind::Dropout => vec![Target::Node(NodeKind::Sensors)],
        FaultKind::StopsPublishing | FaultKind::Killed | FaultKind::Frozen | FaultKind::Late => {
            vec![
                Target::Node(NodeKind::Sensors),
                Target::Node(NodeKind::Controller),
                Target::Node(NodeKind::Actuators),
            ]
        }
        FaultKind::ActuatorJammed | FaultKind::ActuatorForceLost => {
            vec![Target::Actuator(0), Target::Actuator(3)]
        }
        FaultKind::SupervisorKilled => vec![Target::Node(NodeKind::Supervisor)],
        FaultKind::MapOffset => vec![Target::Odometer],
    }
}

/// One case's result.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CaseReport {
    /// The fault kind.
    pub kind: String,
    /// Its target.
    pub target: String,
    /// `straight`, `transition` or `curve`.
    pub onset: String,
    /// Onset, simulated seconds.
    pub onset_s: f64,
    /// Whether the fault was detected (by the supervisor, or, with the
    /// supervisor dead, by the actuators' own permit timeout).
    pub detected: bool,
    /// The fault code (`permit-timeout` for the actuators' watchdog).
    pub code: Option<String>,
    /// Detection latency.
    pub detection_ms: Option<f64>,
    /// Its budget.
    pub budget_ms: f64,
    /// From detection until every withdrawn actuator's force is below 1 %
    /// of its limit.
    pub passive_ms: Option<f64>,
    /// A withdrawn actuator pushed again after it was passive.
    pub actuation_while_latched: bool,
    /// Why the case fails ([`rule::judge`]); empty when it passes.
    pub failures: Vec<String>,
    /// Largest lateral offset of any wheelset after the onset.
    pub max_offset_mm: f64,
    /// Flange contact of any wheelset after the onset.
    pub flange_contact: bool,
    /// The passive bogie's largest offset over the same stretch.
    pub passive_max_offset_mm: f64,
    /// Flange contact the passive bogie would not have had (or 0.5 mm
    /// further out than it): caused by the fault reaction.
    pub flange_by_reaction: bool,
    /// The supervisor's mode at the end.
    pub final_mode: String,
    /// The fault could have no effect and nothing could see it: no
    /// actuation was asked of the faulty part.
    pub latent: bool,
    /// Within budget (latent cases pass).
    pub pass: bool,
    /// Process mode: why each earlier run of the case was spoiled by the
    /// host and run again, with the evidence.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub spoiled: Vec<String>,
    /// Process mode: every run of the case was spoiled; `pass` is false,
    /// but the case is not counted as failed.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub inconclusive: bool,
}

/// The whole campaign.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CampaignReport {
    /// `sim`.
    pub mode: String,
    /// Every case.
    pub cases: Vec<CaseReport>,
    /// Cases that failed on a run the host did not spoil.
    pub failed: usize,
    /// Cases spoiled by the host on every run (process mode).
    #[serde(skip_serializing_if = "is_zero")]
    pub inconclusive: usize,
    /// Runs spoiled by the host and run again (process mode).
    #[serde(skip_serializing_if = "is_zero")]
    pub reruns: usize,
    /// Per kind: the worst detection and passive times.
    pub worst: Vec<WorstReport>,
}

/// The worst case of one kind.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct WorstReport {
    /// The kind.
    pub kind: String,
    /// Worst detection latency over its cases.
    pub detection_ms: Option<f64>,
    /// Worst time to passive after detection.
    pub passive_ms: Option<f64>,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The report of a set of cases: the failures counted, the worst times per
/// kind.
fn report(mode: &str, cases: Vec<CaseReport>) -> CampaignReport {
    let worst = matrix_kinds()
        .map(|k| {
            let of = || cases.iter().filter(|r| r.kind == k.name());
            WorstReport {
                kind: k.name().into(),
                detection_ms: of().filter_map(|r| r.detection_ms).reduce(f64::max),
                passive_ms: of().filter_map(|r| r.passive_ms).reduce(f64::max),
            }
        })
        .collect();
    CampaignReport {
        mode: mode.into(),
        failed: cases.iter().filter(|r| !r.pass && !r.inconclusive).count(),
        inconclusive: cases.iter().filter(|r| r.inconclusive).count(),
        reruns: cases.iter().map(|r| r.spoiled.len()).sum(),
        cases,
        worst,
    }
}

/// The report as a plain-text table.
pub fn table(r: &CampaignReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<20} {:<11} {:<10} {:<24} {:>6} {:>6} {:>7} {:>6} {:>7} {:>6} {:<8} result",
        "kind",
        "target",
        "onset",
        "code",
        "det ms",
        "budget",
        "pass ms",
        "max mm",
        "passive",
        "flange",
        "final"
    );
    let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0}"));
    for c in &r.cases {
        let _ = writeln!(
            s,
            "{:<20} {:<11} {:<10} {:<24} {:>6} {:>6.0} {:>7} {:>6.2} {:>7.2} {:>6} {:<8} {}",
            c.kind,
            c.target,
            c.onset,
            c.code.as_deref().unwrap_or("UNDETECTED"),
            ms(c.detection_ms),
            c.budget_ms,
            ms(c.passive_ms),
            c.max_offset_mm,
            c.passive_max_offset_mm,
            match (c.flange_contact, c.flange_by_reaction) {
                (_, true) => "CAUSED",
                (true, false) => "yes",
                _ => "no",
            },
            c.final_mode,
            if c.latent && c.kind == FaultKind::MapOffset.name() {
                "latent (the map is the same there)"
            } else if c.latent {
                "latent (nothing asked of it)"
            } else if c.pass {
                "ok"
            } else if c.inconclusive {
                "INCONCLUSIVE (the host spoiled every run)"
            } else {
                "FAIL"
            }
        );
        for why in &c.spoiled {
            let _ = writeln!(s, "    spoiled, run again: {why}");
        }
        for why in &c.failures {
            let _ = writeln!(s, "    FAIL: {why}");
        }
    }
    let _ = writeln!(s, "\nworst per kind: detection / to passive (ms)");
    for w in &r.worst {
        let _ = writeln!(
            s,
            "{:<20} {:>6} / {:>6}",
            w.kind,
            ms(w.detection_ms),
            ms(w.passive_ms)
        );
    }
    let _ = writeln!(
        s,
        "\n{} cases, {} failed{}{}",
        r.cases.len(),
        r.failed,
        if r.inconclusive > 0 {
            format!(
                ", {} inconclusive (spoiled by the host on every run)",
                r.inconclusive
            )
        } else {
            String::new()
        },
        if r.reruns > 0 {
            format!("; {} runs spoiled by the host and run again", r.reruns)
        } else {
            String::new()
        }
    );
    s
}
