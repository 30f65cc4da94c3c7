//! Fail-safe supervision in simulation mode: the built-in fault campaign
//! within its budgets, and no false alarm in ten minutes of curves.

use plant::track::SegmentSpec;
use plant::Variant;
use railsteer::campaign;
use railsteer::config::Config;
use stack::simrun;

#[test]
fn every_case_of_the_campaign_is_detected_in_budget_and_ends_passive() {
    let cfg = Config::baseline();
    let r = campaign::run(&cfg, &cfg.jobs.campaign);
    // The whole matrix: five channel kinds on two channels, the gyro on
    // both bogies, the dropout, four node kinds on three nodes, two
    // actuator kinds on two actuators, the supervisor killed, the map
    // offset, a runaway either way on two actuators, an inverted and an
    // oscillating output on the whole controller and on one actuator: 39
    // cases, at each of three onsets.
    assert_eq!(r.cases.len(), 117, "the whole matrix ran");
    for c in &r.cases {
        assert!(c.pass == c.failures.is_empty(), "{c:?}");
    }
    // The only failures are the half-FTTI rule where no reaction can meet
    // it: a drive running away, or an output oscillating through the force
    // limit, in the body of the curve reaches its end stop in 11 to 13 ms,
    // sooner than twice the time the drive's curving force (12.6 kN at
    // wheelset 1) takes to come off at its rate limit. Even there the
    // reaction keeps the mechanism off its stop.
    assert_eq!(r.failed, r.infeasible, "\n{}", campaign::table(&r));
    for c in r.cases.iter().filter(|c| !c.pass) {
        let what = format!("{} {} {} {}", c.kind, c.target, c.value, c.onset);
        assert!(
            ["actuator-runaway", "controller-oscillation"].contains(&c.kind.as_str()),
            "{what}"
        );
        assert_eq!(c.onset, "curve", "{what}");
        assert_eq!(c.failures.len(), 1, "{what}: {:?}", c.failures);
        assert!(c.failures[0].contains("no reaction can"), "{what}");
        assert!(c.reaction_floor_ms > c.ftti_ms.unwrap() / 2.0, "{what}");
        assert_eq!(c.hazard_reached, None, "{what}");
    }
    // Everywhere else the half-FTTI rule holds where there is a hazard,
    // and no case reaches one with its reaction.
    for c in &r.cases {
        let what = format!("{} {} {} {}", c.kind, c.target, c.value, c.onset);
        assert_eq!(c.hazard_reached, None, "{what}");
        if let (Some(margin), false) = (c.ftti_margin_ms, c.infeasible) {
            assert!(margin >= 0.0, "{what}: margin {margin} ms");
        }
        // The faults that push lead to a hazard without a reaction; those
        // that only stop the steering leave the bogie on its passive
        // suspension, which reaches none within the horizon.
        let pushes = [
            "actuator-runaway",
            "command-inverted",
            "controller-oscillation",
        ]
        .contains(&c.kind.as_str());
        assert_eq!(c.ftti_ms.is_some(), pushes, "{what}");
        // A drive leaving its model, or an output its monitor did not
        // compute, is seen in the first sample it shows.
        if ["actuator-runaway", "controller-oscillation"].contains(&c.kind.as_str()) {
            assert_eq!(c.detection_ms, Some(1.0), "{what}");
        }
        if c.kind == "command-inverted" {
            let code = c.code.as_deref().unwrap_or("");
            assert!(
                ["command-disagreement", "command-jump"].contains(&code),
                "{what}: {code}"
            );
        }
    }
    for c in &r.cases {
        let what = format!("{} {} {}", c.kind, c.target, c.onset);
        if c.latent {
            // Only an actuator asked for nothing may go unseen: a lost
            // force on straight track, or a jam where the stroke need not
            // move (straight track, steady curving). In the transition
            // every actuator fault must be seen. A map offset in the body
            // of the curve changes nothing the controller steers by.
            // Command faults count from the first command they change.
            match c.kind.as_str() {
                "actuator-force-lost" => assert_eq!(c.onset, "straight", "{what}"),
                "actuator-jammed" => assert_ne!(c.onset, "transition", "{what}"),
                "map-offset" => assert_eq!(c.onset, "curve", "{what}"),
                _ => panic!("{what} may not be latent"),
            }
            continue;
        }
        assert!(c.detected, "{what}");
        assert!(c.detection_ms.unwrap() <= c.budget_ms, "{what}");
        assert!(
            c.passive_ms.unwrap() <= cfg.jobs.campaign.passive_ms,
            "{what}"
        );
        assert!(!c.actuation_while_latched, "{what}");
        assert!(!c.flange_by_reaction, "{what}");
        // The supervisor latched, or (dead) the actuators' watchdog acted.
        if c.kind == "supervisor-killed" {
            assert_eq!(c.code.as_deref(), Some("permit-timeout"), "{what}");
        } else {
            assert_eq!(c.final_mode, "latched", "{what}");
        }
    }
    // A map wrong by 20 m is caught where the curvature changes.
    for c in r
        .cases
        .iter()
        .filter(|c| c.kind == "map-offset" && !c.latent)
    {
        assert_eq!(
            c.code.as_deref(),
            Some("curvature-disagreement"),
            "{}",
            c.onset
        );
    }
    // Every plausibility fault visible in one sample is seen in that sample.
    for c in r
        .cases
        .iter()
        .filter(|c| ["nan", "bias-step"].contains(&c.kind.as_str()))
    {
        assert_eq!(c.detection_ms, Some(0.0), "{} {}", c.kind, c.target);
    }
}

/// Counted without the end stops, the faults that push reach the track
/// forces' limits only later: a runaway not within the horizon at all (its
/// end stop holds the wheelset short of Nadal and Prud'homme), an inverted
/// or oscillating output the track-shift limit after 85 ms or more (one
/// inverted rear actuator mostly never, one oscillating actuator on
/// straight track not always). Then every case passes the half-FTTI rule.
#[test]
fn without_the_end_stops_as_a_hazard_every_case_passes() {
    use railsteer::campaign::hazard::HazardKind;
    let cfg = Config::baseline();
    let mut c = cfg.jobs.campaign.clone();
    c.hazards = vec![
        HazardKind::DerailmentQuotient,
        HazardKind::WheelClimb,
        HazardKind::TrackShift,
    ];
    let r = campaign::run(&cfg, &c);
    assert_eq!(r.failed, 0, "\n{}", campaign::table(&r));
    for c in &r.cases {
        let what = format!("{} {} {} {}", c.kind, c.target, c.value, c.onset);
        match c.kind.as_str() {
            "actuator-runaway" => assert_eq!(c.ftti_ms, None, "{what}"),
            "command-inverted" | "controller-oscillation" => {
                // One inverted rear actuator may hold its wheelset on the
                // end stop without ever shifting the track; the whole
                // controller's output, inverted or oscillating, shifts it.
                // So may one oscillating actuator, but on straight track
                // only just, seconds into a run of the wheelset beating on
                // its stops, where the time depends on the last digits of
                // the numerics: 3.3 s at 43.9 kN against Prud'homme's 43.7
                // with one RK4 step per tick, 4.3 s with four, beyond the
                // run's end with Heun's method.
                let whole = c.target == "controller";
                assert!(c.hazard.is_some() || !whole, "{what}");
                if let Some(h) = &c.hazard {
                    assert!(h.starts_with("track-shift"), "{what}: {h}");
                    assert!(c.ftti_ms.unwrap() >= 85.0, "{what}");
                }
            }
            _ => {}
        }
    }
}

#[test]
fn ten_minutes_of_alternating_curves_trip_nothing() {
    let mut cfg = Config::baseline();
    let mut segments = vec![SegmentSpec::Straight { length_m: 60.0 }];
    for i in 0..14 {
        let right = i % 2 == 0;
        segments.push(SegmentSpec::Transition { length_m: 85.0 });
        segments.push(SegmentSpec::Curve {
            length_m: 600.0,
            radius_m: 300.0,
            cant_mm: 152.0,
            direction: if right {
                plant::track::Direction::Right
            } else {
                plant::track::Direction::Left
            },
        });
        segments.push(SegmentSpec::Transition { length_m: 85.0 });
        segments.push(SegmentSpec::Straight { length_m: 100.0 });
    }
    cfg.track.segment = segments;
    cfg.run.duration_s = 600.0;
    cfg.run.window_s = [15.0, 600.0];
    cfg.run.record_interval_ms = 100;
    cfg.validate(std::path::Path::new("<test>")).unwrap();
    let out = simrun::run(&cfg, Variant::Active);
    assert_eq!(out.faults, Vec::new(), "no false alarm");
    assert_eq!(out.final_mode, Some(rt_core::msg::Mode::Active));
    let last = out.rows.last().unwrap();
    assert!(last.t_s >= 599.9, "ran ten minutes: {}", last.t_s);
}

/// The jam's and the map offset's detection take metres of track, not a
/// time, and their budgets are metres (`detect-jam-m`, `detect-map-m`). At
/// 20 km/h, with the onsets at the paper's track positions, the campaign's
/// jams in the entry transition are seen after 6.2 and 3.6 m (1.1 s and
/// 0.66 s; 7.0 and 7.9 m at 75 km/h) and its map offset there after 11.7 m
/// (2.1 s; 12.9 m at 75 km/h), each by its own check, within 10 m and
/// 30 m. At 40 km/h the map offset in the transition is seen by the map
/// check after 12.1 m: wheelset 1 converges on the wrong reference at a
/// standing stroke, and the jam check took that for a jam (after 11.2 m)
/// until it discounted the force change the wheelset's offset explains. A
/// map offset on straight track first shows where the map's transition
/// comes, and counts from there: the case runs until its budget
/// from then has passed (at 75 km/h with the onset at 0.6 s, 12.5 m, it
/// showed after the run's first 1.94 s had ended, and was reported as not
/// detected; it is caught 529 ms after it shows, as from 1.5 s).
#[test]
fn jams_and_map_offsets_are_caught_within_their_metres_of_track_at_low_speed() {
    let specs: Vec<_> = campaign::matrix_cases().collect();
    let count = campaign::case_count(&Config::baseline().jobs.campaign);
    for (v, kind, onset, straight_s) in [
        (20.0, "actuator-jammed", "transition", 5.625),
        (20.0, "map-offset", "transition", 5.625),
        (40.0, "map-offset", "straight", 2.812),
        (40.0, "map-offset", "transition", 2.812),
        (75.0, "map-offset", "straight", 0.6),
    ] {
        let mut cfg = Config::baseline();
        cfg.run.speed_kmh = v;
        cfg.run.substeps = if v < 40.0 { 2 } else { 1 };
        let mut c = cfg.jobs.campaign.clone();
        c.onsets_s = c.onsets_s.map(|t| t * 75.0 / v);
        c.onsets_s[0] = straight_s;
        let labels = campaign::CampaignConfig::ONSET_LABELS;
        let o = labels.iter().position(|&l| l == onset).unwrap();
        let picked: Vec<_> = specs
            .iter()
            .enumerate()
            .filter(|(_, s)| s.kind.name() == kind)
            .map(|(k, _)| k * labels.len() + o)
            .collect();
        for k in picked {
            let shard = railsteer::sweep::Shard {
                index: k + 1,
                count,
            };
            let r = campaign::run_cases(&cfg, &c, Some(shard));
            let case = &r[0];
            let what = format!("{kind} on {} at {v} km/h, {onset}", case.target);
            assert_eq!((case.kind.as_str(), case.onset.as_str()), (kind, onset));
            assert!(case.pass, "{what}: {:?}", case.failures);
            assert!(!case.latent, "{what}");
            let after_m = case.detection_ms.unwrap() * 1e-3 * v / 3.6;
            let budget_m = match kind {
                "actuator-jammed" => c.detect_jam_m,
                _ => c.detect_map_m,
            };
            assert!(after_m <= budget_m, "{what}: after {after_m:.1} m");
            assert_eq!(case.budget_ms, budget_m / (v / 3.6) * 1e3, "{what}");
        }
    }
}

/// After a fault withdraws one bogie, the other steers on by the map, and
/// the map check goes on for it: a channel of wheelset 1 lost on straight
/// track, then a map 20 m off in the entry transition, is caught by
/// `curvature-disagreement` 488 ms into the transition, withdrawing the
/// car. Before, the check rested from the first fault on, and the wrong
/// map was caught only when the stroke check took wheelset 3's converging
/// on the wrong reference for a jam, 639 ms in.
#[test]
fn a_map_offset_after_one_bogies_fault_is_caught_by_the_map_check() {
    let cfg = Config::baseline();
    let plan = stack::faults::FaultPlan::parse(
        "[[fault]]\nkind = \"nan\"\ntarget = \"ws1-a\"\nat-s = 1.5\n\n\
         [[fault]]\nkind = \"map-offset\"\ntarget = \"odometer\"\nat-s = 4.5\n",
        std::path::Path::new("plan.toml"),
    )
    .unwrap();
    let mut h = stack::faults::Injector::new(&plan, 1e-3, 1, &cfg.actuators);
    let out = simrun::run_with(&cfg, Variant::Active, &mut h);
    let found: Vec<_> = out
        .faults
        .iter()
        .map(|f| (f.code, f.source, f.detected_ns / 1_000_000))
        .collect();
    use supervisor::fault::source;
    use supervisor::FaultCode;
    assert_eq!(
        found,
        [
            (FaultCode::NonFinite, source::channel_a(0), 1500),
            (FaultCode::CurvatureDisagreement, source::VEHICLE, 4988),
        ]
    );
}

/// A power cut instead of the ramp (`withdrawal = "torque-off"`, 1 ms):
/// the runaways and oscillating outputs in the body of the curve, three of
/// which no ramped reaction can take off in half their fault tolerance
/// time, are passive 5 to 6 ms after their onset and pass; at 1.5 ms the
/// force falls no sooner than down the ramp, and they fail again.
#[test]
fn with_the_power_stage_cut_the_faults_that_push_in_the_curve_pass() {
    let specs: Vec<_> = campaign::matrix_cases().collect();
    let labels = campaign::CampaignConfig::ONSET_LABELS;
    let curve = labels.iter().position(|&l| l == "curve").unwrap();
    let cut = |torque_off_s: f64| {
        let mut cfg = Config::baseline();
        cfg.actuators.withdrawal = actuators::Withdrawal::TorqueOff;
        cfg.actuators.torque_off_s = torque_off_s;
        let c = cfg.jobs.campaign.clone();
        let count = campaign::case_count(&c);
        specs
            .iter()
            .enumerate()
            .filter(|(_, s)| {
                ["actuator-runaway", "controller-oscillation"].contains(&s.kind.name())
            })
            .flat_map(|(k, _)| {
                let shard = railsteer::sweep::Shard {
                    index: k * labels.len() + curve + 1,
                    count,
                };
                campaign::run_cases(&cfg, &c, Some(shard))
            })
            .collect::<Vec<_>>()
    };
    let cases = cut(1e-3);
    assert_eq!(cases.len(), 6);
    for c in &cases {
        let what = format!("{} {} {}", c.kind, c.target, c.value);
        assert_eq!(c.onset, "curve", "{what}");
        assert!(c.pass && !c.infeasible, "{what}: {:?}", c.failures);
        let reaction = c.reaction_ms.unwrap();
        assert!((5.0..=6.0).contains(&reaction), "{what}: {reaction} ms");
        assert!(c.ftti_margin_ms.unwrap() >= 0.0, "{what}");
    }
    let slower = cut(1.5e-3);
    assert_eq!(slower.iter().filter(|c| !c.pass).count(), 4);
}
