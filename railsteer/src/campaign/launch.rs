//! The process-mode campaign: every case a real launch with its fault plan,
//! judged from the run folder the launch leaves.

use super::hazard::{Hazard, HazardWatch};
use super::rule;
use super::sim::{case_after_s, fault_tolerance, passive_reference};
use super::{cases_of, report, CampaignConfig, CampaignReport, CaseReport, CaseSpec};
use crate::process::launch::{launch, LaunchOptions, LaunchOutcome};
use stack::config::Config;
use stack::faults::{FaultKind, Target};
use stack::node::report::{read_json, PlantReport};

/// The process-mode campaign: each kind once, on its first target, with
/// its onset in the entry transition, through the real process set (a
/// launch per case, about 6 s each). Times come from the recorded rows at
/// 1 ms. Signal faults count from the plant time the launcher sent the
/// signal (it looks at plant time every 5 ms). The fault tolerance time a
/// case's reaction is held against is the simulation's (the vehicle's
/// physics, with no reaction, owes nothing to scheduling).
pub fn run_launch(
    cfg: &Config,
    c: &CampaignConfig,
    out: &std::path::Path,
) -> anyhow::Result<CampaignReport> {
    Ok(report("launch", run_launch_cases(cfg, c, out, None)?))
}

/// How many cases the process-mode campaign has: one per kind.
pub fn launch_case_count() -> usize {
    FaultKind::ALL.len()
}

/// Runs the process-mode cases that `shard` picks (all without one), one
/// after the other (each is a launch of the whole process set: two at once
/// would share the cores), each announced in the log (the launches write
/// their own lines to the terminal, which a progress bar would garble).
pub fn run_launch_cases(
    cfg: &Config,
    c: &CampaignConfig,
    out: &std::path::Path,
    shard: Option<crate::sweep::Shard>,
) -> anyhow::Result<Vec<CaseReport>> {
    if cfg.io.backend != stack::config::IoBackend::Sim {
        return Err(stack::config::ConfigError::Range {
            path: "--mode launch".into(),
            error: rt_core::param::ParamError {
                key: "io.backend".into(),
                value: cfg.io.backend.name().into(),
                expected: "`sim` for the process-mode campaign (it jams the mechanism and reads \
                           the plant's rows); behind a UDP link run single plans with \
                           `launch --faults`"
                    .into(),
            },
        }
        .into());
    }
    let onset_s = c.onsets_s[1];
    let mut cases = Vec::new();
    let kinds: Vec<FaultKind> = FaultKind::ALL
        .into_iter()
        .enumerate()
        .filter(|(k, _)| shard.is_none_or(|s| s.picks(*k)))
        .map(|(_, kind)| kind)
        .collect();
    let n = kinds.len();
    for (i, kind) in kinds.into_iter().enumerate() {
        let spec = cases_of(kind)[0];
        tracing::info!(
            "campaign case {} of {n}: {} on {}",
            i + 1,
            kind.name(),
            spec.target.name()
        );
        let target = spec.target;
        let (ftti, effect_s) = fault_tolerance(cfg, c, spec.fault(onset_s), onset_s);
        let after_s = case_after_s(cfg, c, kind, onset_s, (ftti.as_ref(), effect_s));
        let reference = passive_reference(cfg, onset_s, after_s);
        let mut case_cfg = cfg.clone();
        case_cfg.run.duration_s = onset_s + after_s;
        case_cfg.run.window_s = [0.0, case_cfg.run.duration_s];
        case_cfg.run.record_interval_ms = 1;
        case_cfg.launch.prefix = String::new();
        let plan = write_plan(out, spec, onset_s)?;
        let mut spoiled = Vec::new();
        let case = loop {
            let run = launch(LaunchOptions {
                cfg: case_cfg.clone(),
                duration_s: None,
                out: out.join("cases"),
                status: false,
                faults: Some(plan.clone()),
                load: false,
            })?;
            let mut case = judge(cfg, c, spec, (onset_s, reference, ftti.clone()), &run)?;
            let host = run.summary.launch.as_ref().map(|l| &l.host);
            let Some(why) = spoiled_by(&case, &run.summary.faults, host) else {
                case.spoiled = spoiled;
                break case;
            };
            let why = format!("{}: {why}", run.dir.display());
            tracing::warn!(
                "{} on {}: spoiled by the host: {why}",
                kind.name(),
                target.name()
            );
            spoiled.push(why);
            if spoiled.len() > c.reruns as usize {
                case.spoiled = spoiled;
                case.pass = false;
                case.inconclusive = true;
                break case;
            }
        };
        cases.push(case);
    }
    Ok(cases)
}

/// Why the host spoiled a case's run, if it did: the supervisor latched a
/// fault before the onset (the bogie was passive before the fault began:
/// the run says nothing of it), or the case failed with an outage of the
/// host (every node, or every node of one CPU, stopped for longer than the
/// checks allow) between the onset and the end of its detection budget.
fn spoiled_by(
    case: &CaseReport,
    faults: &[crate::summary::FaultSummary],
    host: Option<&crate::host::HostReport>,
) -> Option<String> {
    let stall_text = |st: &crate::host::HostStall| {
        format!(
            "{} stopped {:.1} ms at {:.3} s (longest gap {:.1} ms{})",
            st.scope,
            st.all_stopped_ms,
            st.from_s,
            st.longest_gap_ms,
            st.steal_ms
                .map(|m| format!(", steal {m:.0} ms"))
                .unwrap_or_default()
        )
    };
    if let Some(f) = faults.iter().find(|f| f.detected_s < case.onset_s - 1e-3) {
        let cause = host
            .and_then(|h| {
                h.faults
                    .iter()
                    .find(|x| x.code == f.code && x.stall.is_some())
            })
            .and_then(|x| host?.stalls.get(x.stall?))
            .map_or("no outage of the host explains it".to_string(), stall_text);
        return Some(format!(
            "{} latched at {:.3} s, before the onset at {:.3} s; {cause}",
            f.code, f.detected_s, case.onset_s
        ));
    }
    if case.pass {
        return None;
    }
    let until = case.onset_s
        + (case
            .detection_ms
            .unwrap_or(case.budget_ms)
            .max(case.budget_ms))
            * 1e-3;
    let outage = host?.stalls.iter().find(|st| {
        st.outage
            && st.span_s[1] >= case.onset_s - crate::host::TIE_WINDOW_S
            && st.span_s[0] <= until
    })?;
    Some(format!(
        "it failed ({}) with an outage of the host around the detection: {}",
        case.failures.join("; "),
        stall_text(outage)
    ))
}

/// Writes the one-fault plan of a case from `onset_s` (a frozen node for
/// 0.2 s).
fn write_plan(
    out: &std::path::Path,
    spec: CaseSpec,
    onset_s: f64,
) -> anyhow::Result<std::path::PathBuf> {
    let f = spec.fault(onset_s);
    let plan = out.join(format!("{}-{}.toml", f.kind.name(), f.target.name()));
    let duration = f
        .duration_s
        .map_or(String::new(), |d| format!("duration-s = {d}\n"));
    let value = if f.kind.takes_value() {
        format!("value = {:?}\n", f.value)
    } else {
        String::new()
    };
    std::fs::write(
        &plan,
        format!(
            "[[fault]]\nkind = \"{}\"\ntarget = \"{}\"\nat-s = {onset_s}\n{value}{duration}",
            f.kind.name(),
            f.target.name(),
        ),
    )?;
    Ok(plan)
}

/// Judges one case from its launch's run folder: detection from the first
/// fault the supervisor reported at or after the onset (for a killed
/// supervisor, the actuators' own watchdog), passive from the plant's
/// rows, against the budgets and the passive bogie's own flange contact
/// (`reference`: its largest offset, and whether it touched the flange),
/// and against the fault tolerance time `ftti` (its hazard, and ms).
fn judge(
    cfg: &Config,
    c: &CampaignConfig,
    spec: CaseSpec,
    (onset_s, reference, ftti): (f64, (f64, bool), Option<(Hazard, f64)>),
    run: &LaunchOutcome,
) -> anyhow::Result<CaseReport> {
    let (kind, target) = (spec.kind, spec.target);
    let rows: PlantReport = read_json(&run.dir.join("nodes").join("plant-rows.json"))?;
    // A signal fault starts when the launcher sent the signal (it looks
    // at plant time every 5 ms); a data fault at its plan time.
    let sent: Vec<Option<f64>> =
        read_json(&run.dir.join("nodes").join("signals.json")).unwrap_or_default();
    let onset_s = sent.first().copied().flatten().unwrap_or(onset_s);
    let s = &run.summary;
    let floor_n = super::passive_floor_n(&cfg.actuators);
    let first = s.faults.iter().find(|f| f.detected_s >= onset_s - 1e-3);
    let after: Vec<&stack::record::Row> = rows
        .rows
        .iter()
        .filter(|r| r.t_s >= onset_s - 1e-9)
        .collect();
    let watchdog = after
        .iter()
        .find(|r| {
            r.active
                .is_some_and(|a| a.wheelsets.iter().all(|w| !w.enabled))
        })
        .map(|r| r.t_s);
    let (detected_s, code, source): (Option<f64>, Option<String>, Option<u16>) = match (first, kind)
    {
        (Some(f), _) => (Some(f.detected_s), Some(f.code.clone()), Some(f.source)),
        (None, FaultKind::SupervisorKilled) => (
            watchdog,
            watchdog.map(|_| rule::PERMIT_TIMEOUT.to_string()),
            None,
        ),
        (None, _) => (None, None, None),
    };
    let wheelsets = rule::passive_wheelsets(target, source);
    let passive_s = detected_s.and_then(|d| {
        after
            .iter()
            .filter(|r| r.t_s >= d - 1e-9)
            .find(|r| {
                r.active.is_some_and(|a| {
                    wheelsets
                        .iter()
                        .all(|&w| a.wheelsets[w].force_n.abs() < floor_n)
                })
            })
            .map(|r| r.t_s)
    });
    let pushed_again = passive_s.is_some_and(|p| {
        after.iter().filter(|r| r.t_s > p).any(|r| {
            r.active.is_some_and(|a| {
                wheelsets
                    .iter()
                    .any(|&w| a.wheelsets[w].force_n.abs() >= floor_n)
            })
        })
    });
    let tick_s = cfg.run.tick_us as f64 * 1e-6;
    let mut watch = HazardWatch::new(cfg, &c.hazards);
    for r in &after {
        watch.check_row((r.t_s / tick_s).round() as u64, r);
    }
    let hazard_reached = watch.first().map(|h| h.to_string());
    let max_offset_m = after
        .iter()
        .flat_map(|r| r.wheelsets.iter().map(|w| w.lateral_m.abs()))
        .fold(0.0, f64::max);
    let flange = after
        .iter()
        .any(|r| r.wheelsets.iter().any(|w| w.flange_n != 0.0));
    let demanded = match (target, kind) {
        // A jam matters once the force has to change.
        (Target::Actuator(w), FaultKind::ActuatorJammed) => {
            let mut forces = after
                .iter()
                .filter_map(|r| r.active.map(|a| a.wheelsets[w].force_n));
            let f0 = forces.next().unwrap_or(0.0);
            forces.any(|f| (f - f0).abs() > cfg.supervisor.jam_force_change_n)
        }
        (Target::Actuator(w), _) => after.iter().any(|r| {
            r.active
                .is_some_and(|a| a.wheelsets[w].reference_m.abs() > 0.0)
        }),
        _ => true,
    };
    let detection_ms = detected_s.map(|d| ((d - onset_s) * 1e3).max(0.0));
    let passive_ms = match (passive_s, detected_s) {
        (Some(p), Some(d)) => Some(((p - d) * 1e3).max(0.0)),
        _ => None,
    };
    let reaction_ms = passive_s.map(|p| ((p - onset_s) * 1e3).max(0.0));
    // As in the simulation campaign: a sample, then the forces of that
    // sample down to the passive floor.
    let seen_force_n = after
        .iter()
        .find(|r| r.t_s >= onset_s + tick_s - 1e-9)
        .and_then(|r| r.active)
        .map_or(0.0, |a| {
            wheelsets
                .iter()
                .map(|&w| a.wheelsets[w].force_n.abs())
                .fold(0.0, f64::max)
        });
    let reaction_floor_ms = super::reaction_floor_ms(&cfg.actuators, tick_s, seen_force_n);
    let latent = detected_s.is_none()
        && matches!(
            kind,
            FaultKind::ActuatorForceLost | FaultKind::ActuatorJammed
        )
        && !demanded;
    let budget_ms = c.budget_ms(kind, cfg.run.speed_kmh);
    let flange_by_reaction = rule::flange_by_reaction(flange, max_offset_m, reference);
    let observed = rule::Observed {
        detection: detection_ms.map(|after_ms| rule::Detection {
            code: code.clone().unwrap_or_default(),
            source,
            after_ms,
        }),
        passive_ms,
        reaction_ms,
        reaction_floor_ms,
        ftti,
        hazard_reached: hazard_reached.clone(),
        pushed_again,
        latent,
        flange_by_reaction,
        budget_ms,
    };
    let (pass, failures) = rule::judge(c, kind, target, &observed);
    Ok(CaseReport {
        kind: kind.name().into(),
        target: target.name(),
        value: spec.value,
        onset: "transition".into(),
        onset_s,
        detected: detected_s.is_some(),
        code,
        detection_ms,
        budget_ms,
        passive_ms,
        reaction_ms,
        reaction_floor_ms,
        infeasible: observed.infeasible(),
        ftti_ms: observed.ftti.as_ref().map(|f| f.1),
        hazard: observed.ftti.as_ref().map(|f| f.0.to_string()),
        ftti_margin_ms: observed.ftti_margin_ms(),
        hazard_reached,
        actuation_while_latched: pushed_again,
        failures,
        max_offset_mm: max_offset_m * 1e3,
        flange_contact: flange,
        passive_max_offset_mm: reference.0 * 1e3,
        flange_by_reaction,
        final_mode: s
            .supervisor_mode_final
            .clone()
            .unwrap_or_else(|| "-".into()),
        latent,
        pass,
        spoiled: Vec::new(),
        inconclusive: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::host::{FaultCause, HostReport, HostStall};
    use crate::summary::FaultSummary;

    fn case(pass: bool) -> CaseReport {
        CaseReport {
            kind: "late".into(),
            target: "controller".into(),
            value: 20.0,
            onset: "transition".into(),
            onset_s: 4.5,
            detected: true,
            code: Some("command-stale".into()),
            detection_ms: Some(31.0),
            budget_ms: 20.0,
            passive_ms: Some(3.0),
            reaction_ms: Some(34.0),
            reaction_floor_ms: 1.0,
            infeasible: false,
            ftti_ms: None,
            hazard: None,
            ftti_margin_ms: None,
            hazard_reached: None,
            actuation_while_latched: false,
            failures: if pass {
                vec![]
            } else {
                vec!["detected 31 ms after the onset".into()]
            },
            max_offset_mm: 5.0,
            flange_contact: false,
            passive_max_offset_mm: 6.0,
            flange_by_reaction: false,
            final_mode: "latched".into(),
            latent: false,
            pass,
            spoiled: vec![],
            inconclusive: false,
        }
    }

    fn fault(code: &str, detected_s: f64) -> FaultSummary {
        FaultSummary {
            code: code.into(),
            target: "vehicle".into(),
            source: 0xffff,
            onset_s: detected_s - 0.015,
            detected_s,
            passive_s: Some(detected_s + 0.003),
        }
    }

    fn host(from_s: f64, longest_gap_ms: f64, tied: Option<(&str, f64)>) -> HostReport {
        HostReport {
            stalls: vec![HostStall {
                scope: "every node".into(),
                from_s,
                to_s: from_s + 0.08,
                all_stopped_ms: 80.0,
                longest_gap_ms,
                gaps_ms: Default::default(),
                span_s: [from_s, from_s + 0.1],
                steal_ms: Some(70.0),
                outage: longest_gap_ms > 15.0,
            }],
            faults: tied
                .map(|(code, t)| FaultCause {
                    code: code.into(),
                    detected_s: t,
                    stall: Some(0),
                    played_hole: None,
                    verdict: String::new(),
                })
                .into_iter()
                .collect(),
            ..HostReport::default()
        }
    }

    #[test]
    fn a_fault_latched_before_the_onset_spoils_the_run_with_its_evidence() {
        // The measured case: the whole VM stalled 100 ms at 3.4 s.
        let h = host(3.40, 100.0, Some(("sensor-frame-stale", 3.50)));
        let why = spoiled_by(&case(false), &[fault("sensor-frame-stale", 3.50)], Some(&h)).unwrap();
        assert!(why.contains("before the onset at 4.500 s"), "{why}");
        assert!(
            why.contains("every node stopped 80.0 ms at 3.400 s"),
            "{why}"
        );
        assert!(why.contains("steal 70 ms"), "{why}");
        // Even a case that passed says nothing then.
        assert!(spoiled_by(&case(true), &[fault("sensor-frame-stale", 3.50)], Some(&h)).is_some());
        // Without an outage to explain it, it is still no evidence of the
        // case, and the run says so.
        let why = spoiled_by(&case(true), &[fault("sensor-frame-stale", 3.50)], None).unwrap();
        assert!(why.contains("no outage of the host explains it"), "{why}");
    }

    #[test]
    fn a_failed_case_is_spoiled_only_by_an_outage_around_its_detection() {
        let late = [fault("command-stale", 4.531)];
        // An outage during the detection: spoiled.
        let h = host(4.50, 40.0, None);
        let why = spoiled_by(&case(false), &late, Some(&h)).unwrap();
        assert!(
            why.contains("it failed (detected 31 ms after the onset)"),
            "{why}"
        );
        // A stall shorter than the checks allow is no excuse.
        assert_eq!(
            spoiled_by(&case(false), &late, Some(&host(4.50, 12.0, None))),
            None
        );
        // Nor an outage long before or after it.
        assert_eq!(
            spoiled_by(&case(false), &late, Some(&host(2.0, 40.0, None))),
            None
        );
        assert_eq!(
            spoiled_by(&case(false), &late, Some(&host(4.7, 40.0, None))),
            None
        );
        // A case that passed through an outage passed.
        assert_eq!(spoiled_by(&case(true), &late, Some(&h)), None);
    }
}
