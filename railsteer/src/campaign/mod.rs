//! Fault campaigns in simulation mode: every fault kind, at an onset on
//! straight track, in the entry transition and in the circular curve, on a
//! front and a rear target, each case measured in ticks against its budget.

pub mod config;
pub mod hazard;
mod launch;
pub mod rule;
mod sim;

pub use config::CampaignConfig;
pub use launch::{launch_case_count, run_launch, run_launch_cases};
use rt_core::NodeKind;
use serde::{Deserialize, Serialize};
pub use sim::{case_count, run, run_cases};
use stack::faults::{Fault, FaultKind, Onset, Target};

/// One case of the matrix: a kind on a target, with its size.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CaseSpec {
    /// The fault kind.
    pub kind: FaultKind,
    /// Where it strikes.
    pub target: Target,
    /// Its size ([`FaultKind::default_value`], or a runaway's direction).
    pub value: f64,
}

impl CaseSpec {
    fn new(kind: FaultKind, target: Target) -> Self {
        Self {
            kind,
            target,
            value: kind.default_value(),
        }
    }

    /// The case's fault from `onset_s` (a frozen node for 0.2 s).
    pub fn fault(&self, onset_s: f64) -> Fault {
        Fault {
            kind: self.kind,
            target: self.target,
            onset: Onset::Time(onset_s),
            duration_s: (self.kind == FaultKind::Frozen).then_some(0.2),
            value: self.value,
        }
    }
}

/// The cases of a kind: a front and a rear target where the kind has them;
/// a runaway either way on each.
pub fn cases_of(kind: FaultKind) -> Vec<CaseSpec> {
    let on = |targets: &[Target]| {
        targets
            .iter()
            .map(|&t| CaseSpec::new(kind, t))
            .collect::<Vec<_>>()
    };
    match kind {
        FaultKind::Stuck
        | FaultKind::Nan
        | FaultKind::BiasStep
        | FaultKind::Drift
        | FaultKind::NoiseBurst => on(&[
            Target::Channel { w: 0, b: false },
            Target::Channel { w: 3, b: true },
        ]),
        FaultKind::Gyro => on(&[Target::Gyro(0), Target::Gyro(1)]),
        FaultKind::Dropout => on(&[Target::Node(NodeKind::Sensors)]),
        FaultKind::StopsPublishing | FaultKind::Killed | FaultKind::Frozen | FaultKind::Late => {
            on(&[
                Target::Node(NodeKind::Sensors),
                Target::Node(NodeKind::Controller),
                Target::Node(NodeKind::Actuators),
            ])
        }
        FaultKind::ActuatorJammed | FaultKind::ActuatorForceLost => {
            on(&[Target::Actuator(0), Target::Actuator(3)])
        }
        FaultKind::SupervisorKilled => on(&[Target::Node(NodeKind::Supervisor)]),
        FaultKind::MapOffset => on(&[Target::Odometer]),
        FaultKind::ActuatorRunaway => [Target::Actuator(0), Target::Actuator(3)]
            .into_iter()
            .flat_map(|target| {
                [1.0, -1.0].map(|value| CaseSpec {
                    kind,
                    target,
                    value,
                })
            })
            .collect(),
        FaultKind::CommandInverted => {
            on(&[Target::Node(NodeKind::Controller), Target::Actuator(3)])
        }
        FaultKind::ControllerOscillation => {
            on(&[Target::Node(NodeKind::Controller), Target::Actuator(0)])
        }
    }
}

/// Below this force an actuator counts as passive: 1 % of its limit.
pub(super) fn passive_floor_n(a: &actuators::ActuatorParams) -> f64 {
    0.01 * a.force_limit_n
}

/// The soonest any reaction can make actuators passive whose largest
/// force, at the sample that shows the fault, is `seen_n`: that sample,
/// then the drives' withdrawal down to the floor (until then a drive does
/// what the fault makes it do: a runaway pushes on), in whole ticks (the
/// drives step once a tick), ms.
pub(super) fn reaction_floor_ms(a: &actuators::ActuatorParams, tick_s: f64, seen_n: f64) -> f64 {
    let fall_ticks = (a.time_to_fall_s(seen_n, passive_floor_n(a)) / tick_s - 1e-9).ceil();
    (1.0 + fall_ticks.max(0.0)) * tick_s * 1e3
}

/// Every case of the matrix, kind by kind in report order.
pub fn matrix_cases() -> impl Iterator<Item = CaseSpec> {
    FaultKind::ALL.into_iter().flat_map(cases_of)
}

/// One case's result.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CaseReport {
    /// The fault kind.
    pub kind: String,
    /// Its target.
    pub target: String,
    /// Its size (a runaway: its direction, 1 or -1).
    pub value: f64,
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
    /// From the onset until the target's actuators were passive:
    /// detection and the way to passive, what the fault tolerance time is
    /// measured against. Like the detection and the fault tolerance time,
    /// it counts from the first effect of a fault that changes nothing at
    /// first (a map offset, a command fault on a zero command).
    pub reaction_ms: Option<f64>,
    /// The soonest any reaction could have ended in passive: one sample to
    /// see the fault, then the drives' forces at that sample (the fault
    /// still acting on them: a runaway pushes on) down their rate limit.
    pub reaction_floor_ms: f64,
    /// Half the fault tolerance time is shorter than `reaction_floor_ms`:
    /// no supervisor can meet the half-FTTI rule here (the case fails, and
    /// says why).
    pub infeasible: bool,
    /// The fault tolerance time: from the onset to the first hazard in
    /// the same run without any reaction (`null`: none within the
    /// campaign's `ftti-horizon-s`).
    pub ftti_ms: Option<f64>,
    /// That hazard: what, on which wheelset, against which limit.
    pub hazard: Option<String>,
    /// Half the fault tolerance time less the reaction: the case passes
    /// the half-FTTI rule when it is 0 or more.
    pub ftti_margin_ms: Option<f64>,
    /// The first hazard of the case's own run, with the reaction (a
    /// failure whenever it comes).
    pub hazard_reached: Option<String>,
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
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub spoiled: Vec<String>,
    /// Process mode: every run of the case was spoiled; `pass` is false,
    /// but the case is not counted as failed.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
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
    /// Of those, the cases no reaction could pass: half their fault
    /// tolerance time is shorter than the drives take to come off.
    pub infeasible: usize,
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
    /// Shortest fault tolerance time over its cases (`null`: no case
    /// reaches a hazard).
    pub ftti_ms: Option<f64>,
    /// Smallest margin against half the fault tolerance time.
    pub ftti_margin_ms: Option<f64>,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The report of a set of cases (`sim` or `launch`, in report order): the
/// failures counted, the worst times per kind.
pub fn report(mode: &str, cases: Vec<CaseReport>) -> CampaignReport {
    let worst = FaultKind::ALL
        .into_iter()
        .map(|k| {
            let of = || cases.iter().filter(|r| r.kind == k.name());
            WorstReport {
                kind: k.name().into(),
                detection_ms: of().filter_map(|r| r.detection_ms).reduce(f64::max),
                passive_ms: of().filter_map(|r| r.passive_ms).reduce(f64::max),
                ftti_ms: of().filter_map(|r| r.ftti_ms).reduce(f64::min),
                ftti_margin_ms: of().filter_map(|r| r.ftti_margin_ms).reduce(f64::min),
            }
        })
        .collect();
    CampaignReport {
        mode: mode.into(),
        failed: cases.iter().filter(|r| !r.pass && !r.inconclusive).count(),
        infeasible: cases
            .iter()
            .filter(|r| !r.pass && !r.inconclusive && r.infeasible)
            .count(),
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
        "{:<22} {:<11} {:>3} {:<10} {:<22} {:>6} {:>6} {:>7} {:>6} {:>6} {:>6} {:>6} {:>7} {:>6} {:<8} result",
        "kind",
        "target",
        "dir",
        "onset",
        "code",
        "det ms",
        "budget",
        "pass ms",
        "react",
        "ftti",
        "margin",
        "max mm",
        "passive",
        "flange",
        "final"
    );
    let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0}"));
    for c in &r.cases {
        let dir = if c.kind == FaultKind::ActuatorRunaway.name() {
            if c.value > 0.0 {
                "+"
            } else {
                "-"
            }
        } else {
            ""
        };
        let _ = writeln!(
            s,
            "{:<22} {:<11} {:>3} {:<10} {:<22} {:>6} {:>6.0} {:>7} {:>6} {:>6} {:>6} {:>6.2} {:>7.2} {:>6} {:<8} {}",
            c.kind,
            c.target,
            dir,
            c.onset,
            c.code.as_deref().unwrap_or("UNDETECTED"),
            ms(c.detection_ms),
            c.budget_ms,
            ms(c.passive_ms),
            ms(c.reaction_ms),
            ms(c.ftti_ms),
            ms(c.ftti_margin_ms),
            c.max_offset_mm,
            c.passive_max_offset_mm,
            match (c.flange_contact, c.flange_by_reaction) {
                (_, true) => "CAUSED",
                (true, false) => "yes",
                _ => "no",
            },
            c.final_mode,
            if c.latent && c.kind == FaultKind::MapOffset.name() && c.pass {
                "latent (the map is the same there)"
            } else if c.latent && c.pass {
                "latent (nothing asked of it)"
            } else if c.pass {
                "ok"
            } else if c.inconclusive {
                "INCONCLUSIVE (the host spoiled every run)"
            } else if c.infeasible {
                "FAIL (no reaction can: see below)"
            } else {
                "FAIL"
            }
        );
        if let Some(h) = &c.hazard {
            let _ = writeln!(s, "    without a reaction: {h}");
        }
        for why in &c.spoiled {
            let _ = writeln!(s, "    spoiled, run again: {why}");
        }
        for why in &c.failures {
            let _ = writeln!(s, "    FAIL: {why}");
        }
    }
    let _ = writeln!(
        s,
        "\nworst per kind: detection / to passive / fault tolerance time / its margin (ms)"
    );
    for w in &r.worst {
        let _ = writeln!(
            s,
            "{:<22} {:>6} / {:>6} / {:>6} / {:>6}",
            w.kind,
            ms(w.detection_ms),
            ms(w.passive_ms),
            ms(w.ftti_ms),
            ms(w.ftti_margin_ms)
        );
    }
    let _ = writeln!(
        s,
        "\n{} cases, {} failed{}{}{}",
        r.cases.len(),
        r.failed,
        if r.infeasible > 0 {
            format!(
                " ({} of them beyond any reaction: half their fault tolerance time is \
                 shorter than the drives take to come off)",
                r.infeasible
            )
        } else {
            String::new()
        },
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
