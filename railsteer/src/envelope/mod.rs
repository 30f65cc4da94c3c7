//! `railsteer analyze envelope`: the steering loop of the configured law
//! over an operating envelope, not only at the design point.
//!
//! The grid: speeds, straight track and the bodies of curves of several
//! radii with one cant (leaving out what runs at more uncompensated lateral
//! acceleration than allowed), friction coefficients and conicities. At each
//! point the vehicle is the configured one with that speed, friction and
//! conicity (the controller configured for it: its Eq. 7 reference uses the
//! conicity); in a curve the operating point is the state the nonlinear
//! simulation of the law holds in that curve's body. About it the loop is
//! linearised (see [`stack::control_analysis`]) with the nominal loop delay
//! (one sample plus half a sample of hold) and the actuator's lag, and
//! judged: stable, gain and phase margin at every crossover of every
//! wheelset's loop, the delay margin left, the reference-to-offset
//! bandwidth and its peak.

pub mod config;
mod report;

pub use config::EnvelopeConfig;
use plant::model::State;
use plant::stability::{eigenvalues, linearise_at};
use plant::track::{Direction, SegmentSpec};
use plant::{Variant, Vehicle};
pub use report::{plot, table};
use rt_core::msg::WHEELSETS;
use serde::{Deserialize, Serialize};
use stack::config::Config;
use stack::control_analysis::{
    bandwidth_of, closed_loop, estimator_for, margins, peak_db, BrokenLoop, LinearLaw,
};

/// One point of the envelope and how the loop does there.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EnvelopePoint {
    /// Running speed.
    pub speed_kmh: f64,
    /// Curve radius; `None` on straight track.
    pub radius_m: Option<f64>,
    /// Friction coefficient.
    pub mu: f64,
    /// Conicity.
    pub conicity: f64,
    /// Uncompensated lateral acceleration (0 on straight track).
    pub uncompensated_mps2: f64,
    /// The most any wheel's creep force uses of its friction limit at the
    /// operating point, against μ times the static wheel load (with the
    /// quasi-static load transfer a loaded outer wheel can exceed 1). After
    /// a latched fault the operating point is the passive vehicle's.
    pub creep_utilisation_max: f64,
    /// Whether the actuators have authority there: no wheel's creep at its
    /// friction limit, and no actuator held short of its end stop.
    pub authority: bool,
    /// The wheelsets (1-4) whose actuator the law holds short of its end
    /// stop at the operating point (the curve asks for more steering than
    /// the linkage's stroke gives; see `controller::stroke_hold`).
    pub stroke_held: Vec<usize>,
    /// The wheelsets (1-4) running on their flange at the operating point:
    /// the flange, not the creep, holds their offset there (stiffer than
    /// any creep force by orders of magnitude), so the actuators cannot
    /// move it and the loop has no authority over it.
    pub on_flange: Vec<usize>,
    /// Every closed-loop eigenvalue in the left half-plane.
    pub stable: bool,
    /// The smallest gain margin of any wheelset's loop (`None`: no phase
    /// crossover, unbounded).
    pub gain_margin_db: Option<f64>,
    /// The smallest phase margin at any gain crossover, with the loop delay.
    pub phase_margin_deg: Option<f64>,
    /// The extra delay the worst crossover stands.
    pub delay_margin_ms: Option<f64>,
    /// -3 dB bandwidth of wheelset 1's offset against its reference.
    pub bandwidth_hz: Option<f64>,
    /// The reference response's peak over DC.
    pub peak_db: Option<f64>,
    /// The fault the supervisor latched first in the nonlinear run to the
    /// operating point, if any: it withdrew the bogie(s), which ran the
    /// rest passive. A latch fails the point.
    pub fault_on_the_way: Option<String>,
    /// Without authority, in a curve: the largest ratio over the wheelsets
    /// of the wear index (outer and inner wheel, over the run) to that of
    /// the same run with the loop off. Above 1.02 the law made the wheelset
    /// worse than passive, and the point fails.
    pub wear_ratio_to_passive: Option<f64>,
    /// The point meets every criterion (or, without authority, is stable,
    /// no fault latched and no wheelset wears more than passive).
    pub pass: bool,
    /// What failed, if anything.
    pub failed: Vec<String>,
}

/// The whole envelope.
#[derive(Debug, Clone, Serialize)]
pub struct EnvelopeReport {
    /// The law analysed.
    pub controller: String,
    /// Its curvature source.
    pub curvature_source: String,
    /// The criteria.
    pub criteria: EnvelopeConfig,
    /// Every point.
    pub points: Vec<EnvelopePoint>,
    /// Every point passes.
    pub pass: bool,
}

/// The config of one grid point: speed, friction, conicity, and a track of
/// straight, transition and the curve's body (long enough to settle).
fn point_config(
    cfg: &Config,
    e: &EnvelopeConfig,
    speed_kmh: f64,
    radius_m: Option<f64>,
    mu: f64,
    lambda: f64,
) -> Config {
    let mut c = cfg.clone();
    c.run.speed_kmh = speed_kmh;
    c.contact.friction_coefficient = mu;
    c.vehicle.conicity_active = lambda;
    let v = speed_kmh / 3.6;
    if let Some(r) = radius_m {
        let settle_s = 10.0;
        c.track.segment = vec![
            SegmentSpec::Straight { length_m: 30.0 },
            SegmentSpec::Transition { length_m: 60.0 },
            SegmentSpec::Curve {
                length_m: v * (settle_s + 5.0) + 50.0,
                radius_m: r,
                cant_mm: e.cant_mm,
                direction: Direction::Right,
            },
        ];
        c.run.start_position_m = 0.0;
        c.run.duration_s = (30.0 + 60.0 + 2.0 * cfg.vehicle.bogie_half_distance_m) / v + settle_s;
    } else {
        c.run.duration_s = 1.0;
    }
    c.run.window_s = [0.0, c.run.duration_s];
    c.run.record_interval_ms = 100;
    c.recording.enabled = false;
    // Lower speeds need more integration steps per tick.
    while c.validate(std::path::Path::new("envelope")).is_err() && c.run.substeps < 64 {
        c.run.substeps *= 2;
    }
    c
}

/// Each wheelset's wear index over the run, outer and inner wheel.
fn wheelset_wear(cfg: &Config, out: &stack::simrun::SimOutcome) -> [f64; WHEELSETS] {
    let s = crate::summary::summarise(cfg, out, "", 0.0);
    std::array::from_fn(|i| {
        s.wheelsets
            .get(i)
            .map_or(0.0, |w| w.wear_index_outer_mean + w.wear_index_inner_mean)
    })
}

/// Analyses one point.
fn analyse_point(
    cfg: &Config,
    e: &EnvelopeConfig,
    speed_kmh: f64,
    radius_m: Option<f64>,
    mu: f64,
    lambda: f64,
) -> EnvelopePoint {
    let c = point_config(cfg, e, speed_kmh, radius_m, mu, lambda);
    let v = speed_kmh / 3.6;
    let gauge_contact_m = 2.0 * cfg.vehicle.contact_half_spacing_m;
    let uncompensated_mps2 = radius_m.map_or(0.0, |r| {
        v * v / r - c.contact.gravity_mps2 * e.cant_mm * 1e-3 / gauge_contact_m
    });
    let (vehicle, x, g, t, fault, wear, held) = match radius_m {
        None => {
            let vehicle = Vehicle::new(&c.vehicle, &c.contact, Variant::Active, v);
            let g = vehicle.straight_geometry();
            let none = [false; WHEELSETS];
            (
                vehicle,
                State::zeros(),
                g,
                [0.0; WHEELSETS],
                None,
                None,
                none,
            )
        }
        Some(_) => {
            let out = stack::simrun::run(&c, Variant::Active);
            let (x, g, t) = out.final_point.expect("the run records its final point");
            let fault = out.faults.first().map(|f| f.code.name().to_string());
            let wear = wheelset_wear(&c, &out);
            let held = out.final_stroke_held;
            (out.vehicle, x, g, t, fault, Some(wear), held)
        }
    };
    // How much of each wheel's friction limit its creep force uses, and
    // which wheelsets run on their flange.
    let q_n = c.vehicle.static_wheel_load_n(c.contact.gravity_mps2);
    let contacts: [_; WHEELSETS] = std::array::from_fn(|i| {
        let k = plant::model::wheelset_body(i);
        vehicle.wheelset_contact(i, &x, &g.points[k], g.cant_sin_cos[k])
    });
    let utilisation = contacts
        .iter()
        .flat_map(|w| [w.left, w.right])
        .map(|w| w.fx_n.hypot(w.fy_n) / (mu * q_n))
        .fold(0.0, f64::max);
    let on_flange: Vec<usize> = (0..WHEELSETS)
        .filter(|&w| contacts[w].flange_n != 0.0)
        .map(|w| w + 1)
        .collect();
    let law = LinearLaw::of(&c, c.controller.kind, v).holding(&c, held);
    let est = estimator_for(&c);
    let tick_s = c.run.tick_us as f64 * 1e-6;
    let delay_s = 1.5 * tick_s;
    let lag_s = c.actuators.lag_s;
    let (m, bref) = closed_loop(&vehicle, (&x, &g, &t), &law, delay_s, lag_s, est.as_ref());
    let stable = eigenvalues(&m).iter().all(|l| l.re < 0.0);
    // The loop is broken at the lag's state (the applied torque), so the
    // broken loop needs one: a 10 µs lag stands for none.
    let (m0, _) = closed_loop(
        &vehicle,
        (&x, &g, &t),
        &law,
        0.0,
        lag_s.max(1e-5),
        est.as_ref(),
    );
    let (_, b) = linearise_at(&vehicle, &x, &g, &t);
    let (mut gm, mut pm, mut dm) = (None::<f64>, None::<f64>, None::<f64>);
    let min = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    };
    for i in 0..WHEELSETS {
        let (g_i, p_i, d_i) = margins(&BrokenLoop::new(&m0, &b, i), delay_s);
        gm = min(gm, g_i);
        pm = min(pm, p_i);
        dm = min(dm, d_i);
    }
    let (bandwidth_hz, peak) = if stable {
        let (bw, _) = bandwidth_of(&m, &bref);
        (bw, Some(peak_db(&m, &bref)))
    } else {
        (None, None)
    };
    // The stroke a held actuator has left is none: the linkage steers no
    // further, whatever the creep could take.
    let stroke_held: Vec<usize> = (0..WHEELSETS).filter(|&w| held[w]).map(|w| w + 1).collect();
    let authority =
        utilisation < e.authority_utilisation && stroke_held.is_empty() && on_flange.is_empty();
    // Without authority the law must not make a wheelset worse than the
    // same run with the loop off (it never switches on below a curvature
    // of 0.05/m).
    let wear_ratio_to_passive = match wear {
        Some(active) if !authority => {
            let mut off = c.clone();
            off.controller.min_curvature_1pm = 0.05;
            let passive = wheelset_wear(&off, &stack::simrun::run(&off, Variant::Active));
            Some(
                active
                    .iter()
                    .zip(&passive)
                    .map(|(a, p)| a / p.max(1e-12))
                    .fold(0.0, f64::max),
            )
        }
        _ => None,
    };
    let mut failed = Vec::new();
    if !stable {
        failed.push("unstable".to_string());
    }
    if let Some(code) = &fault {
        failed.push(format!("supervisor latched {code}"));
    }
    if let Some(r) = wear_ratio_to_passive.filter(|r| *r > 1.02) {
        failed.push(format!("wear {r:.2} x passive"));
    }
    if authority {
        if gm.is_some_and(|x| x < e.min_gain_margin_db) {
            failed.push(format!("gain margin {:.1} dB", gm.unwrap_or(0.0)));
        }
        if pm.is_some_and(|x| x < e.min_phase_margin_deg) {
            failed.push(format!("phase margin {:.1}°", pm.unwrap_or(0.0)));
        }
        if dm.is_some_and(|x| x < e.min_delay_margin_ms) {
            failed.push(format!("delay margin {:.2} ms", dm.unwrap_or(0.0)));
        }
        if bandwidth_hz.is_none_or(|x| x < e.min_bandwidth_hz) && stable {
            failed.push(format!("bandwidth {:.2} Hz", bandwidth_hz.unwrap_or(0.0)));
        }
        if peak.is_some_and(|x| x > e.max_peak_db) {
            failed.push(format!("peak {:.1} dB", peak.unwrap_or(0.0)));
        }
    }
    EnvelopePoint {
        speed_kmh,
        radius_m,
        mu,
        conicity: lambda,
        uncompensated_mps2,
        creep_utilisation_max: utilisation,
        authority,
        stroke_held,
        on_flange,
        stable,
        gain_margin_db: gm,
        phase_margin_deg: pm,
        delay_margin_ms: dm,
        bandwidth_hz,
        peak_db: peak,
        fault_on_the_way: fault,
        wear_ratio_to_passive,
        pass: failed.is_empty(),
        failed,
    }
}

/// The grid of `cfg`'s envelope (`[envelope]`), in grid order: speed,
/// then straight track and each radius (those within the uncompensated
/// acceleration allowed), then friction, then conicity.
fn grid(cfg: &Config, e: &EnvelopeConfig) -> Vec<(f64, Option<f64>, f64, f64)> {
    let mut points = Vec::new();
    for &speed in &e.speeds_kmh {
        let v = speed / 3.6;
        let tracks = std::iter::once(None).chain(e.radii_m.iter().copied().map(Some));
        for radius in tracks {
            if let Some(r) = radius {
                let a = v * v / r
                    - cfg.contact.gravity_mps2 * e.cant_mm * 1e-3
                        / (2.0 * cfg.vehicle.contact_half_spacing_m);
                if a.abs() > e.max_uncompensated_mps2 {
                    continue;
                }
            }
            for &mu in &e.friction {
                for &lambda in &e.conicities {
                    points.push((speed, radius, mu, lambda));
                }
            }
        }
    }
    points
}

/// How many points `cfg`'s envelope has.
pub fn point_count(cfg: &Config, e: &EnvelopeConfig) -> usize {
    grid(cfg, e).len()
}

/// Analyses the points of the envelope that `shard` picks (all without
/// one), on every core of the current rayon pool, in grid order.
pub fn run_points(
    cfg: &Config,
    e: &EnvelopeConfig,
    shard: Option<crate::sweep::Shard>,
) -> Vec<EnvelopePoint> {
    let picked: Vec<_> = grid(cfg, e)
        .into_iter()
        .enumerate()
        .filter(|(k, _)| shard.is_none_or(|s| s.picks(*k)))
        .map(|(_, p)| p)
        .collect();
    crate::sweep::par_map("envelope", &picked, |&(speed, radius, mu, lambda)| {
        analyse_point(cfg, e, speed, radius, mu, lambda)
    })
}

/// The report of every point (in grid order).
pub fn report_of(cfg: &Config, e: &EnvelopeConfig, points: Vec<EnvelopePoint>) -> EnvelopeReport {
    let pass = points.iter().all(|p| p.pass);
    EnvelopeReport {
        controller: cfg.controller.kind.name().into(),
        curvature_source: cfg.controller.curvature_source.name().into(),
        criteria: e.clone(),
        points,
        pass,
    }
}

/// Every point of `cfg`'s envelope (`[envelope]`), in grid order: speed,
/// then straight track and each radius, then friction, then conicity.
pub fn run(cfg: &Config, e: &EnvelopeConfig) -> EnvelopeReport {
    report_of(cfg, e, run_points(cfg, e, None))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// R 150 m at 40 km/h, conicity 0.2: Eq. 7 lies past the flangeway and
    /// radial steering past the linkage's stroke. The law holds every
    /// actuator short of its end stop: the point is reported without
    /// authority, with the held wheelsets as the evidence, stable with the
    /// hold in the loop, nothing latched, every wheelset wearing less than
    /// with the loop off; it passes. Without the hold the stroke runs onto
    /// its end stop, the supervisor latches on the way, and the point fails
    /// for the latch whatever the linearisation at the passive state says.
    #[test]
    fn a_point_without_authority_states_the_evidence_the_latch_and_the_wear_against_passive() {
        let cfg = Config::baseline();
        let e = EnvelopeConfig::default();
        let p = analyse_point(&cfg, &e, 40.0, Some(150.0), 0.3, 0.2);
        assert!(!p.authority, "{p:?}");
        assert_eq!(p.stroke_held, vec![1, 2, 3, 4], "{p:?}");
        assert!(p.stable && p.fault_on_the_way.is_none(), "{p:?}");
        let r = p.wear_ratio_to_passive.expect("compared with passive");
        assert!(r.is_finite() && r > 0.0 && r < 1.0, "{p:?}");
        assert!(p.pass, "{p:?}");
        let mut unheld = cfg.clone();
        unheld.controller.stroke_hold.enabled = false;
        let p = analyse_point(&unheld, &e, 40.0, Some(150.0), 0.3, 0.2);
        assert!(!p.authority, "{p:?}");
        let code = p.fault_on_the_way.clone().expect("a latch on the way");
        assert!(
            p.failed.contains(&format!("supervisor latched {code}")),
            "{p:?}"
        );
        assert!(!p.pass);
        // On straight track there is nothing to compare or latch.
        let s = analyse_point(&cfg, &e, 40.0, None, 0.3, 0.2);
        assert!(
            s.authority && s.pass && s.fault_on_the_way.is_none(),
            "{s:?}"
        );
        assert_eq!(s.wear_ratio_to_passive, None);
    }

    /// R 300 m at 75 km/h, μ 0.3, conicity 0.1: Eq. 7 lies past the
    /// flangeway, and every wheelset runs on its flange, which the point
    /// reports as its evidence of no authority (no stroke is held). Without
    /// the flange rule the leading wheelsets' integrals drive the trailing
    /// actuators to their holds and the trailing wheelsets wear more than
    /// three times what they do with the loop off; with it, less than 1.4
    /// times.
    #[test]
    fn a_wheelset_on_its_flange_leaves_no_authority_and_the_flange_rule_spares_the_trailing_ones() {
        let cfg = Config::baseline();
        let e = EnvelopeConfig::default();
        let p = analyse_point(&cfg, &e, 75.0, Some(300.0), 0.3, 0.1);
        assert!(!p.authority, "{p:?}");
        assert_eq!(p.on_flange, vec![1, 2, 3, 4], "{p:?}");
        assert!(p.stroke_held.is_empty(), "{p:?}");
        let held = p.wear_ratio_to_passive.expect("compared with passive");
        assert!(held < 1.4, "{p:?}");
        let mut unheld = cfg.clone();
        unheld.controller.two_dof.flange_hold = false;
        let p = analyse_point(&unheld, &e, 75.0, Some(300.0), 0.3, 0.1);
        assert_eq!(p.stroke_held, vec![2, 4], "{p:?}");
        let wound = p.wear_ratio_to_passive.expect("compared with passive");
        assert!(wound > 3.0, "{p:?}");
    }
}
