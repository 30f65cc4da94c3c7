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
    assert_eq!(r.failed, 0, "\n{}", campaign::table(&r));
    // The whole matrix: five channel kinds on two channels, the gyro on
    // both bogies, the dropout, four node kinds on three nodes, two
    // actuator kinds on two actuators, the supervisor killed, the map
    // offset: 31 cases, at each of three onsets.
    assert_eq!(r.cases.len(), 93, "the whole matrix ran");
    for c in &r.cases {
        assert!(c.pass == c.failures.is_empty(), "{c:?}");
    }
    for c in &r.cases {
        let what = format!("{} {} {}", c.kind, c.target, c.onset);
        if c.latent {
            // Only an actuator asked for nothing may go unseen: a lost
            // force on straight track, or a jam where the stroke need not
            // move (straight track, steady curving). In the transition
            // every actuator fault must be seen. A map offset in the body
            // of the curve changes nothing the controller steers by.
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
