//! The closed steering loop, linearised: plant, PID, computation delay and
//! actuator lag, about an operating point. Its eigenvalues say whether a
//! control law is stable there, and how well damped.
//!
//! The plant is linearised numerically (`plant::stability::linearise_at`);
//! per wheelset the loop adds the PID's integral and derivative-filter
//! states, a first-order Padé approximation of the loop delay (one sample
//! of computation plus half a sample of zero-order hold) and the actuator's
//! first-order lag. The linkage is taken as its local gain (force and torque
//! in proportion), the reference as fixed: this is the loop's own stability,
//! not its tracking.

use crate::config::Config;
use crate::simrun;
use controller::{ControllerKind, PidGains};
use nalgebra::DMatrix;

use plant::model::{wheelset_dof, Geometry, State, NX};
use plant::stability::{eigenvalues, linearise_at};
use plant::{Variant, Vehicle};
use rt_core::msg::WHEELSETS;
use serde::Serialize;

/// One closed-loop eigenvalue.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LoopMode {
    /// Damped frequency.
    pub frequency_hz: f64,
    /// Damping ratio (negative: unstable).
    pub damping_ratio: f64,
    /// Real part (1/s).
    pub re: f64,
}

/// The loop of one control law at one operating point.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LoopReport {
    /// `paper` or `feedforward`.
    pub controller: String,
    /// `straight` or `curve`.
    pub point: String,
    /// Every eigenvalue in the left half-plane.
    pub stable: bool,
    /// The least damped oscillatory modes above 0.5 Hz, worst first.
    pub least_damped: Vec<LoopMode>,
    /// Where the response of wheelset 1's offset to its reference falls
    /// 3 dB below its value at 0.05 Hz (stable loops only; null if it stays
    /// above up to 100 Hz).
    pub bandwidth_hz: Option<f64>,
}

const EXTRA: usize = 4; // integral, derivative filter, delay, actuator lag

/// The input column of wheelset `i`'s reference in [`closed_loop`]'s state
/// equation: the reference enters the error e = r - y like -y does.
pub fn reference_input(gains: &PidGains, delay_s: f64, lag_s: f64, i: usize) -> Vec<f64> {
    let n = NX + EXTRA * WHEELSETS;
    let tf = gains.derivative_filter_s.max(1e-4);
    let lag = lag_s.max(1e-5);
    let (z, f, w, t) = (
        NX + EXTRA * i,
        NX + EXTRA * i + 1,
        NX + EXTRA * i + 2,
        NX + EXTRA * i + 3,
    );
    let mut b = vec![0.0; n];
    let u_r = gains.p + gains.d / tf;
    b[z] = 1.0;
    b[f] = 1.0 / tf;
    if delay_s > 0.0 {
        b[w] = 2.0 / delay_s * u_r;
        b[t] = -u_r / lag;
    } else {
        b[t] = u_r / lag;
    }
    b
}

/// |y_i / r_i| of the closed loop `m` at `freq_hz`, by one complex solve.
pub fn reference_gain(m: &DMatrix<f64>, b: &[f64], output: usize, freq_hz: f64) -> f64 {
    use num_complex::Complex64;
    let n = m.nrows();
    let jw = Complex64::new(0.0, 2.0 * std::f64::consts::PI * freq_hz);
    let a = DMatrix::<Complex64>::from_fn(n, n, |r, c| {
        let v = Complex64::new(-m[(r, c)], 0.0);
        if r == c {
            v + jw
        } else {
            v
        }
    });
    let rhs = nalgebra::DVector::<Complex64>::from_fn(n, |r, _| Complex64::new(b[r], 0.0));
    a.lu().solve(&rhs).map_or(f64::NAN, |x| x[output].norm())
}

/// The -3 dB bandwidth of wheelset 1's reference-to-offset response.
fn bandwidth(m: &DMatrix<f64>, b: &[f64]) -> Option<f64> {
    let out = wheelset_dof(0);
    let dc = reference_gain(m, b, out, 0.05);
    let target = dc / std::f64::consts::SQRT_2;
    // Log sweep, then bisection on the first crossing.
    let mut lo = 0.05_f64;
    let mut f = lo;
    while f < 100.0 {
        let next = f * 1.05;
        if reference_gain(m, b, out, next) < target {
            let (mut a, mut c) = (f, next);
            for _ in 0..40 {
                let mid = (a * c).sqrt();
                if reference_gain(m, b, out, mid) < target {
                    c = mid;
                } else {
                    a = mid;
                }
            }
            return Some(c);
        }
        lo = next;
        f = next;
    }
    let _ = lo;
    None
}

/// The closed-loop system matrix about (`x`, `g`, `torque`).
pub fn closed_loop(
    vehicle: &Vehicle,
    point: (&State, &Geometry, &[f64; WHEELSETS]),
    gains: &PidGains,
    delay_s: f64,
    lag_s: f64,
) -> DMatrix<f64> {
    let (a, b) = linearise_at(vehicle, point.0, point.1, point.2);
    let n = NX + EXTRA * WHEELSETS;
    let mut m = DMatrix::zeros(n, n);
    m.view_mut((0, 0), (NX, NX)).copy_from(&a);
    let tf = gains.derivative_filter_s.max(1e-4);
    let lag = lag_s.max(1e-5);
    for i in 0..WHEELSETS {
        let y = wheelset_dof(i);
        let (z, f, w, t) = (
            NX + EXTRA * i,
            NX + EXTRA * i + 1,
            NX + EXTRA * i + 2,
            NX + EXTRA * i + 3,
        );
        // u = P e + I z + D (e - f) / Tf with e = -y about the operating point.
        let mut u = vec![0.0; n];
        u[y] = -(gains.p + gains.d / tf);
        u[z] = gains.i;
        u[f] = -gains.d / tf;
        m[(z, y)] = -1.0;
        m[(f, y)] = -1.0 / tf;
        m[(f, f)] = -1.0 / tf;
        for (c, uc) in u.iter().enumerate() {
            if delay_s > 0.0 {
                // Padé: u_delayed = -u + 2 w, w' = (2 / T)(u - w).
                m[(w, c)] += 2.0 / delay_s * uc;
                m[(t, c)] += -uc / lag;
            } else {
                m[(t, c)] += uc / lag;
            }
        }
        if delay_s > 0.0 {
            m[(w, w)] -= 2.0 / delay_s;
            m[(t, w)] += 2.0 / lag;
        } else {
            m[(w, w)] = -1.0;
        }
        m[(t, t)] -= 1.0 / lag;
        for r in 0..NX {
            m[(r, t)] += b[(r, i)];
        }
    }
    m
}

fn report(controller: &str, point: &str, m: &DMatrix<f64>, b: &[f64]) -> LoopReport {
    let ev = eigenvalues(m);
    let stable = ev.iter().all(|l| l.re < 0.0);
    let mut modes: Vec<LoopMode> = ev
        .iter()
        .filter(|l| l.im > 0.0 && l.im / (2.0 * std::f64::consts::PI) > 0.5)
        .map(|l| LoopMode {
            frequency_hz: l.im / (2.0 * std::f64::consts::PI),
            damping_ratio: -l.re / l.norm(),
            re: l.re,
        })
        .collect();
    modes.sort_by(|a, b| a.damping_ratio.total_cmp(&b.damping_ratio));
    modes.truncate(4);
    LoopReport {
        controller: controller.into(),
        point: point.into(),
        stable,
        least_damped: modes,
        bandwidth_hz: if stable { bandwidth(m, b) } else { None },
    }
}

/// Both control laws of `cfg`, on straight track and in the curving state
/// the default controller holds `curve_s` seconds into the run.
pub fn analyse(cfg: &Config, curve_s: f64) -> Vec<LoopReport> {
    let mut run_cfg = cfg.clone();
    run_cfg.run.duration_s = curve_s;
    run_cfg.run.window_s = [0.0, curve_s];
    run_cfg.controller.kind = ControllerKind::Feedforward;
    let curving = simrun::run(&run_cfg, Variant::Active);
    let (xc, gc, tc) = curving.final_point;
    let vehicle = curving.vehicle;
    let straight_g = vehicle.straight_geometry();
    let tick_s = cfg.run.tick_us as f64 * 1e-6;
    // One sample of computation, half a sample of zero-order hold.
    let delay_s = 1.5 * tick_s;
    let lag_s = cfg.actuators.lag_s;
    let mut out = Vec::new();
    for (name, gains) in [
        ("paper", &cfg.controller.paper),
        ("feedforward", &cfg.controller.feedforward),
    ] {
        let zero = State::zeros();
        let b = reference_input(gains, delay_s, lag_s, 0);
        let m = closed_loop(
            &vehicle,
            (&zero, &straight_g, &[0.0; 4]),
            gains,
            delay_s,
            lag_s,
        );
        out.push(report(name, "straight", &m, &b));
        let m = closed_loop(&vehicle, (&xc, &gc, &tc), gains, delay_s, lag_s);
        out.push(report(name, "curve", &m, &b));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_control_the_loop_is_the_passive_vehicle() {
        // Zero gains: the closed loop's eigenvalues are the plant's plus the
        // added states' own (integrators at 0, filters, delay, lag).
        let cfg = Config::baseline();
        let v = Vehicle::new(&cfg.vehicle, &cfg.contact, Variant::Active, 20.0);
        let g = v.straight_geometry();
        let zero_gains = PidGains {
            p: 0.0,
            i: 0.0,
            d: 0.0,
            ..PidGains::default()
        };
        let m = closed_loop(
            &v,
            (&State::zeros(), &g, &[0.0; 4]),
            &zero_gains,
            0.0015,
            0.002,
        );
        let plant_max = eigenvalues(&plant::stability::linearise(&v))
            .iter()
            .map(|l| l.re)
            .fold(f64::NEG_INFINITY, f64::max);
        let loop_ev = eigenvalues(&m);
        let loop_max = loop_ev
            .iter()
            .map(|l| l.re)
            .fold(f64::NEG_INFINITY, f64::max);
        // The integrators sit at zero; nothing else moves the plant's modes.
        assert!(loop_max.abs() < 1e-9, "{loop_max}");
        let plant_like = loop_ev
            .iter()
            .filter(|l| l.re < -1e-9)
            .map(|l| l.re)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            (plant_like - plant_max).abs() < 1e-6,
            "{plant_like} vs {plant_max}"
        );
    }

    #[test]
    fn the_default_law_is_stable_and_keeps_the_3_hz_bandwidth_of_the_design() {
        let r = analyse(&Config::baseline(), 20.0);
        for x in r.iter().filter(|x| x.controller == "feedforward") {
            assert!(x.stable, "{x:?}");
            let bw = x.bandwidth_hz.expect("a bandwidth");
            assert!(bw > 3.0, "{}: {bw} Hz", x.point);
        }
    }

    #[test]
    fn reference_gain_is_one_at_low_frequency_with_integral_action() {
        // The integral drives the offset to the reference: |y/r| -> 1.
        let cfg = Config::baseline();
        let v = Vehicle::new(&cfg.vehicle, &cfg.contact, Variant::Active, 75.0 / 3.6);
        let g = v.straight_geometry();
        let gains = &cfg.controller.feedforward;
        let m = closed_loop(&v, (&State::zeros(), &g, &[0.0; 4]), gains, 0.0015, 0.002);
        let b = reference_input(gains, 0.0015, 0.002, 0);
        let k = reference_gain(&m, &b, wheelset_dof(0), 0.001);
        assert!((k - 1.0).abs() < 0.01, "{k}");
        // And it rolls off well above the bandwidth.
        assert!(reference_gain(&m, &b, wheelset_dof(0), 50.0) < 0.3);
    }

    /// What the baseline notes state of the paper's gains, checked on this
    /// model: stable without loop delay; with one sample of computation and
    /// half a sample of hold (1.5 ms) and the 2 ms actuator lag, the curving
    /// state has lost the margin (the reason the paper's law is not the
    /// default).
    #[test]
    fn the_paper_law_needs_less_delay_than_this_loop_has() {
        let cfg = Config::baseline();
        let no_delay = Config {
            run: crate::config::RunConfig {
                tick_us: 100,
                ..cfg.run.clone()
            },
            actuators: actuators::ActuatorParams {
                lag_s: 0.0,
                ..cfg.actuators.clone()
            },
            ..cfg.clone()
        };
        for r in analyse(&no_delay, 20.0)
            .iter()
            .filter(|x| x.controller == "paper")
        {
            assert!(r.stable, "without delay: {r:?}");
        }
        let r = analyse(&cfg, 20.0);
        let straight = r
            .iter()
            .find(|x| x.controller == "paper" && x.point == "straight")
            .unwrap();
        let curve = r
            .iter()
            .find(|x| x.controller == "paper" && x.point == "curve")
            .unwrap();
        assert!(straight.stable, "{straight:?}");
        assert!(!curve.stable, "{curve:?}");
    }
}
