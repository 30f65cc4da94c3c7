//! Whole runs in the simulation runtime.

use plant::stability::critical_speed;
use plant::{Variant, Vehicle};
use railsteer::config::Config;
use railsteer::record::to_csv;
use railsteer::runfolder::sha256_hex;
use railsteer::simrun;
use railsteer::summary::summarise;

fn baseline_summary(variant: Variant) -> railsteer::summary::Summary {
    let cfg = Config::baseline();
    let out = simrun::run(&cfg, variant);
    summarise(&cfg, &out, "", 0.0)
}

/// The paper's Fig. 7 and 13 for the conventional vehicle: all wheelsets run
/// outwards, the front wheelset of each bogie is in flange contact and the
/// rear ones are not, the front ones have larger angles of attack, and the
/// largest wear index is at a front outer wheel, in the paper's order of
/// size (max 0.72, min 0.14).
#[test]
fn conventional_vehicle_curves_like_the_papers_fig_7() {
    let s = baseline_summary(Variant::Conventional);
    let w = &s.wheelsets;
    for ws in w {
        assert!(
            ws.lateral_offset_mm_mean > 1.0,
            "wheelset {} not outwards",
            ws.wheelset
        );
    }
    for front in [0, 2] {
        assert!(
            w[front].flange_contact,
            "front wheelset {} not in flange contact",
            front + 1
        );
        assert!(w[front].lateral_offset_mm_max > 7.5);
        assert!(
            !w[front + 1].flange_contact,
            "rear wheelset {} in flange contact",
            front + 2
        );
        assert!(
            w[front].angle_of_attack_mrad_mean > 3.0 * w[front + 1].angle_of_attack_mrad_mean.abs()
        );
    }
    let wear: Vec<(usize, bool, f64)> = w
        .iter()
        .flat_map(|x| {
            [
                (x.wheelset, true, x.wear_index_outer_mean),
                (x.wheelset, false, x.wear_index_inner_mean),
            ]
        })
        .collect();
    let max = wear.iter().max_by(|a, b| a.2.total_cmp(&b.2)).unwrap();
    let min = wear.iter().min_by(|a, b| a.2.total_cmp(&b.2)).unwrap();
    assert!(
        max.0 == 1 || max.0 == 3,
        "largest wear at wheelset {}",
        max.0
    );
    assert!(max.1, "largest wear on an inner wheel");
    assert!((0.3..1.2).contains(&max.2), "max wear index {}", max.2);
    assert!((0.03..0.3).contains(&min.2), "min wear index {}", min.2);
    assert!((s.reference_offset_mm - 0.7175 * 0.43 / (0.05 * 300.0) * 1e3).abs() < 1e-9);
}

/// Eq. (7) for the active bogie's conicity: 5.14 mm (the paper prints 5.13).
#[test]
fn reference_offset_of_the_active_bogie_is_eq_7() {
    let s = baseline_summary(Variant::Active);
    assert!(
        (s.reference_offset_mm - 5.14).abs() < 0.005,
        "{}",
        s.reference_offset_mm
    );
}

/// Determinism: the same config and seed give a bit-identical time series.
#[test]
fn the_same_run_twice_gives_identical_digests() {
    let cfg = Config::baseline();
    let a = sha256_hex(to_csv(&simrun::run(&cfg, Variant::Conventional).rows).as_bytes());
    let b = sha256_hex(to_csv(&simrun::run(&cfg, Variant::Conventional).rows).as_bytes());
    assert_eq!(a, b);
    let c = sha256_hex(to_csv(&simrun::run(&cfg, Variant::Active).rows).as_bytes());
    assert_ne!(a, c, "two different vehicles cannot give the same series");
}

/// Amplitude of wheelset 1's lateral motion in a time window.
fn amplitude_mm(out: &simrun::SimOutcome, from_s: f64, to_s: f64) -> f64 {
    out.rows
        .iter()
        .filter(|r| r.t_s >= from_s && r.t_s < to_s)
        .map(|r| r.wheelsets[0].lateral_m.abs() * 1e3)
        .fold(0.0, f64::max)
}

/// The time simulation agrees with the eigenvalue analysis: on straight
/// track, a 1 mm disturbance of wheelset 1 dies out at 90 % of the computed
/// critical speed and grows into hunting (up to the flange) at 110 %.
#[test]
fn hunting_appears_above_the_computed_critical_speed_and_not_below() {
    for variant in [Variant::Active, Variant::Conventional] {
        let base = Config::baseline();
        let v = Vehicle::new(&base.vehicle, &base.contact, variant, 20.0);
        let vc_kmh = critical_speed(&v, 5.0, 200.0, 5.0).expect("a critical speed") * 3.6;
        for (factor, hunts) in [(0.9, false), (1.1, true)] {
            let cfg = tests::config(&format!(
                "[run]\nspeed-kmh = {}\nduration-s = 12\nwindow-s = [0, 12]\n\
                 initial-lateral-offset-mm = [1.0, 0.0, 0.0, 0.0]\n\
                 [[track.segment]]\nkind = \"straight\"\nlength-m = 5000\n",
                vc_kmh * factor
            ));
            let out = simrun::run(&cfg, variant);
            let late = amplitude_mm(&out, 10.0, 12.0);
            if hunts {
                assert!(late > 3.0, "{variant:?} at {factor} Vc: 1 mm -> {late} mm");
            } else {
                assert!(late < 0.2, "{variant:?} at {factor} Vc: 1 mm -> {late} mm");
            }
        }
    }
}

/// Both passive variants are stable well above 80 km/h (linear analysis).
#[test]
fn both_passive_variants_are_stable_well_above_80_kmh() {
    let base = Config::baseline();
    for variant in [Variant::Conventional, Variant::Active] {
        let v = Vehicle::new(&base.vehicle, &base.contact, variant, 20.0);
        let vc = critical_speed(&v, 5.0, 200.0, 5.0).unwrap() * 3.6;
        assert!(vc > 1.5 * 80.0, "{variant:?}: {vc} km/h");
    }
}
