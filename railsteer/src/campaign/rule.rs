//! The one pass rule of both campaigns. A case passes when the fault was
//! caught by a check that may rightly catch its kind, blaming the target's
//! bogie (or the whole car), within the kind's budget; when the target's
//! actuators were then passive within the campaign's budget and stayed so;
//! and when no flange contact came of the reaction. A broken actuator that
//! nothing was asked of, or a map offset too small to move the steering, is
//! latent and passes unseen, unless without a reaction it reaches a hazard.
//!
//! And the half-FTTI rule: where the fault, with no reaction at all, leads
//! the vehicle into a hazard (its fault tolerance time, [`super::hazard`]),
//! detection and the way to passive together take at most half that time.

use super::hazard::Hazard;
use super::CampaignConfig;
use rt_core::msg::{bogie_of, WHEELSETS};
use rt_core::NodeKind;
use stack::faults::{FaultKind, Target};

/// The code a case reports when the supervisor is dead and the actuators'
/// own permit watchdog withdrew the force.
pub const PERMIT_TIMEOUT: &str = "permit-timeout";

/// How a fault was caught.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// The fault code's name ([`PERMIT_TIMEOUT`] for the watchdog).
    pub code: String,
    /// The supervisor's source of the fault (`supervisor::fault::source`);
    /// `None` for the actuators' watchdog, which acts on every actuator.
    pub source: Option<u16>,
    /// From the onset (or, for a map offset, its first effect).
    pub after_ms: f64,
}

/// What a case's run showed, in either runtime.
#[derive(Debug, Clone, PartialEq)]
pub struct Observed {
    /// The first fault at or after the onset.
    pub detection: Option<Detection>,
    /// From the detection until every actuator of the target's wheelsets
    /// ([`target_wheelsets`]) was below the force floor.
    pub passive_ms: Option<f64>,
    /// From the onset until then.
    pub reaction_ms: Option<f64>,
    /// The soonest any reaction could have made them passive: one sample
    /// to see the fault, then the drives' forces at the onset down their
    /// rate limit.
    pub reaction_floor_ms: f64,
    /// The first hazard without any reaction, and its time after the
    /// onset, ms (the fault tolerance time).
    pub ftti: Option<(Hazard, f64)>,
    /// The first hazard of the case's own run, with the reaction.
    pub hazard_reached: Option<String>,
    /// A withdrawn actuator pushed again after it was passive.
    pub pushed_again: bool,
    /// Nothing was asked of the broken part: no check could see it.
    pub latent: bool,
    /// Flange contact the passive bogie would not have had.
    pub flange_by_reaction: bool,
    /// The kind's detection budget at the run's speed
    /// ([`CampaignConfig::budget_ms`]).
    pub budget_ms: f64,
}

impl Observed {
    /// Half the fault tolerance time is shorter than the soonest any
    /// reaction could end in passive: the half-FTTI rule cannot be met.
    pub fn infeasible(&self) -> bool {
        self.ftti
            .as_ref()
            .is_some_and(|(_, ftti)| self.reaction_floor_ms > ftti / 2.0)
    }

    /// Half the fault tolerance time less the reaction (`None` without a
    /// hazard, or without a reaction).
    pub fn ftti_margin_ms(&self) -> Option<f64> {
        let (_, ftti) = self.ftti.as_ref()?;
        Some(ftti / 2.0 - self.reaction_ms?)
    }
}

/// The fault codes that may rightly catch a fault of `kind` on `target`.
pub fn accepted_codes(kind: FaultKind, target: Target) -> &'static [&'static str] {
    match kind {
        // A channel stuck while the other moves, or stepping, drifting or
        // noisy: its own checks, or its disagreement with the other.
        FaultKind::Stuck => &["channel-stuck", "channel-disagreement"],
        FaultKind::Nan => &["non-finite"],
        FaultKind::BiasStep | FaultKind::NoiseBurst => &[
            "rate-implausible",
            "channel-disagreement",
            "offset-beyond-flangeway",
        ],
        FaultKind::Drift => &["channel-disagreement", "offset-beyond-flangeway"],
        FaultKind::Gyro => &["gyro-inconsistent", "curvature-disagreement"],
        FaultKind::Dropout => &["sensor-frame-stale", "sequence-gap"],
        // A node that stops, dies, freezes or runs late: the silence of
        // its own topic, or (process mode) its exit.
        FaultKind::StopsPublishing | FaultKind::Killed | FaultKind::Frozen | FaultKind::Late => {
            match target {
                Target::Node(NodeKind::Sensors) => &["sensor-frame-stale", "node-dead"],
                Target::Node(NodeKind::Controller) => &["command-stale", "node-dead"],
                Target::Node(NodeKind::Actuators) => &["actuator-state-stale", "node-dead"],
                Target::Node(NodeKind::Plant) => &["sensor-frame-stale", "node-dead"],
                _ => &["node-dead"],
            }
        }
        FaultKind::ActuatorJammed => &[
            "stroke-not-following",
            "actuator-not-following",
            "actuator-end-stop",
        ],
        FaultKind::ActuatorForceLost => &["actuator-not-following"],
        FaultKind::SupervisorKilled => &[PERMIT_TIMEOUT],
        FaultKind::MapOffset => &["curvature-disagreement"],
        // A drive pushing whatever it is told: its force against its
        // command, or the end stop it runs onto.
        FaultKind::ActuatorRunaway => &["actuator-not-following", "actuator-end-stop"],
        // A corrupted output: the monitor's second computation of it, or
        // what it looks like (a step no law makes, a swing the actuator
        // cannot follow).
        FaultKind::CommandInverted => &["command-disagreement", "command-jump"],
        FaultKind::ControllerOscillation => &[
            "command-disagreement",
            "command-oscillating",
            "command-jump",
            "actuator-not-following",
        ],
    }
}

/// Whether a fault of `kind` shows wheelset by wheelset even when it
/// strikes every one (the controller's output): its checks blame one
/// bogie at a time, and the passive rule sees that every wheelset follows.
fn shows_per_wheelset(kind: FaultKind) -> bool {
    matches!(
        kind,
        FaultKind::CommandInverted | FaultKind::ControllerOscillation
    )
}

/// The bogie a fault on `target` acts on (`None`: the whole car).
pub fn target_bogie(target: Target) -> Option<usize> {
    match target {
        Target::Channel { w, .. } | Target::Actuator(w) => Some(bogie_of(w)),
        Target::Gyro(b) => Some(b),
        Target::Node(_) | Target::Odometer => None,
    }
}

/// The wheelsets whose actuators must be passive after the fault: the
/// target's bogie's, or every one.
pub fn target_wheelsets(target: Target) -> Vec<usize> {
    (0..WHEELSETS)
        .filter(|&w| target_bogie(target).is_none_or(|b| bogie_of(w) == b))
        .collect()
}

/// Whether flange contact after the fault is the reaction's fault: the
/// passive bogie may touch a flange in this curve by itself (`reference`:
/// its largest offset over the same stretch, and whether it touched), so
/// only contact it would not have had, or running half a millimetre
/// further out than it, counts.
pub fn flange_by_reaction(flange: bool, max_offset_m: f64, reference: (f64, bool)) -> bool {
    let (ref_offset_m, ref_flange) = reference;
    flange && (!ref_flange || max_offset_m > ref_offset_m + 0.5e-3)
}

/// The wheelsets that must go passive after a fault on `target` caught
/// from `source`: the target's, and every one the fault withdrew (its
/// bogie's, or all for a whole-car fault or the watchdog).
pub fn passive_wheelsets(target: Target, source: Option<u16>) -> Vec<usize> {
    let blamed = source.and_then(supervisor::fault::source::bogie);
    let t = target_wheelsets(target);
    (0..WHEELSETS)
        .filter(|&w| t.contains(&w) || blamed.is_none_or(|b| bogie_of(w) == b))
        .collect()
}

/// Whether a fault from `source` blames `target`: it names the target's
/// bogie, or the whole car (which withdraws every bogie).
pub fn blames(target: Target, source: Option<u16>) -> bool {
    let blamed = source.and_then(supervisor::fault::source::bogie);
    match (target_bogie(target), blamed) {
        (_, None) => true,
        (Some(t), Some(b)) => t == b,
        // A whole-car fault caught on one bogie only leaves the other
        // pushing.
        (None, Some(_)) => false,
    }
}

/// The verdict on a case: whether it passes, and each reason it does not.
pub fn judge(
    c: &CampaignConfig,
    kind: FaultKind,
    target: Target,
    o: &Observed,
) -> (bool, Vec<String>) {
    let mut failed = Vec::new();
    if o.latent {
        if let Some(h) = &o.hazard_reached {
            failed.push(format!("latent, and it reached a hazard: {h}"));
        } else if let Some((h, ftti)) = &o.ftti {
            failed.push(format!(
                "latent, but without a reaction it reaches a hazard {ftti:.0} ms after the onset ({h})"
            ));
        }
        return (failed.is_empty(), failed);
    }
    match &o.detection {
        None => failed.push("not detected".to_string()),
        Some(d) => {
            let accepted = accepted_codes(kind, target);
            if !accepted.contains(&d.code.as_str()) {
                failed.push(format!(
                    "caught by `{}`, not a check of this kind ({})",
                    d.code,
                    accepted.join(", ")
                ));
            }
            if !blames(target, d.source) && !shows_per_wheelset(kind) {
                failed.push(format!(
                    "blamed {}, not {}",
                    d.source
                        .map_or("the car".into(), supervisor::fault::source::describe),
                    target.name()
                ));
            }
            let budget = o.budget_ms;
            if d.after_ms > budget {
                failed.push(format!(
                    "detected after {:.0} ms, budget {budget:.0} ms",
                    d.after_ms
                ));
            }
            match o.passive_ms {
                None => failed.push("the target's actuators never went passive".into()),
                Some(p) if p > c.passive_ms => failed.push(format!(
                    "passive {p:.0} ms after detection, budget {:.0} ms",
                    c.passive_ms
                )),
                Some(_) => {}
            }
        }
    }
    if let (Some((h, ftti)), Some(r)) = (&o.ftti, o.reaction_ms) {
        if r > ftti / 2.0 {
            let physics = if o.infeasible() {
                format!(
                    "; no reaction can: the drives alone need {:.0} ms to come off",
                    o.reaction_floor_ms
                )
            } else {
                String::new()
            };
            failed.push(format!(
                "passive {r:.0} ms after the onset, more than half the fault tolerance time \
                 ({ftti:.0} ms to {h}){physics}"
            ));
        }
    }
    if let Some(h) = &o.hazard_reached {
        failed.push(format!("reached a hazard despite the reaction: {h}"));
    }
    if o.pushed_again {
        failed.push("an actuator pushed again after it was passive".into());
    }
    if o.flange_by_reaction {
        failed.push("flange contact the passive bogie would not have had".into());
    }
    (failed.is_empty(), failed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use supervisor::fault::source;

    fn caught(code: &str, src: Option<u16>, after_ms: f64) -> Observed {
        Observed {
            detection: Some(Detection {
                code: code.into(),
                source: src,
                after_ms,
            }),
            passive_ms: Some(3.0),
            reaction_ms: Some(after_ms + 3.0),
            reaction_floor_ms: 1.0,
            ftti: None,
            hazard_reached: None,
            pushed_again: false,
            latent: false,
            flange_by_reaction: false,
            // Wide: these cases are about codes and blame; the budget's
            // own test sets it.
            budget_ms: 1000.0,
        }
    }

    const WS4_B: Target = Target::Channel { w: 3, b: true };

    #[test]
    fn a_fault_caught_right_on_its_bogie_in_time_and_then_passive_passes() {
        let c = CampaignConfig::default();
        let o = caught("non-finite", Some(source::channel_b(3)), 1.0);
        assert_eq!(judge(&c, FaultKind::Nan, WS4_B, &o), (true, vec![]));
        // A whole-car fault withdraws every bogie: the target's too.
        let o = caught("sensor-frame-stale", Some(source::VEHICLE), 16.0);
        let sensors = Target::Node(NodeKind::Sensors);
        assert!(judge(&c, FaultKind::Dropout, sensors, &o).0);
        let o = caught(PERMIT_TIMEOUT, None, 14.0);
        let sup = Target::Node(NodeKind::Supervisor);
        assert!(judge(&c, FaultKind::SupervisorKilled, sup, &o).0);
    }

    #[test]
    fn a_wrong_code_fails() {
        let c = CampaignConfig::default();
        let o = caught("gyro-inconsistent", Some(source::channel_b(3)), 1.0);
        let (pass, why) = judge(&c, FaultKind::Nan, WS4_B, &o);
        assert!(!pass);
        assert!(why[0].contains("gyro-inconsistent"), "{why:?}");
        // The controller's silence is not the actuators'.
        let o = caught("command-stale", Some(source::VEHICLE), 12.0);
        let act = Target::Node(NodeKind::Actuators);
        assert!(!judge(&c, FaultKind::Killed, act, &o).0);
    }

    #[test]
    fn a_wrong_bogie_fails() {
        let c = CampaignConfig::default();
        // ws4's channel, blamed on ws1's: bogie 1 withdrawn, bogie 2 pushing.
        let o = caught("non-finite", Some(source::channel_a(0)), 1.0);
        let (pass, why) = judge(&c, FaultKind::Nan, WS4_B, &o);
        assert!(!pass);
        assert!(
            why.iter()
                .any(|w| w.contains("blamed wheelset 1 channel A")),
            "{why:?}"
        );
        // A node's fault caught on one bogie only.
        let o = caught("sensor-frame-stale", Some(source::channel_a(0)), 16.0);
        assert!(!judge(&c, FaultKind::Dropout, Target::Node(NodeKind::Sensors), &o).0);
    }

    #[test]
    fn a_late_detection_fails_and_the_budget_itself_passes() {
        let c = CampaignConfig::default();
        let src = Some(source::channel_b(3));
        let at = |after_ms: f64, budget_ms: f64| {
            let o = Observed {
                budget_ms,
                ..caught("non-finite", src, after_ms)
            };
            judge(&c, FaultKind::Nan, WS4_B, &o)
        };
        let budget = c.budget_ms(FaultKind::Nan, 75.0);
        assert!(at(budget, budget).0);
        let (pass, why) = at(budget + 1.0, budget);
        assert!(!pass && why[0].contains("budget"), "{why:?}");
    }

    /// The jam's and the map offset's budgets are distances of track: the
    /// paper's 75 km/h gives 480 ms and 1.44 s, 20 km/h 1.8 s and 5.4 s;
    /// the others are times at any speed.
    #[test]
    fn the_jam_and_map_budgets_are_metres_of_track() {
        let c = CampaignConfig::default();
        let ms = |kind, v| (c.budget_ms(kind, v) * 10.0).round() / 10.0;
        assert_eq!(ms(FaultKind::ActuatorJammed, 75.0), 480.0);
        assert_eq!(ms(FaultKind::ActuatorJammed, 20.0), 1800.0);
        assert_eq!(ms(FaultKind::MapOffset, 75.0), 1440.0);
        assert_eq!(ms(FaultKind::MapOffset, 20.0), 5400.0);
        for v in [20.0, 75.0] {
            assert_eq!(ms(FaultKind::Nan, v), 10.0);
            assert_eq!(ms(FaultKind::Stuck, v), 250.0);
        }
        // A case runs past its budget by half a second.
        assert!((c.run_after_s(FaultKind::MapOffset, 20.0) - 5.9).abs() < 1e-9);
    }

    #[test]
    fn a_push_after_passive_a_slow_or_missing_passive_and_no_detection_fail() {
        let c = CampaignConfig::default();
        let src = Some(source::channel_b(3));
        let mut o = caught("non-finite", src, 1.0);
        o.pushed_again = true;
        assert!(!judge(&c, FaultKind::Nan, WS4_B, &o).0);
        let mut o = caught("non-finite", src, 1.0);
        o.passive_ms = Some(c.passive_ms + 1.0);
        assert!(!judge(&c, FaultKind::Nan, WS4_B, &o).0);
        o.passive_ms = None;
        assert!(!judge(&c, FaultKind::Nan, WS4_B, &o).0);
        o.detection = None;
        assert!(!judge(&c, FaultKind::Nan, WS4_B, &o).0);
        // Unless nothing was asked of the part.
        o.latent = true;
        assert!(judge(&c, FaultKind::ActuatorJammed, Target::Actuator(3), &o).0);
    }

    fn hazard_after(ms: f64) -> Option<(Hazard, f64)> {
        let h = Hazard {
            tick: 0,
            kind: super::super::hazard::HazardKind::EndStop,
            wheelset: 1,
            what: "steering 6.0 mrad".into(),
        };
        Some((h, ms))
    }

    #[test]
    fn a_reaction_slower_than_half_the_fault_tolerance_time_fails_and_says_if_any_could() {
        let c = CampaignConfig::default();
        let runaway = FaultKind::ActuatorRunaway;
        let act1 = Target::Actuator(0);
        let mut o = caught("actuator-not-following", Some(source::wheelset(0)), 1.0);
        // Passive 4 ms after the onset: within half of 18 ms.
        o.reaction_ms = Some(4.0);
        o.ftti = hazard_after(18.0);
        assert_eq!(o.ftti_margin_ms(), Some(5.0));
        assert!(judge(&c, runaway, act1, &o).0);
        // Exactly half passes; a millisecond more fails.
        o.reaction_ms = Some(9.0);
        assert!(judge(&c, runaway, act1, &o).0);
        o.reaction_ms = Some(10.0);
        let (pass, why) = judge(&c, runaway, act1, &o);
        assert!(
            !pass && why[0].contains("half the fault tolerance time"),
            "{why:?}"
        );
        assert!(!why[0].contains("no reaction can"), "{why:?}");
        assert!(!o.infeasible());
        // Where the drives alone take longer than half of it, no reaction
        // could pass, and the verdict says so.
        o.reaction_floor_ms = 9.5;
        assert!(o.infeasible());
        let (pass, why) = judge(&c, runaway, act1, &o);
        assert!(!pass && why[0].contains("no reaction can"), "{why:?}");
        // Without a hazard the rule has nothing to say.
        o.ftti = None;
        assert!(judge(&c, runaway, act1, &o).0);
        // A hazard reached with the reaction fails whatever the times.
        o.hazard_reached = Some("end-stop at wheelset 1".into());
        assert!(!judge(&c, runaway, act1, &o).0);
    }

    #[test]
    fn a_latent_fault_passes_only_if_it_leads_nowhere() {
        let c = CampaignConfig::default();
        let jam = FaultKind::ActuatorJammed;
        let mut o = caught("stroke-not-following", None, 1.0);
        o.detection = None;
        o.latent = true;
        assert!(judge(&c, jam, Target::Actuator(3), &o).0);
        o.ftti = hazard_after(900.0);
        let (pass, why) = judge(&c, jam, Target::Actuator(3), &o);
        assert!(!pass && why[0].contains("latent, but"), "{why:?}");
    }

    #[test]
    fn a_corrupted_output_may_be_caught_on_one_bogie_or_for_the_whole_car() {
        let c = CampaignConfig::default();
        let ctl = Target::Node(NodeKind::Controller);
        for src in [source::VEHICLE, source::wheelset(2)] {
            let o = caught("command-disagreement", Some(src), 1.0);
            assert!(judge(&c, FaultKind::CommandInverted, ctl, &o).0, "{src:#x}");
        }
        let o = caught("command-oscillating", Some(source::VEHICLE), 20.0);
        assert!(judge(&c, FaultKind::ControllerOscillation, ctl, &o).0);
        // A node's silence caught on one bogie is still not enough.
        let o = caught("sensor-frame-stale", Some(source::channel_a(0)), 16.0);
        assert!(!judge(&c, FaultKind::Dropout, Target::Node(NodeKind::Sensors), &o).0);
    }

    #[test]
    fn the_target_s_wheelsets_are_its_bogie_s_or_all() {
        assert_eq!(target_wheelsets(WS4_B), vec![2, 3]);
        assert_eq!(target_wheelsets(Target::Actuator(0)), vec![0, 1]);
        assert_eq!(target_wheelsets(Target::Gyro(1)), vec![2, 3]);
        assert_eq!(target_wheelsets(Target::Odometer), vec![0, 1, 2, 3]);
        assert_eq!(
            target_wheelsets(Target::Node(NodeKind::Controller)),
            vec![0, 1, 2, 3]
        );
    }

    #[test]
    fn every_kind_of_the_matrix_has_a_check_that_may_catch_it() {
        for kind in FaultKind::ALL {
            for case in super::super::cases_of(kind) {
                let t = case.target;
                assert!(!accepted_codes(kind, t).is_empty(), "{kind:?} {t:?}");
                for code in accepted_codes(kind, t) {
                    assert!(
                        *code == PERMIT_TIMEOUT
                            || supervisor::FaultCode::ALL.iter().any(|f| f.name() == *code),
                        "{code} is no fault code"
                    );
                }
            }
        }
    }
}
