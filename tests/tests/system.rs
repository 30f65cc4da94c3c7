//! Whole runs in the simulation runtime.

// Tests, benchmarks and examples print to a terminal or to the test
// harness, which never goes away under them: the plain macros are fine.
#![allow(clippy::disallowed_macros)]

use plant::stability::critical_speed;
use plant::{Variant, Vehicle};
use railsteer::config::Config;
use railsteer::runfolder::sha256_hex;
use railsteer::summary::summarise;
use stack::record::to_csv;
use stack::simrun;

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

/// A run whose model the step cannot follow (its config built past the
/// config's check: a primary yaw damper of 1e6 N s/m needs 2 substeps)
/// says when it diverged, and its error says so and where the run is; a
/// run that stays finite says nothing.
#[test]
fn a_diverged_run_says_when_and_a_finite_one_says_nothing() {
    let mut cfg = Config::baseline();
    cfg.run.duration_s = 5.0;
    cfg.run.window_s = [1.0, 5.0];
    cfg.run.initial_lateral_offset_mm = [1.0, 0.0, 0.0, 0.0];
    cfg.vehicle.primary.longitudinal_damping_n_s_per_m = 1e6;
    let s = summarise(&cfg, &simrun::run(&cfg, Variant::Conventional), "", 0.0);
    let t = s.diverged_s.expect("one substep cannot follow the damper");
    assert!(t > 0.0 && t < 5.0, "{t}");
    let e = s
        .diverged(std::path::Path::new("runs/x"))
        .unwrap()
        .to_string();
    assert!(
        e.contains("diverged") && e.contains(&format!("from {t:.3} s on")),
        "{e}"
    );
    assert!(e.contains("runs/x"), "{e}");
    cfg.run.substeps = 2;
    let s = summarise(&cfg, &simrun::run(&cfg, Variant::Conventional), "", 0.0);
    assert_eq!(s.diverged_s, None);
    assert!(s.diverged(std::path::Path::new("runs/x")).is_none());
}

/// The config's step check is what the plant needs: on vehicles drawn at
/// random (speed 8-90 km/h, wheelset mass 0.35-2 times the default, a
/// primary yaw damper of 1e3-1e6 N s/m, a flange spring 1-200 times the
/// default), the fewest substeps the config accepts give the same curve
/// entry as four times as many: every wheelset's mean offset and wear
/// within 0.1 % (of 0.2 mm and 0.01 for values below those). In 11 of
/// the 12 draws the difference is below 1e-7; the stiffest flange (3.6e9
/// N/m on a 2.5 t wheelset at 20 km/h: ωh = 0.6 in flange contact at the
/// 2 substeps accepted) differs by 4e-4. The check asks for a step that
/// is stable with a margin, not for every oscillation finely resolved.
#[test]
fn the_fewest_substeps_the_config_accepts_give_a_converged_run() {
    // xorshift64*: a fixed sequence, no dependency.
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    let mut uniform = |lo: f64, hi: f64| {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        let u = (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * u
    };
    let path = std::path::Path::new("random vehicle");
    let mut more_than_one = 0;
    for case in 0..12 {
        let mut cfg = Config::baseline();
        cfg.run.duration_s = 12.0;
        cfg.run.window_s = [4.0, 12.0];
        cfg.run.start_position_m = 100.0;
        cfg.run.speed_kmh = uniform(8.0, 90.0);
        cfg.vehicle.wheelset_mass_kg *= 2f64.powf(uniform(-1.5, 1.0));
        cfg.vehicle.primary.longitudinal_damping_n_s_per_m = 10f64.powf(uniform(3.0, 6.0));
        cfg.contact.flange_stiffness_n_per_m *= 10f64.powf(uniform(0.0, 2.3));
        let n = (1..=64)
            .find(|&n| {
                cfg.run.substeps = n;
                cfg.validate(path).is_ok()
            })
            .unwrap_or_else(|| panic!("case {case}: no substeps up to 64 accepted"));
        more_than_one += usize::from(n > 1);
        let fewest = summarise(&cfg, &simrun::run(&cfg, Variant::Conventional), "", 0.0);
        cfg.run.substeps = 4 * n;
        let finer = summarise(&cfg, &simrun::run(&cfg, Variant::Conventional), "", 0.0);
        assert_eq!(fewest.diverged_s, None, "case {case} at {n} substeps");
        for (a, b) in fewest.wheelsets.iter().zip(&finer.wheelsets) {
            for (what, x, y, floor) in [
                (
                    "offset",
                    a.lateral_offset_mm_mean,
                    b.lateral_offset_mm_mean,
                    0.2,
                ),
                (
                    "outer wear",
                    a.wear_index_outer_mean,
                    b.wear_index_outer_mean,
                    0.01,
                ),
                (
                    "inner wear",
                    a.wear_index_inner_mean,
                    b.wear_index_inner_mean,
                    0.01,
                ),
            ] {
                assert!(
                    (x - y).abs() <= 1e-3 * y.abs().max(floor),
                    "case {case} ({} km/h, {n} substeps), wheelset {} {what}: {x} against {y}",
                    cfg.run.speed_kmh,
                    a.wheelset
                );
            }
        }
    }
    // The draw reaches past one substep (low speeds, a stiff damper).
    assert!(
        more_than_one >= 3,
        "only {more_than_one} cases needed more than one substep"
    );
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

/// The default controller: the supervisor starts passive, arms and runs
/// active through the curve; every wheelset stays within 0.2 mm of its
/// reference through the analysis window (rms and worst), settles within
/// 0.2 mm less than 1 s after it enters the circular curve, no wheelset
/// touches the flange, and the wear index falls by at least 95 % on every
/// wheel, inner and outer (issue 13).
#[test]
fn default_controller_tracks_within_a_fifth_of_a_millimetre_and_cuts_wear() {
    let cfg = Config::baseline();
    let active = simrun::run(&cfg, Variant::Active);
    let conv = simrun::run(&cfg, Variant::Conventional);
    assert_eq!(active.final_mode, Some(rt_core::msg::Mode::Active));
    assert!(active.faults.is_empty(), "{:?}", active.faults);
    let first = active.rows[0].active.unwrap();
    assert_eq!(
        rt_core::msg::Mode::from_u8(first.mode),
        rt_core::msg::Mode::Passive
    );
    let w = cfg.run.window_s;
    for i in 0..4 {
        let worst = active
            .rows
            .iter()
            .filter(|r| r.t_s >= w[0] && r.t_s <= w[1])
            .map(|r| (r.wheelsets[i].lateral_m - r.active.unwrap().wheelsets[i].reference_m).abs())
            .fold(0.0, f64::max);
        assert!(
            worst < 0.2e-3,
            "wheelset {}: {} mm off the reference",
            i + 1,
            worst * 1e3
        );
        assert!(
            active.rows.iter().all(|r| r.wheelsets[i].flange_n == 0.0),
            "wheelset {} touched the flange",
            i + 1
        );
    }
    let a = summarise(&cfg, &active, "", 0.0);
    let c = summarise(&cfg, &conv, "", 0.0);
    for (x, y) in a.wheelsets.iter().zip(&c.wheelsets) {
        for (wa, wc) in [
            (x.wear_index_outer_mean, y.wear_index_outer_mean),
            (x.wear_index_inner_mean, y.wear_index_inner_mean),
        ] {
            assert!(wa < 0.05 * wc, "wheelset {}: {wa} vs {wc}", x.wheelset);
        }
        assert!(x.actuator_stroke_mm_max.unwrap() < 30.0);
        // Its reference is Eq. (7) of the curve, trimmed.
        let trim = cfg.controller.two_dof.reference_trim[x.wheelset - 1];
        let want = (1.0 + trim) * a.reference_offset_mm;
        let got = x.reference_offset_mm_mean.unwrap();
        assert!(
            (got - want).abs() < 1e-6,
            "wheelset {}: {got} mm, not {want}",
            x.wheelset
        );
        assert!(x.tracking_error_mm_rms.unwrap() < 0.2, "{x:?}");
        assert!(x.settling_s.is_some_and(|s| s < 1.0), "{x:?}");
    }
    assert_eq!(a.controller.as_deref(), Some("two-dof"));
}

/// Determinism with sensor noise: the same seed gives the same digest, a
/// different seed a different one.
#[test]
fn active_runs_are_repeatable_by_seed() {
    let mut cfg = tests::config("[run]\nduration-s = 12\nwindow-s = [10, 12]\n");
    let digest =
        |cfg: &Config| sha256_hex(to_csv(&simrun::run(cfg, Variant::Active).rows).as_bytes());
    let a = digest(&cfg);
    assert_eq!(a, digest(&cfg));
    cfg.run.seed = 2;
    assert_ne!(a, digest(&cfg));
}

/// Records the permits and forces tick by tick, and breaks one channel.
struct NanAt {
    tick: u64,
    channel_b_of: usize,
    permits: Vec<[u8; 4]>,
    forces: Vec<[f64; 4]>,
}

impl simrun::Hooks for NanAt {
    fn on_frame(&mut self, tick: u64, f: &mut rt_core::msg::SensorFrame) {
        if tick >= self.tick {
            f.offset_b_m[self.channel_b_of] = f64::NAN;
        }
    }
    fn after_tick(
        &mut self,
        _tick: u64,
        p: Option<&rt_core::msg::Permit>,
        a: Option<&rt_core::msg::ActuatorState>,
    ) {
        self.permits.push(p.map_or([0; 4], |p| p.permit));
        self.forces.push(a.map_or([0.0; 4], |a| a.force_n));
    }
}

/// Every recorded row after `from_s`: each of `wheelsets` within `band_m`
/// of the reference its controller published.
fn tracks_within(
    out: &simrun::SimOutcome,
    from_s: f64,
    wheelsets: std::ops::Range<usize>,
    band_m: f64,
) {
    for r in out.rows.iter().filter(|r| r.t_s > from_s) {
        for i in wheelsets.clone() {
            let e = r.wheelsets[i].lateral_m - r.active.unwrap().wheelsets[i].reference_m;
            assert!(
                e.abs() < band_m,
                "wheelset {} at {} s: {} mm",
                i + 1,
                r.t_s,
                e * 1e3
            );
        }
    }
}

/// A sensor channel forced to NaN in the circular curve: the supervisor
/// withdraws the permit of that bogie (both wheelsets) in the same tick,
/// the forces ramp to below 1 % of their limit within the rate limit's
/// ticks, the other bogie keeps steering, and the fault stays latched.
#[test]
fn a_nan_channel_withdraws_its_bogie_within_ticks_and_the_force_ramps_to_zero() {
    let cfg = tests::config("[run]\nduration-s = 25\nwindow-s = [15, 25]\n");
    let fault_tick = 20_000;
    let mut h = NanAt {
        tick: fault_tick,
        channel_b_of: 2,
        permits: Vec::new(),
        forces: Vec::new(),
    };
    let out = simrun::run_with(&cfg, Variant::Active, &mut h);
    let t0 = fault_tick as usize;
    assert_eq!(h.permits[t0 - 1], [1; 4], "all permitted before the fault");
    assert_eq!(
        h.permits[t0],
        [1, 1, 0, 0],
        "bogie 2 withdrawn in the fault's own tick"
    );
    let f_before = h.forces[t0 - 1][2].abs().max(h.forces[t0 - 1][3].abs());
    assert!(f_before > 2e3, "the actuators were pushing: {f_before} N");
    let limit = cfg.actuators.force_limit_n;
    let rate_ticks = (f_before / (cfg.actuators.force_rate_limit_n_per_s * 1e-3)).ceil() as usize;
    let passive = (t0..h.forces.len())
        .find(|&k| h.forces[k][2].abs() < 0.01 * limit && h.forces[k][3].abs() < 0.01 * limit)
        .expect("force fell below 1 %");
    assert!(
        passive - t0 <= rate_ticks,
        "passive after {} ticks, rate limit allows {rate_ticks}",
        passive - t0
    );
    // Below 1 % the ramp's last step may leave a remainder; the next tick
    // is at zero, and it stays there.
    for k in passive + 1..h.forces.len() {
        assert!(
            h.forces[k][2] == 0.0 && h.forces[k][3] == 0.0,
            "pushing again at tick {k}"
        );
    }
    for k in passive..h.forces.len() {
        assert_eq!(h.permits[k], [1, 1, 0, 0]);
    }
    assert!(
        h.forces[h.forces.len() - 1][0].abs() > 1e3,
        "bogie 1 still steers"
    );
    // And it stays stable on its reference, within 0.2 mm, with its
    // neighbour passive.
    tracks_within(&out, 20.0, 0..2, 0.2e-3);
    assert_eq!(out.faults.len(), 1);
    assert_eq!(out.faults[0].code, supervisor::FaultCode::NonFinite);
    assert_eq!(out.faults[0].detected_ns, fault_tick * 1_000_000);
}

/// At low conicity (λ 0.1) the trailing wheelset hardly moves under its
/// own torque at DC (its model gain is 1/40 of the leading one's), so a
/// feed-forward through its own model's inverse asks for MN m on a
/// curving ramp. The default law steers the curving reference with the
/// radial torque instead: through the R 600 m curve at 75 km/h (Eq. 7:
/// 5.1 mm) no fault, and every wheelset on its reference in the body.
/// Before, the trailing actuator's feed-forward threw wheelset 1 into the
/// flange in the transition and `curvature-disagreement` latched at 2.05 s.
#[test]
fn at_low_conicity_the_default_law_steers_through_the_curve() {
    let cfg = tests::config(
        "[run]\nspeed-kmh = 75.0\nduration-s = 14.0\nwindow-s = [8.0, 14.0]\n\
         [vehicle]\nconicity-active = 0.1\n\
         [[track.segment]]\nkind = \"straight\"\nlength-m = 30.0\n\
         [[track.segment]]\nkind = \"transition\"\nlength-m = 60.0\n\
         [[track.segment]]\nkind = \"curve\"\nlength-m = 400.0\nradius-m = 600.0\n\
         cant-mm = 150.0\ndirection = \"right\"\n",
    );
    let out = simrun::run(&cfg, Variant::Active);
    assert!(out.faults.is_empty(), "{:?}", out.faults);
    // The rear bogie's last wheelset is in the body from about 6 s.
    tracks_within(&out, 8.0, 0..4, 0.2e-3);
}

/// In a curve tighter than the linkage's stroke can steer (R 150 m at
/// 40 km/h: radial steering needs 35 mm and more of the 30 mm stroke), the
/// default law holds each actuator 3 mm short of its end stop instead of
/// driving it onto it: nothing latches, every stroke stands at 27 mm in
/// the body, the command says so (so the supervisor's jam check pauses),
/// and every wheelset wears less than with the loop off. Before the hold,
/// the leading stroke ran onto its end stop at 5.9 s, the flange kicked the
/// bogie, `gyro-inconsistent` latched and the car ran the curve passive.
#[test]
fn in_a_curve_tighter_than_the_stroke_the_default_law_holds_short_of_the_end_stops() {
    // 40 km/h at conicity 0.2, and 60 km/h at 0.1, where the leading
    // wheelset rides its flange before its stroke reaches the hold and the
    // law needs more than 80 kN m to bring it there (with 80 kN m it sat
    // at its limit, and `controller-saturated` latched at 4.5 s).
    for (speed_kmh, conicity) in [(40.0, 0.2), (60.0, 0.1)] {
        held_short_of_the_end_stops(speed_kmh, conicity);
    }
}

fn held_short_of_the_end_stops(speed_kmh: f64, conicity: f64) {
    let text = format!(
        "[run]\nspeed-kmh = {speed_kmh}\nduration-s = 14.0\nwindow-s = [10.0, 14.0]\n\
         [vehicle]\nconicity-active = {conicity}\n\
         [[track.segment]]\nkind = \"straight\"\nlength-m = 30.0\n\
         [[track.segment]]\nkind = \"transition\"\nlength-m = 60.0\n\
         [[track.segment]]\nkind = \"curve\"\nlength-m = 400.0\nradius-m = 150.0\n\
         cant-mm = 150.0\ndirection = \"right\"\n"
    );
    let cfg = tests::config(&text);
    let out = simrun::run(&cfg, Variant::Active);
    assert!(out.faults.is_empty(), "{speed_kmh} km/h: {:?}", out.faults);
    assert_eq!(out.final_stroke_held, [true; 4]);
    let hold_m = cfg.actuators.linkage.stroke_limit_m - cfg.controller.stroke_hold.margin_m;
    let end_stop_m = cfg.supervisor.end_stop_stroke_m;
    for r in &out.rows {
        for w in r.active.unwrap().wheelsets {
            assert!(w.stroke_m.abs() < end_stop_m, "{} s: {w:?}", r.t_s);
            if r.t_s >= 10.0 {
                assert!(
                    (w.stroke_m.abs() - hold_m).abs() < 0.1e-3,
                    "{} s: {w:?}",
                    r.t_s
                );
            }
        }
    }
    let off = tests::config(&format!("{text}[controller]\nmin-curvature-1pm = 0.05\n"));
    let wear = |o: &simrun::SimOutcome, c: &Config| {
        summarise(c, o, "", 0.0)
            .wheelsets
            .iter()
            .map(|w| w.wear_index_outer_mean + w.wear_index_inner_mean)
            .collect::<Vec<_>>()
    };
    let passive = simrun::run(&off, Variant::Active);
    for (w, (a, p)) in wear(&out, &cfg)
        .iter()
        .zip(wear(&passive, &off))
        .enumerate()
    {
        assert!(
            *a < p,
            "{speed_kmh} km/h, wheelset {}: {a} against {p} with the loop off",
            w + 1
        );
    }
}

/// The default law takes over wheelsets that ran passive to another offset
/// without a transient the supervisor objects to: after a NaN channel
/// withdraws bogie 1 in the curve and the supervisor re-arms (auto re-arm
/// after 1.5 s quiet), all four loops start from where their wheelsets are
/// (bogie 1 near the flange, 3.6 mm off the reference) and reach the
/// reference again. Before the takeover blend, the reference model started
/// at the reference and the step of error drove wheelset 1 to 2.4 mm and
/// tripped `stroke-not-following` and `gyro-inconsistent`.
#[test]
fn after_a_re_arm_the_default_law_takes_over_from_where_the_wheelsets_are() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../config/short-curve.toml"
    ))
    .unwrap();
    let cfg = tests::config(&format!("{text}\n[supervisor]\nauto-rearm-s = 1.5\n"));
    let plan = stack::faults::FaultPlan::parse(
        "[[fault]]\nkind = \"nan\"\ntarget = \"ws2-a\"\nat-s = 1.5\nduration-s = 0.5\n",
        std::path::Path::new("plan.toml"),
    )
    .unwrap();
    let mut h = stack::faults::Injector::new(&plan, 1e-3, 1, &cfg.actuators);
    let out = simrun::run_with(&cfg, Variant::Active, &mut h);
    assert_eq!(out.faults.len(), 1, "{:?}", out.faults);
    assert_eq!(out.faults[0].code, supervisor::FaultCode::NonFinite);
    assert_eq!(out.final_mode, Some(rt_core::msg::Mode::Active));
    // Re-armed and steering: every wheelset within 0.2 mm from 3 s after
    // the re-arm to the end.
    let rearmed = out
        .rows
        .iter()
        .find(|r| r.t_s > 2.0 && r.active.unwrap().wheelsets.iter().all(|w| w.enabled))
        .map(|r| r.t_s)
        .expect("re-armed");
    tracks_within(&out, rearmed + 3.0, 0..4, 0.2e-3);
}

/// A controller that loses control is caught. The paper's PID, exactly as
/// published, is unstable in this model's curving state (see ARCHITECTURE.md):
/// it drives the steering into the end stops. The supervisor must latch
/// every bogie it does that to, the forces must fall below 1 % within 50 ms
/// of detection, and no actuator of a latched bogie may push again.
#[test]
fn an_unstable_controller_is_caught_and_its_bogies_end_passive() {
    let cfg = tests::config("[controller]\nkind = \"paper\"\n");
    let out = simrun::run(&cfg, Variant::Active);
    let s = summarise(&cfg, &out, "", 0.0);
    assert_eq!(s.controller.as_deref(), Some("paper"));
    assert!(!s.faults.is_empty(), "the oscillation went unnoticed");
    let mut latched_bogies = std::collections::BTreeSet::new();
    for (f, raw) in s.faults.iter().zip(&out.faults) {
        let passive = f
            .passive_s
            .unwrap_or_else(|| panic!("{} never went passive", f.target));
        assert!(
            passive - f.detected_s <= 0.050 + 1e-9,
            "{}: {} s to passive",
            f.target,
            passive - f.detected_s
        );
        // A wheelset's fault withdraws its bogie; one of the car (the
        // gyros disagreeing as a bogie oscillates) withdraws both.
        let bogies: Vec<usize> = match supervisor::fault::source::bogie(raw.source) {
            Some(b) => vec![b],
            None => vec![0, 1],
        };
        latched_bogies.extend(bogies.iter().copied());
        for r in out.rows.iter().filter(|r| r.t_s >= passive) {
            let a = r.active.unwrap();
            for w in bogies.iter().flat_map(|&b| [2 * b, 2 * b + 1]) {
                assert_eq!(
                    a.wheelsets[w].force_n, 0.0,
                    "{} pushing at {} s",
                    f.target, r.t_s
                );
                assert!(!a.wheelsets[w].enabled);
            }
        }
    }
    assert_eq!(latched_bogies.len(), 2, "both bogies end passive");
    assert_eq!(s.supervisor_mode_final.as_deref(), Some("latched"));
}

/// Adds a sine to wheelset 1's measured offset and records its true offset.
struct Sine {
    amplitude_m: f64,
    freq_hz: f64,
    dt_s: f64,
    start_tick: u64,
}

impl Sine {
    /// 0.5 mm at `freq_hz`, from 1 s on.
    fn new(freq_hz: f64) -> Self {
        Self {
            amplitude_m: 0.5e-3,
            freq_hz,
            dt_s: 1e-3,
            start_tick: 1000,
        }
    }
}

impl simrun::Hooks for Sine {
    fn on_frame(&mut self, tick: u64, f: &mut rt_core::msg::SensorFrame) {
        if tick >= self.start_tick {
            let t = (tick - self.start_tick) as f64 * self.dt_s;
            let d = self.amplitude_m * (2.0 * std::f64::consts::PI * self.freq_hz * t).sin();
            f.offset_a_m[0] += d;
            f.offset_b_m[0] += d;
        }
    }
}

/// Straight track, noiseless sensors (their channels are then constant:
/// the stuck-channel check is off), the loop on from the start: the set-up
/// of the frequency sweeps below.
fn sweep_config(duration_s: f64, length_m: f64) -> railsteer::config::Config {
    sweep_config_of(
        "kind = \"feedforward\"\ncurvature-source = \"gyro\"",
        duration_s,
        length_m,
    )
}

/// The same with `controller` (keys of `[controller]`) for the law.
fn sweep_config_of(controller: &str, duration_s: f64, length_m: f64) -> railsteer::config::Config {
    tests::config(&format!(
        "[run]\nduration-s = {duration_s}\nwindow-s = [0.0, {duration_s}]\n\
         [controller]\n{controller}\nmin-curvature-1pm = 0.0\nsoft-start-s = 0.0\n\
         [sensors]\noffset-noise-m = 0.0\ngyro-noise-radps = 0.0\nspeed-noise-mps = 0.0\n\
         offset-quantisation-m = 0.0\ngyro-quantisation-radps = 0.0\n\
         [supervisor]\nstuck-ms = 0.0\n\
         [[track.segment]]\nkind = \"straight\"\nlength-m = {length_m}\n"
    ))
}

/// The amplitude of wheelset 1's offset at `freq` (Hz) over [t0, t1) of
/// recorded rows, by lock-in against the sine that started at 1 s.
fn lock_in(out: &simrun::SimOutcome, freq: f64, t0: f64, t1: f64) -> f64 {
    let (mut s, mut c, mut n) = (0.0, 0.0, 0.0);
    let w = 2.0 * std::f64::consts::PI * freq;
    for r in out.rows.iter().filter(|r| r.t_s >= t0 && r.t_s < t1) {
        let t = r.t_s - 1.0;
        s += r.wheelsets[0].lateral_m * (w * t).sin();
        c += r.wheelsets[0].lateral_m * (w * t).cos();
        n += 1.0;
    }
    2.0 * (s * s + c * c).sqrt() / n
}

/// The linear closed-loop analysis agrees with the nonlinear loop: a sine
/// on wheelset 1's measurement (|y/d| = |y/r|, the loop's complementary
/// sensitivity) through the whole simulation, sensors, supervisor,
/// controller, actuators and plant, gives the amplitude ratio that
/// `railsteer analyze control` predicts, at 0.5, 1, 2 and 5 Hz (off the
/// car body's lightly damped 3 Hz mode, where the peak makes the ratio too
/// sensitive to a small frequency shift to compare).
///
/// The sensors are noiseless here, so their channels are constant on
/// straight track: the stuck-channel check is switched off (`stuck-ms = 0`).
#[test]
fn a_frequency_sweep_of_the_nonlinear_loop_matches_the_linear_prediction() {
    use plant::model::{wheelset_dof, State};
    use stack::control_analysis::{closed_loop, reference_gain, Estimator, LinearLaw};
    let cfg = sweep_config(8.0, 1000.0);
    let v = Vehicle::new(
        &cfg.vehicle,
        &cfg.contact,
        Variant::Active,
        cfg.run.speed_kmh / 3.6,
    );
    let law = LinearLaw::of(&cfg, controller::ControllerKind::Feedforward, v.speed_mps);
    let (delay, lag) = (1.5e-3, cfg.actuators.lag_s);
    let est = Estimator::of(&cfg);
    let (m, b) = closed_loop(
        &v,
        (&State::zeros(), &v.straight_geometry(), &[0.0; 4]),
        &law,
        delay,
        lag,
        Some(&est),
    );
    for freq in [0.5, 1.0, 2.0, 5.0] {
        let mut h = Sine::new(freq);
        let out = simrun::run_with(&cfg, Variant::Active, &mut h);
        // Lock-in over whole periods after 3 s of settling.
        let measured = lock_in(&out, freq, 4.0, 8.0) / 0.5e-3;
        let predicted = reference_gain(&m, &b, wheelset_dof(0), freq);
        assert!(
            (measured / predicted - 1.0).abs() < 0.1,
            "{freq} Hz: nonlinear {measured:.3}, linear {predicted:.3}"
        );
    }
}

/// The bandwidth figure `railsteer bench` reports is the nonlinear loop's:
/// a sine reference at the linear model's -3 dB frequency, and at its
/// roll-off, comes out of the whole simulated loop at 1/√2 of the DC
/// response (within 10 %). Straight track, noiseless sensors, as in the
/// sweep above.
#[test]
fn the_reported_bandwidth_is_where_the_nonlinear_loop_is_3_db_down() {
    use stack::control_analysis::reference_response;
    let cfg = sweep_config(20.0, 5000.0);
    let (dc, bw, roll) = reference_response(&cfg, "straight", 20.0, 1.5e-3, &[1e-4]);
    let (bw, roll) = (bw.unwrap(), roll.unwrap());
    assert!(bw < 0.1 && roll > 3.0, "{bw} {roll}");
    for freq in [bw, roll] {
        let period = 1.0 / freq;
        // Two whole periods after one of settling (the integral's 5 s).
        let (t0, t1) = (1.0 + period.max(6.0), 1.0 + period.max(6.0) + 2.0 * period);
        let mut run = cfg.clone();
        run.run.duration_s = t1 + 0.1;
        run.run.window_s = [0.0, run.run.duration_s];
        run.run.record_interval_ms = 1;
        let mut h = Sine::new(freq);
        let out = simrun::run_with(&run, Variant::Active, &mut h);
        let measured = lock_in(&out, freq, t0, t1) / 0.5e-3;
        let half_power = dc[0].norm() / std::f64::consts::SQRT_2;
        assert!(
            (measured / half_power - 1.0).abs() < 0.1,
            "{freq:.3} Hz: nonlinear {measured:.3}, -3 dB of DC {half_power:.3}"
        );
    }
}

/// The default law's bandwidth is the nonlinear loop's: a sine on wheelset
/// 1's reference (the law's `[controller.excitation]`) through the whole
/// simulation (sensors, supervisor, controller, actuators, plant) comes
/// out with the amplitude ratio the linear analysis predicts, within 10 %,
/// at 0.5, 1, 2 and 3 Hz and at the linear -3 dB frequency, where it is
/// 1/√2 of DC within 10 %. Straight track at 75 km/h, noiseless sensors.
#[test]
fn a_reference_sweep_of_the_default_law_confirms_its_bandwidth() {
    use plant::model::{wheelset_dof, State};
    use stack::control_analysis::{bandwidth_of, closed_loop, reference_gain, LinearLaw};
    let base = sweep_config_of("kind = \"two-dof\"", 1.0, 2000.0);
    let v = Vehicle::new(
        &base.vehicle,
        &base.contact,
        Variant::Active,
        base.run.speed_kmh / 3.6,
    );
    let law = LinearLaw::of(&base, controller::ControllerKind::TwoDof, v.speed_mps);
    let (m, b) = closed_loop(
        &v,
        (&State::zeros(), &v.straight_geometry(), &[0.0; 4]),
        &law,
        1.5e-3,
        base.actuators.lag_s,
        None,
    );
    let (bw, _) = bandwidth_of(&m, &b);
    let bw = bw.expect("a -3 dB point");
    assert!(bw >= 3.0, "{bw}");
    let dc = reference_gain(&m, &b, wheelset_dof(0), 1e-4);
    for freq in [0.5, 1.0, 2.0, 3.0, bw] {
        let period = 1.0 / freq;
        // Whole periods after 3 s of settling.
        let (t0, t1) = (4.0, 4.0 + (4.0 * freq).ceil() * period);
        let cfg = sweep_config_of(
            &format!(
                "kind = \"two-dof\"\n\
                 excitation = {{ wheelset = 1, amplitude-m = 0.5e-3, frequency-hz = {freq}, start-s = 1.0 }}"
            ),
            t1 + 0.1,
            2000.0,
        );
        let mut run = cfg.clone();
        run.run.record_interval_ms = 1;
        let out = simrun::run(&run, Variant::Active);
        assert!(out.faults.is_empty(), "{freq} Hz: {:?}", out.faults);
        let measured = lock_in(&out, freq, t0, t1) / 0.5e-3;
        let predicted = reference_gain(&m, &b, wheelset_dof(0), freq);
        assert!(
            (measured / predicted - 1.0).abs() < 0.1,
            "{freq:.3} Hz: nonlinear {measured:.3}, linear {predicted:.3}"
        );
        if freq == bw {
            let half_power = dc / std::f64::consts::SQRT_2;
            assert!(
                (measured / half_power - 1.0).abs() < 0.1,
                "{freq:.3} Hz: nonlinear {measured:.3}, -3 dB of DC {half_power:.3}"
            );
        }
    }
}

/// Freezes the nodes that share a CPU in process mode (sensors,
/// supervisor, controller, actuators) for `ticks` ticks from `from`, while
/// the plant runs on: a host stall of that CPU. Records every command.
struct CpuStall {
    from: u64,
    ticks: u64,
    commands: Vec<(u64, rt_core::msg::ControlCommand)>,
}

impl simrun::Hooks for CpuStall {
    fn runs(&self, tick: u64, kind: rt_core::NodeKind) -> bool {
        kind == rt_core::NodeKind::Plant || !(self.from..self.from + self.ticks).contains(&tick)
    }
    fn observe(&mut self, tick: u64, s: &simrun::Samples) {
        if let Some(c) = s.command {
            if self
                .commands
                .last()
                .is_none_or(|(_, l)| l.header.seq != c.header.seq)
            {
                self.commands.push((tick, c));
            }
        }
    }
}

/// A 20 ms stall of the nodes' CPU in the entry transition, after which
/// the sensors sample the plant 20 ms on and the controller advances its
/// law by those 20 ms (its integrators, filters and curvature estimate):
/// every command from 50 ms after the stall on is within 1 % of the force
/// limit (200 N) of the run without the stall, and no check fires. The
/// first command after the stall carries the reference of a curvature
/// estimate that has advanced by the 20 ms. The actuators' permit watchdog
/// (15 ms, and the plant's loss of force after as long) would rightly end
/// a 20 ms stall passive; it is widened to 25 ms here, since this test is
/// about the law, not about the watchdog. (The controller's own unit test
/// checks the same for the paper's PID, whose derivative a one-period step
/// throws off by 14 kN.)
#[test]
fn a_stall_and_its_burst_leave_the_law_where_the_run_without_it_is() {
    let cfg = tests::config(
        "[run]\nduration-s = 7.0\nwindow-s = [0.0, 7.0]\n[actuators]\npermit-timeout-ms = 25.0\n",
    );
    let run = |ticks: u64| {
        let mut h = CpuStall {
            from: 5000,
            ticks,
            commands: Vec::new(),
        };
        let out = simrun::run_with(&cfg, Variant::Active, &mut h);
        (out, h.commands)
    };
    let (steady, a) = run(0);
    let (stalled, b) = run(20);
    assert!(steady.faults.is_empty(), "{:?}", steady.faults);
    assert!(
        stalled.faults.is_empty(),
        "a check fired: {:?}",
        stalled.faults
    );
    assert_eq!(stalled.final_mode, Some(rt_core::msg::Mode::Active));
    // The stalled run has no commands for ticks 5000..5020.
    assert!(b.iter().all(|(t, _)| !(5001..5020).contains(t)));
    let after: std::collections::HashMap<u64, _> = b.iter().copied().collect();
    // The first command after the stall: its reference comes from the
    // curvature estimate, which must have advanced by the 20 ms.
    let (t0, first) = b.iter().find(|(t, _)| *t >= 5020).copied().unwrap();
    let (_, same_tick) = a.iter().find(|(t, _)| *t == t0).copied().unwrap();
    let dref = (0..4)
        .map(|w| (first.reference_m[w] - same_tick.reference_m[w]).abs())
        .fold(0.0, f64::max);
    // Measured: 1.1 µm (the gyro's noise over the gap); stepped once, the
    // estimate lags 19 ms of filter time behind: 29 µm.
    assert!(dref < 5e-6, "references differ by {:.2} µm", dref * 1e6);
    let mut compared = 0;
    let mut worst = 0.0f64;
    for (t, ca) in a.iter().filter(|(t, _)| *t >= 5070) {
        let cb = after[t];
        for w in 0..4 {
            worst = worst.max((ca.force_n[w] - cb.force_n[w]).abs());
        }
        compared += 1;
    }
    assert_eq!(compared, 7000 - 5070);
    assert!(worst < 200.0, "commands differ by up to {worst:.0} N");
}

/// `settling_s` means what it says: from the settling instant on, every
/// recorded offset of the wheelset in the circular curve is within 0.2 mm
/// of its reference, and the row just before it is not (unless it settled
/// on entry). The conventional vehicle has no reference, hence none.
#[test]
fn settling_time_is_where_the_offset_stays_within_its_band() {
    let cfg = Config::baseline();
    let out = simrun::run(&cfg, Variant::Active);
    let s = summarise(&cfg, &out, "", 0.0);
    let v = &cfg.vehicle;
    let (start, end) = (145.0, 895.0); // the baseline's circular curve
    for (i, w) in s.wheelsets.iter().enumerate() {
        let settled = w.settling_s.expect("every wheelset settles in this curve");
        let ahead = [1.0, 1.0, -1.0, -1.0][i] * v.bogie_half_distance_m
            + [1.0, -1.0, 1.0, -1.0][i] * v.semi_wheelbase_m;
        let body: Vec<_> = out
            .rows
            .iter()
            .filter(|r| (start..end).contains(&(r.position_m + ahead)))
            .collect();
        let entered = body[0].t_s;
        let err = |r: &stack::record::Row| {
            (r.wheelsets[i].lateral_m - r.active.unwrap().wheelsets[i].reference_m).abs()
        };
        let k = body
            .iter()
            .position(|r| r.t_s >= entered + settled - 1e-9)
            .unwrap();
        assert!(body[k..].iter().all(|r| err(r) <= 0.2e-3), "ws{}", i + 1);
        if k > 0 {
            assert!(err(body[k - 1]) > 0.2e-3, "ws{}", i + 1);
        }
    }
    let conv = summarise(&cfg, &simrun::run(&cfg, Variant::Conventional), "", 0.0);
    assert!(conv.wheelsets.iter().all(|w| w.settling_s.is_none()));
}

/// Records the forces the plant applied each tick and the actuators' state
/// published in it.
#[derive(Default)]
struct Applied {
    applied: Vec<[f64; 4]>,
    state: Vec<[f64; 4]>,
}

impl simrun::Hooks for Applied {
    fn applied(&mut self, _tick: u64, forces_n: &[f64; 4]) {
        self.applied.push(*forces_n);
    }
    fn after_tick(
        &mut self,
        _tick: u64,
        _permit: Option<&rt_core::msg::Permit>,
        a: Option<&rt_core::msg::ActuatorState>,
    ) {
        self.state.push(a.map_or([0.0; 4], |a| a.force_n));
    }
}

/// The loop's one sample of delay, and the paper's idealised loop without
/// it: normally the force the actuators apply in tick k (computed from the
/// sample of tick k) acts on the plant from tick k + 1; with
/// `run.same-tick-actuation` it acts in tick k itself.
#[test]
fn same_tick_actuation_removes_the_sample_of_delay() {
    for (same, lag) in [(false, 1), (true, 0)] {
        let cfg = tests::config(&format!(
            "[run]\nduration-s = 6.0\nwindow-s = [0.0, 6.0]\nsame-tick-actuation = {same}\n"
        ));
        let mut h = Applied::default();
        simrun::run_with(&cfg, Variant::Active, &mut h);
        let pushing = (lag..h.applied.len())
            .filter(|&k| h.state[k - lag][0].abs() > 100.0)
            .count();
        assert!(pushing > 1000, "the loop pushed in the curve");
        for k in lag..h.applied.len() {
            assert_eq!(h.applied[k], h.state[k - lag], "same-tick {same}, tick {k}");
        }
    }
}

/// The extremes of an active run that say whether its loop stayed in
/// control: largest stroke, force and offset from the rails, and the rms of
/// the tracking error, over every wheelset.
fn extremes(out: &simrun::SimOutcome) -> (f64, f64, f64, f64) {
    let (mut stroke, mut force, mut offset, mut e2, mut n) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0, 0.0);
    for r in &out.rows {
        let a = r.active.expect("an active run");
        for (w, x) in r.wheelsets.iter().zip(&a.wheelsets) {
            stroke = stroke.max(x.stroke_m.abs());
            force = force.max(x.force_n.abs());
            offset = offset.max(w.lateral_m.abs());
            e2 += (w.lateral_m - x.reference_m).powi(2);
            n += 1.0;
        }
    }
    (stroke, force, offset, (e2 / n).sqrt())
}

/// Asserts that an active run stayed in control: no fault, still active,
/// strokes short of the supervisor's end-stop band, forces below its
/// saturation level, offsets inside its flangeway check; returns
/// [`extremes`].
fn in_control(cfg: &Config, out: &simrun::SimOutcome) -> (f64, f64, f64, f64) {
    assert!(out.faults.is_empty(), "{:?}", out.faults);
    assert_eq!(out.final_mode, Some(rt_core::msg::Mode::Active));
    let (stroke, force, offset, rms) = extremes(out);
    let s = &cfg.supervisor;
    assert!(stroke < s.end_stop_stroke_m, "stroke {stroke}");
    assert!(force < s.saturated_force_n, "force {force}");
    assert!(offset < s.offset_limit_m, "offset {offset}");
    (stroke, force, offset, rms)
}

/// The paper's scenario on irregular rails (`config/irregular-track.toml`,
/// ERRI B176 low level): the lasers see the rails, so the loop has a
/// disturbance to reject (tracking error above 0.3 mm rms where smooth
/// track gives 0.001 mm), and it does so stably: no check fires, the
/// strokes stay short of the supervisor's end-stop band, the forces below
/// its saturation level and every offset inside the flangeway check; and
/// the wear index of every wheel is at least 90 % below the conventional
/// car's on the same rails (issue 17).
#[test]
fn on_irregular_rails_the_default_controller_stays_in_control_without_a_false_alarm() {
    let cfg = tests::scenario("irregular-track.toml");
    let out = simrun::run(&cfg, Variant::Active);
    let (_, _, _, rms) = in_control(&cfg, &out);
    let a = summarise(&cfg, &out, "", 0.0);
    let c = summarise(&cfg, &simrun::run(&cfg, Variant::Conventional), "", 0.0);
    for (x, y) in a.wheelsets.iter().zip(&c.wheelsets) {
        for (wa, wc) in [
            (x.wear_index_outer_mean, y.wear_index_outer_mean),
            (x.wear_index_inner_mean, y.wear_index_inner_mean),
        ] {
            assert!(wa < 0.1 * wc, "wheelset {}: {wa} vs {wc}", x.wheelset);
        }
    }
    assert!(rms > 0.3e-3, "the rails are not irregular: {rms}");
    // The same track without the irregularities: the rails were the cause.
    let mut smooth = cfg.clone();
    smooth.track.irregularities.enabled = false;
    let (_, _, _, smooth_rms) = extremes(&simrun::run(&smooth, Variant::Active));
    assert!(smooth_rms < 0.2 * rms, "{smooth_rms} against {rms}");
}

/// Ten minutes of alternating curves on ERRI B176 high-level rails
/// (`config/alternating-curves.toml`): no plausibility check fires, the
/// loop stays inside its limits, and the lap-mean forces do not drift.
#[test]
fn ten_minutes_of_alternating_curves_on_irregular_rails_raise_no_false_alarm() {
    let mut cfg = tests::scenario("alternating-curves.toml");
    cfg.recording.enabled = false;
    cfg.run.record_interval_ms = 10;
    soak(&cfg);
}

/// The one-hour soak of issue 17: `config/alternating-curves.toml` for 72
/// laps. Minutes of computing, so not in the default run:
/// `cargo test --release -p tests --test system -- --ignored soak`.
#[test]
#[ignore = "a one-hour simulation: run with --ignored"]
fn soak_an_hour_of_alternating_curves_on_irregular_rails() {
    let mut cfg = tests::scenario("alternating-curves.toml");
    cfg.track.repeat = 72;
    cfg.run.duration_s = 3600.0;
    cfg.run.window_s = [10.0, 3600.0];
    cfg.run.record_interval_ms = 10;
    soak(&cfg);
}

fn soak(cfg: &Config) {
    let out = simrun::run(cfg, Variant::Active);
    let (stroke, force, offset, rms) = in_control(cfg, &out);
    let lap_m: f64 = cfg.track.segment.iter().map(|x| x.length_m()).sum();
    // Whole laps after the first (the start from rest) only. Each lap runs
    // on other rails, so its mean force scatters; a drifting integral
    // would move the last third's mean away from the first third's by
    // more than that scatter allows (three standard errors).
    let all = tests::lap_mean_forces_n(&out.rows, lap_m);
    let laps = &all[1..all.len() - 1];
    let n = laps.len() / 3;
    assert!(n >= 3, "{} laps", laps.len());
    for w in 0..4 {
        let mean = |l: &[[f64; 4]]| l.iter().map(|x| x[w]).sum::<f64>() / l.len() as f64;
        let (first, last, all_mean) = (mean(&laps[..n]), mean(&laps[laps.len() - n..]), mean(laps));
        let sd = (laps.iter().map(|x| (x[w] - all_mean).powi(2)).sum::<f64>()
            / (laps.len() - 1) as f64)
            .sqrt();
        let bound = 3.0 * sd * (2.0 / n as f64).sqrt();
        eprintln!(
            "wheelset {}: {} laps, lap-mean force {all_mean:.1} N (sd {sd:.1} N), first third {first:.1} N, last third {last:.1} N (bound {bound:.1} N)",
            w + 1,
            laps.len(),
        );
        assert!(
            (last - first).abs() <= bound,
            "wheelset {}: lap-mean force drifts from {first:.1} N to {last:.1} N (bound {bound:.1} N)",
            w + 1
        );
    }
    eprintln!(
        "largest stroke {:.2} mm, force {:.2} kN, offset {:.2} mm; tracking error {:.3} mm rms",
        stroke * 1e3,
        force * 1e-3,
        offset * 1e3,
        rms * 1e3
    );
}
