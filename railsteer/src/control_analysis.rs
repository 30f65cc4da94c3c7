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

use plant::model::{bogie_dof, wheelset_dof, Geometry, State, NQ, NX};
use plant::stability::{eigenvalues, linearise_at};
use plant::{Variant, Vehicle};
use rt_core::msg::{bogie_of, BOGIES, WHEELSETS};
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
    /// The rightmost eigenvalue (1/s real part, Hz): what makes the loop
    /// unstable when it is.
    pub rightmost: LoopMode,
    /// The least damped oscillatory modes above 0.5 Hz, worst first.
    pub least_damped: Vec<LoopMode>,
    /// The -3 dB bandwidth of wheelset 1's offset against its reference:
    /// the lowest frequency where |y/r| falls below 1/√2 of its value at
    /// DC (1, by the integral action). Stable loops only.
    pub bandwidth_hz: Option<f64>,
    /// The highest frequency (up to 100 Hz) at which |y/r| is still at least
    /// 1/√2: where the servo finally rolls off, above any low-frequency dip.
    pub rolloff_hz: Option<f64>,
}

const EXTRA: usize = 4; // integral, derivative filter, delay, actuator lag

/// The curvature estimate's loop: the reference (Eq. 7) and the feed-forward
/// follow the bogies' own yaw rates (κ̂ = -ω/V, low-passed), so the steering
/// moves its own reference. One state per bogie, after the wheelsets'.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimator {
    /// Reference offset per unit curvature, a r0 / λ.
    pub reference_per_curvature_m2: f64,
    /// Feed-forward torque per unit curvature on a front wheelset (the rear
    /// one takes its negative); 0 for the paper's law.
    pub feedforward_per_curvature_n_m2: f64,
    /// The estimate's filter time constant.
    pub tau_s: f64,
}

impl Estimator {
    /// The estimator of `cfg`'s controller for law `kind`.
    pub fn of(cfg: &Config, kind: ControllerKind) -> Self {
        let d = simrun::vehicle_design(cfg);
        Self {
            reference_per_curvature_m2: d.half_gauge_m * d.wheel_radius_m / d.conicity,
            feedforward_per_curvature_n_m2: match kind {
                ControllerKind::Paper => 0.0,
                ControllerKind::Feedforward => {
                    -cfg.controller.feedforward_gain
                        * d.primary_yaw_n_m_per_rad
                        * d.semi_wheelbase_m
                }
            },
            tau_s: cfg.controller.curvature_filter_s.max(1e-4),
        }
    }
}

/// The closed loop's own states of wheelset `i`, after the plant's: the
/// PID's integral, its derivative filter, the delay's Padé state and the
/// applied torque (the actuator's lag).
fn loop_states(i: usize) -> (usize, usize, usize, usize) {
    let base = NX + EXTRA * i;
    (base, base + 1, base + 2, base + 3)
}

/// The input column of wheelset `i`'s reference in [`closed_loop`]'s state
/// equation: the reference enters the error e = r - y like -y does.
pub fn reference_input(gains: &PidGains, delay_s: f64, lag_s: f64, i: usize) -> Vec<f64> {
    let n = NX + EXTRA * WHEELSETS + BOGIES;
    let tf = gains.derivative_filter_s.max(1e-4);
    let lag = lag_s.max(1e-5);
    let (z, f, w, t) = loop_states(i);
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

/// The -3 dB bandwidth and the roll-off of wheelset 1's reference-to-offset
/// response (see [`LoopReport`]), by a log sweep from 1 mHz to 100 Hz and
/// bisection at the crossings.
fn bandwidth(m: &DMatrix<f64>, b: &[f64]) -> (Option<f64>, Option<f64>) {
    let out = wheelset_dof(0);
    let gain = |f: f64| reference_gain(m, b, out, f);
    let target = gain(1e-4) / std::f64::consts::SQRT_2;
    let refine = |mut lo: f64, mut hi: f64, above_at_lo: bool| {
        for _ in 0..40 {
            let mid = (lo * hi).sqrt();
            if (gain(mid) >= target) == above_at_lo {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    };
    let mut freqs = vec![1e-3];
    while *freqs.last().expect("non-empty") < 100.0 {
        let f = freqs.last().expect("non-empty") * 1.03;
        freqs.push(f);
    }
    let above: Vec<bool> = freqs.iter().map(|&f| gain(f) >= target).collect();
    let first = (1..freqs.len()).find(|&k| above[k - 1] && !above[k]);
    let last = (1..freqs.len()).rev().find(|&k| above[k - 1] && !above[k]);
    (
        first.map(|k| refine(freqs[k - 1], freqs[k], true)),
        last.map(|k| refine(freqs[k - 1], freqs[k], true)),
    )
}

/// The closed-loop system matrix about (`x`, `g`, `torque`), with the
/// curvature estimator's loop when `estimator` is given (without it, the
/// estimator's states are left decoupled and the reference fixed).
pub fn closed_loop(
    vehicle: &Vehicle,
    point: (&State, &Geometry, &[f64; WHEELSETS]),
    gains: &PidGains,
    delay_s: f64,
    lag_s: f64,
    estimator: Option<&Estimator>,
) -> DMatrix<f64> {
    let (a, b) = linearise_at(vehicle, point.0, point.1, point.2);
    let n = NX + EXTRA * WHEELSETS + BOGIES;
    let mut m = DMatrix::zeros(n, n);
    m.view_mut((0, 0), (NX, NX)).copy_from(&a);
    let tf = gains.derivative_filter_s.max(1e-4);
    let lag = lag_s.max(1e-5);
    let kappa = |j: usize| NX + EXTRA * WHEELSETS + j;
    for j in 0..BOGIES {
        match estimator {
            // κ̂' = (-ω/V - κ̂)/τ, ω the bogie's yaw rate (its perturbation).
            Some(e) => {
                m[(kappa(j), NQ + bogie_dof(j) + 1)] = -1.0 / (vehicle.speed_mps * e.tau_s);
                m[(kappa(j), kappa(j))] = -1.0 / e.tau_s;
            }
            None => m[(kappa(j), kappa(j))] = -1.0,
        }
    }
    for i in 0..WHEELSETS {
        let y = wheelset_dof(i);
        let (z, f, w, t) = loop_states(i);
        // u = P e + I z + D (e - f) / Tf + ff, with e = r - y about the
        // operating point; r and ff follow the bogie's curvature estimate.
        let mut u = vec![0.0; n];
        u[y] = -(gains.p + gains.d / tf);
        u[z] = gains.i;
        u[f] = -gains.d / tf;
        m[(z, y)] = -1.0;
        m[(f, y)] = -1.0 / tf;
        m[(f, f)] = -1.0 / tf;
        if let Some(e) = estimator {
            let k = kappa(bogie_of(i));
            let r = e.reference_per_curvature_m2;
            let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
            let d_on_error = !gains.derivative_on_measurement;
            u[k] = gains.p * r + sign * e.feedforward_per_curvature_n_m2;
            m[(z, k)] += r;
            if d_on_error {
                u[k] += gains.d / tf * r;
                m[(f, k)] += r / tf;
            }
        }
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
    let worst = ev
        .iter()
        .max_by(|a, b| a.re.total_cmp(&b.re))
        .copied()
        .unwrap_or_default();
    let rightmost = LoopMode {
        frequency_hz: worst.im.abs() / (2.0 * std::f64::consts::PI),
        damping_ratio: -worst.re / worst.norm().max(1e-300),
        re: worst.re,
    };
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
    let bw = if stable {
        bandwidth(m, b)
    } else {
        (None, None)
    };
    LoopReport {
        controller: controller.into(),
        point: point.into(),
        stable,
        rightmost,
        least_damped: modes,
        bandwidth_hz: bw.0,
        rolloff_hz: bw.1,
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
    // A simulation run always has its final point.
    let (xc, gc, tc) = curving
        .final_point
        .expect("simrun::run records the final operating point");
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
        let kind = if name == "paper" {
            ControllerKind::Paper
        } else {
            ControllerKind::Feedforward
        };
        let est = Estimator::of(cfg, kind);
        let m = closed_loop(
            &vehicle,
            (&zero, &straight_g, &[0.0; 4]),
            gains,
            delay_s,
            lag_s,
            Some(&est),
        );
        out.push(report(name, "straight", &m, &b));
        let m = closed_loop(&vehicle, (&xc, &gc, &tc), gains, delay_s, lag_s, Some(&est));
        out.push(report(name, "curve", &m, &b));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_control_the_loop_is_the_passive_vehicle() {
        // Zero gains: every eigenvalue of the plant is one of the loop's;
        // the added states bring only their own (integrators at 0, filters,
        // delay, lag, estimator).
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
            None,
        );
        let loop_ev = eigenvalues(&m);
        for l in eigenvalues(&plant::stability::linearise(&v)) {
            let nearest = loop_ev
                .iter()
                .map(|x| (x - l).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(
                nearest < 1e-6 * (1.0 + l.norm()),
                "plant eigenvalue {l} missing ({nearest})"
            );
        }
        let max = loop_ev
            .iter()
            .map(|l| l.re)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(max.abs() < 1e-9, "the integrators sit at 0: {max}");
    }

    #[test]
    fn the_default_law_is_stable_on_straight_track_and_in_the_curve() {
        let r = analyse(&Config::baseline(), 20.0);
        for x in r.iter().filter(|x| x.controller == "feedforward") {
            assert!(x.stable, "{x:?}");
            // The crossings bracket a real dip and a real roll-off.
            let (bw, roll) = (x.bandwidth_hz.unwrap(), x.rolloff_hz.unwrap());
            assert!(bw < roll, "{x:?}");
        }
    }

    #[test]
    fn reference_gain_is_one_at_low_frequency_with_integral_action() {
        // The integral drives the offset to the reference: |y/r| -> 1.
        let cfg = Config::baseline();
        let v = Vehicle::new(&cfg.vehicle, &cfg.contact, Variant::Active, 75.0 / 3.6);
        let g = v.straight_geometry();
        let gains = &cfg.controller.feedforward;
        let m = closed_loop(
            &v,
            (&State::zeros(), &g, &[0.0; 4]),
            gains,
            0.0015,
            0.002,
            None,
        );
        let b = reference_input(gains, 0.0015, 0.002, 0);
        let k = reference_gain(&m, &b, wheelset_dof(0), 0.001);
        assert!((k - 1.0).abs() < 0.01, "{k}");
        // And it rolls off well above the bandwidth.
        assert!(reference_gain(&m, &b, wheelset_dof(0), 50.0) < 0.3);
    }

    /// What the paper's gains do in this loop (the reason they are not
    /// the default). As published, the derivative acts on the error, and so
    /// on the reference, which follows the bogie's own yaw rate through the
    /// curvature estimate: a real pole far in the right half-plane, whatever
    /// the delay. With the derivative on the measurement that path is cut:
    /// stable without delay and lag (the baseline notes' statement); with
    /// this loop's 1.5 ms and 2 ms, stable on straight track but not in the
    /// curving state.
    #[test]
    fn the_paper_gains_in_this_loop() {
        let cfg = Config::baseline();
        for r in analyse(&cfg, 20.0)
            .iter()
            .filter(|x| x.controller == "paper")
        {
            assert!(
                !r.stable && r.rightmost.frequency_hz < 0.01 && r.rightmost.re > 50.0,
                "{r:?}"
            );
        }
        let mut dom = cfg.clone();
        dom.controller.paper.derivative_on_measurement = true;
        let no_delay = Config {
            run: crate::config::RunConfig {
                tick_us: 100,
                ..dom.run.clone()
            },
            actuators: actuators::ActuatorParams {
                lag_s: 0.0,
                ..dom.actuators.clone()
            },
            ..dom.clone()
        };
        for r in analyse(&no_delay, 20.0)
            .iter()
            .filter(|x| x.controller == "paper")
        {
            assert!(r.stable, "without delay: {r:?}");
        }
        let r = analyse(&dom, 20.0);
        let find = |p: &str| {
            r.iter()
                .find(|x| x.controller == "paper" && x.point == p)
                .unwrap()
        };
        assert!(find("straight").stable, "{:?}", find("straight"));
        assert!(!find("curve").stable, "{:?}", find("curve"));
    }
}
