//! The closed steering loop, linearised: plant, PID, computation delay and
//! actuator lag, about an operating point. Its eigenvalues say whether a
//! control law is stable there, and how well damped.
//!
//! The plant is linearised numerically (`plant::stability::linearise_at`);
//! per wheelset the loop adds the PID's integral and derivative-filter
//! states, a second-order Padé approximation of the loop delay (one sample
//! of computation plus half a sample of zero-order hold) and the actuator's
//! first-order lag. The linkage is taken as its local gain (force and torque
//! in proportion), the reference as fixed: this is the loop's own stability,
//! not its tracking.

use crate::config::Config;
use crate::simrun;
use controller::{ControllerKind, ModelPoint, PidGains, TwoDofParams};
use nalgebra::DMatrix;

use plant::model::{bogie_dof, wheelset_dof, Geometry, State, NQ, NX};
pub use plant::stability::Resolvent;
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

/// The most states any law needs per wheelset (the two-dof law's seven;
/// a PID uses two and leaves the rest decoupled).
pub const LAW_STATES: usize = 10;

/// The two-dof law's integral among a wheelset's law states.
const INTEGRAL_STATE: usize = 3;
/// The stroke hold's ceiling among them (unused but when held).
const HOLD_STATE: usize = 9;

/// Per wheelset: the law's states, the delay's two Padé states and the
/// applied torque (the actuator's lag).
const EXTRA: usize = LAW_STATES + 3;

/// One wheelset's control law as a linear system about its operating
/// point, with the wheelset's reference r (a test excitation), its curving
/// reference r_c (Eq. 7 of the curvature), its measured offset y and the
/// curvature κ as inputs:
///
/// x' = a x + b_r r + b_c r_c + b_y y,
/// u = c·x + d_r r + d_c r_c + d_y y + u_per_curvature κ.
#[derive(Debug, Clone, PartialEq)]
pub struct WheelsetLaw {
    /// LAW_STATES × LAW_STATES.
    pub a: DMatrix<f64>,
    /// The reference's input column.
    pub b_r: Vec<f64>,
    /// The curving reference's input column.
    pub b_c: Vec<f64>,
    /// The measurement's input column.
    pub b_y: Vec<f64>,
    /// The output row of the part applied through the law's mix (the
    /// feedback).
    pub c: Vec<f64>,
    /// The output row of the part applied to the wheelset's own actuator
    /// only (the two-dof law's feed-forward).
    pub c_own: Vec<f64>,
    /// The reference's feed-through.
    pub d_r: f64,
    /// The curving reference's feed-through.
    pub d_c: f64,
    /// The measurement's feed-through.
    pub d_y: f64,
    /// Torque per unit curvature outside the reference (the curving
    /// feed-forward), N m².
    pub u_per_curvature: f64,
}

impl WheelsetLaw {
    fn zeros() -> Self {
        let mut a = DMatrix::zeros(LAW_STATES, LAW_STATES);
        // Unused states: decoupled and stable (distinct rates: a block of
        // one eigenvalue repeated many times stalls the Schur iteration).
        for k in 0..LAW_STATES {
            a[(k, k)] = -2.0 - k as f64;
        }
        Self {
            a,
            b_r: vec![0.0; LAW_STATES],
            b_c: vec![0.0; LAW_STATES],
            b_y: vec![0.0; LAW_STATES],
            c: vec![0.0; LAW_STATES],
            c_own: vec![0.0; LAW_STATES],
            d_r: 0.0,
            d_c: 0.0,
            d_y: 0.0,
            u_per_curvature: 0.0,
        }
    }

    /// The PID of `g` (states: integral, derivative filter) plus a curving
    /// torque of `u_per_curvature` N m².
    pub fn pid(g: &PidGains, u_per_curvature: f64) -> Self {
        let mut l = Self::zeros();
        let tf = g.derivative_filter_s.max(1e-4);
        // z' = r - y; f' = (e_d - f)/tf with e_d = r - y (on the error) or
        // -y (on the measurement); u = P e + I z + D (e_d - f)/tf.
        l.a[(0, 0)] = 0.0;
        l.b_r[0] = 1.0;
        l.b_y[0] = -1.0;
        l.a[(1, 1)] = -1.0 / tf;
        l.b_y[1] = -1.0 / tf;
        if !g.derivative_on_measurement {
            l.b_r[1] = 1.0 / tf;
        }
        l.c[0] = g.i;
        l.c[1] = -g.d / tf;
        l.d_y = -(g.p + g.d / tf);
        l.d_r = g.p
            + if g.derivative_on_measurement {
                0.0
            } else {
                g.d / tf
            };
        // A PID does not tell the two references apart.
        l.b_c = l.b_r.clone();
        l.d_c = l.d_r;
        l.u_per_curvature = u_per_curvature;
        l
    }

    /// The two-dof law of `p` at model point `m` (see
    /// [`controller::two_dof`]), plus a radial-steering torque of
    /// `u_per_curvature` N m². States: the excitation's reference model
    /// r_f, ṙ_f, its feed-forward after the model zero's low-pass, the
    /// integral, the derivative's filter, the roll-off's two, and the
    /// curving reference's model r_c, ṙ_c.
    pub fn two_dof(p: &TwoDofParams, m: &ModelPoint, u_per_curvature: f64) -> Self {
        let mut l = Self::zeros();
        let tau = std::f64::consts::TAU;
        let (g0, wn, zeta, z) = (
            m.dc_gain_m_per_n_m,
            m.natural_rad_s,
            m.damping,
            m.zero_rad_s,
        );
        let wq = tau * p.reference_hz;
        let zq = p.reference_damping;
        // r_f'' = wq² (r - r_f) - 2 zq wq r_f'.
        l.a[(0, 0)] = 0.0;
        l.a[(0, 1)] = 1.0;
        l.a[(1, 0)] = -wq * wq;
        l.a[(1, 1)] = -2.0 * zq * wq;
        l.b_r[1] = wq * wq;
        // The same for the curving reference: r_c'' = wq² (r_c - x7) - ...
        l.a[(7, 7)] = 0.0;
        l.a[(7, 8)] = 1.0;
        l.a[(8, 7)] = -wq * wq;
        l.a[(8, 8)] = -2.0 * zq * wq;
        l.b_c[8] = wq * wq;
        // inverse = k (r_f + 2ζ/ωn r_f' + r_f''/ωn²) / G0, through 1/(1 + s/z).
        let k = p.model_gain / g0;
        let c_rf = k * (1.0 - wq * wq / (wn * wn));
        let c_rfd = k * (2.0 * zeta / wn - 2.0 * zq * wq / (wn * wn));
        let c_r = k * wq * wq / (wn * wn);
        l.a[(2, 0)] = z * c_rf;
        l.a[(2, 1)] = z * c_rfd;
        l.a[(2, 2)] = -z;
        l.b_r[2] = z * c_r;
        // z' = r_f + r_c - y.
        l.a[(3, 3)] = 0.0;
        l.a[(3, 0)] = 1.0;
        l.a[(3, 7)] = 1.0;
        l.b_y[3] = -1.0;
        // Filtered offset: f' = (y - f)/td, its rate (y - f)/td.
        let td = p.derivative_filter_s;
        l.a[(4, 4)] = -1.0 / td;
        l.b_y[4] = 1.0 / td;
        // v = kp (r_f + r_c - y) + ki z + kd (r_f' + r_c' - (y - f)/td).
        let (kp, ki, kd) = p.gains_at(m);
        let mut v_x = [0.0; LAW_STATES];
        v_x[0] = kp;
        v_x[7] = kp;
        v_x[1] = kd;
        v_x[8] = kd;
        v_x[3] = ki;
        v_x[4] = kd / td;
        let v_y = -kp - kd / td;
        // Roll-off: s1'' = wr² (v - s1) - 2 zr wr s1'.
        let wr = tau * p.rolloff_hz;
        l.a[(5, 5)] = 0.0;
        l.a[(5, 6)] = 1.0;
        for (c, vc) in v_x.iter().enumerate() {
            l.a[(6, c)] += wr * wr * vc;
        }
        l.b_y[6] += wr * wr * v_y;
        l.a[(6, 5)] -= wr * wr;
        l.a[(6, 6)] = -2.0 * p.rolloff_damping * wr;
        l.c_own[2] = 1.0;
        l.c[5] = 1.0;
        l.u_per_curvature = u_per_curvature;
        l
    }
}

/// A law's four wheelset loops, linearised: each computes a torque of its
/// own and a (virtual) one; wheelset j's actuator is asked for its own,
/// plus Σ_i mix[j][i] of the virtual ones (the two-dof law's bogie
/// decoupler on its feedback; the identity for the PIDs), plus its own
/// `u_per_curvature` κ.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearLaw {
    /// Per wheelset.
    pub wheelsets: [WheelsetLaw; WHEELSETS],
    /// The actuator demands per virtual torque.
    pub mix: [[f64; WHEELSETS]; WHEELSETS],
    /// The wheelsets whose actuator the two-dof law's stroke hold holds
    /// short of its end stop at the operating point (see
    /// [`controller::stroke_hold`]): their demand is the hold's ceiling, an
    /// integral on the steering angle, C' = -K (ψ_w - ψ_b), and their own
    /// loop's integral stands (the law takes its steps back).
    pub held: [bool; WHEELSETS],
    /// K, N m per rad s.
    pub hold_rate_n_m_per_rad_s: f64,
}

/// The identity mix.
fn identity_mix() -> [[f64; WHEELSETS]; WHEELSETS] {
    std::array::from_fn(|j| std::array::from_fn(|i| if i == j { 1.0 } else { 0.0 }))
}

impl LinearLaw {
    /// The same PID on every wheelset, no curving torque.
    pub fn pid(g: &PidGains) -> Self {
        Self {
            wheelsets: std::array::from_fn(|_| WheelsetLaw::pid(g, 0.0)),
            mix: identity_mix(),
            held: [false; WHEELSETS],
            hold_rate_n_m_per_rad_s: 0.0,
        }
    }

    /// Law `kind` of `cfg` at `speed_mps` (the two-dof law's gains and
    /// model are scheduled on speed).
    pub fn of(cfg: &Config, kind: ControllerKind, speed_mps: f64) -> Self {
        let d = crate::parts::vehicle_design(cfg);
        let c = &cfg.controller;
        // The radial-steering torque per curvature on wheelset w: negative
        // on the leading wheelsets (see `SteeringLaw::update`).
        let radial = |w: usize| {
            let sign = if w.is_multiple_of(2) { -1.0 } else { 1.0 };
            sign * c.feedforward_gain * d.primary_yaw_n_m_per_rad * d.semi_wheelbase_m
        };
        let mix = match kind {
            ControllerKind::TwoDof => std::array::from_fn(|j| {
                std::array::from_fn(|i| {
                    if i / 2 == j / 2 {
                        d.steering.decoupler[j % 2][i % 2]
                    } else {
                        0.0
                    }
                })
            }),
            _ => identity_mix(),
        };
        Self {
            wheelsets: std::array::from_fn(|w| match kind {
                ControllerKind::Paper => WheelsetLaw::pid(&c.paper, 0.0),
                ControllerKind::Feedforward => WheelsetLaw::pid(&c.feedforward, radial(w)),
                ControllerKind::TwoDof => {
                    WheelsetLaw::two_dof(&c.two_dof, &d.steering.at(w, speed_mps), radial(w))
                }
            }),
            mix,
            held: [false; WHEELSETS],
            hold_rate_n_m_per_rad_s: c.stroke_hold.gain
                * d.primary_yaw_n_m_per_rad
                * std::f64::consts::TAU
                * c.stroke_hold.integral_hz,
        }
    }

    /// The same law with the actuators of `held` held short of their end
    /// stops (the two-dof law with its stroke hold on; the others have
    /// none).
    pub fn holding(mut self, cfg: &Config, held: [bool; WHEELSETS]) -> Self {
        let hold = &cfg.controller.stroke_hold;
        if cfg.controller.kind == ControllerKind::TwoDof && hold.enabled {
            self.held = held;
        }
        self
    }
}

/// The curvature estimate's loop: the reference (Eq. 7) and the curving
/// torque follow the bogies' own yaw rates (κ̂ = -ω/V, low-passed), so the
/// steering moves its own reference. One state per bogie, after the
/// wheelsets'.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimator {
    /// Reference offset per unit curvature, a r0 / λ.
    pub reference_per_curvature_m2: f64,
    /// The estimate's filter time constant.
    pub tau_s: f64,
}

impl Estimator {
    /// The estimator of `cfg`'s controller.
    pub fn of(cfg: &Config) -> Self {
        let v = &cfg.vehicle;
        Self {
            reference_per_curvature_m2: v.half_gauge_m * v.wheel_radius_m / v.conicity_active,
            tau_s: cfg.controller.curvature_filter_s.max(1e-4),
        }
    }
}

/// The estimator loop of `cfg`'s controller: with the curvature from the
/// track map the reference does not follow the bogie's own yaw, so there
/// is none.
pub fn estimator_for(cfg: &Config) -> Option<Estimator> {
    match cfg.controller.curvature_source {
        controller::CurvatureSource::Gyro => Some(Estimator::of(cfg)),
        controller::CurvatureSource::TrackMap | controller::CurvatureSource::Fused => None,
    }
}

/// The closed loop's own states of wheelset `i`, after the plant's: the
/// law's first state, the delay's two Padé states and the applied torque
/// (the actuator's lag).
fn loop_states(i: usize) -> (usize, [usize; 2], usize) {
    let base = NX + EXTRA * i;
    (
        base,
        [base + LAW_STATES, base + LAW_STATES + 1],
        base + LAW_STATES + 2,
    )
}

/// |y_i / r_i| of the closed loop `m` at `freq_hz`, by one complex solve.
pub fn reference_gain(m: &DMatrix<f64>, b: &[f64], output: usize, freq_hz: f64) -> f64 {
    reference_phasor(m, b, output, freq_hz).norm()
}

/// y_i / r_i of the closed loop `m` at `freq_hz`.
pub fn reference_phasor(
    m: &DMatrix<f64>,
    b: &[f64],
    output: usize,
    freq_hz: f64,
) -> num_complex::Complex64 {
    response(m, b, output, freq_hz)
}

/// Output `output` of x' = m x + b u at u = e^(j 2π f t): one complex solve
/// of (j 2π f - m) x = b (NaN if singular).
fn response(m: &DMatrix<f64>, b: &[f64], output: usize, freq_hz: f64) -> num_complex::Complex64 {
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
    a.lu()
        .solve(&rhs)
        .map_or(Complex64::new(f64::NAN, f64::NAN), |x| x[output])
}

/// The -3 dB bandwidth and the roll-off of wheelset 1's reference-to-offset
/// response (see [`LoopReport`]), by a log sweep from 1 mHz to 100 Hz and
/// bisection at the crossings.
pub fn bandwidth_of(m: &DMatrix<f64>, b: &[f64]) -> (Option<f64>, Option<f64>) {
    let r = Resolvent::new(m, b, wheelset_dof(0));
    let gain = |f: f64| r.at(f).norm();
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

/// The resonance peak of wheelset 1's reference-to-offset response: the
/// largest |y/r| relative to DC from 1 mHz to 100 Hz, in dB.
pub fn peak_db(m: &DMatrix<f64>, b: &[f64]) -> f64 {
    let r = Resolvent::new(m, b, wheelset_dof(0));
    let dc = r.at(1e-4).norm();
    let mut f = 1e-3;
    let mut peak = 0.0f64;
    while f < 100.0 {
        peak = peak.max(r.at(f).norm() / dc);
        f *= 1.02;
    }
    20.0 * peak.log10()
}

/// Gain, phase and delay margins of a broken loop with a pure loop delay
/// of `delay_s` on top (exactly, e^(-j 2π f τ)): the smallest gain margin
/// at any phase crossover, and the smallest phase margin and the extra
/// delay it leaves at any gain crossover (from 10 mHz to 500 Hz); `None`
/// where there is no such crossover.
pub fn margins(l: &BrokenLoop, delay_s: f64) -> (Option<f64>, Option<f64>, Option<f64>) {
    let ld = |f: f64| {
        l.at(f) * num_complex::Complex64::from_polar(1.0, -2.0 * std::f64::consts::PI * f * delay_s)
    };
    let (mut gm, mut pm, mut dm) = (None::<f64>, None::<f64>, None::<f64>);
    let mut f = 0.01;
    let mut prev = ld(f);
    while f < 500.0 {
        let next = f * 1.005;
        let now = ld(next);
        if (now.norm() >= 1.0) != (prev.norm() >= 1.0) {
            let p = 180.0 + now.arg().to_degrees();
            let p = if p > 180.0 { p - 360.0 } else { p };
            pm = Some(pm.map_or(p, |x| x.min(p)));
            let d = p / (360.0 * next) * 1e3;
            dm = Some(dm.map_or(d, |x| x.min(d)));
        }
        if now.im.signum() != prev.im.signum() && now.re < 0.0 {
            let g = -20.0 * now.norm().log10();
            gm = Some(gm.map_or(g, |x| x.min(g)));
        }
        prev = now;
        f = next;
    }
    (gm, pm, dm)
}

/// The closed loop about (`x`, `g`, `torque`) with `law`, and wheelset 1's
/// reference input column (its reference enters the law as `r`). With
/// `estimator` the curvature estimate's loop is closed (without it, the
/// estimator's states are left decoupled and the reference fixed). A
/// `delay_s` or `lag_s` of 0 leaves that element out of the loop.
pub fn closed_loop(
    vehicle: &Vehicle,
    point: (&State, &Geometry, &[f64; WHEELSETS]),
    law: &LinearLaw,
    delay_s: f64,
    lag_s: f64,
    estimator: Option<&Estimator>,
) -> (DMatrix<f64>, Vec<f64>) {
    let (a, b) = linearise_at(vehicle, point.0, point.1, point.2);
    let n = NX + EXTRA * WHEELSETS + BOGIES;
    let mut m = DMatrix::zeros(n, n);
    let mut bref = vec![0.0; n];
    m.view_mut((0, 0), (NX, NX)).copy_from(&a);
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
    // Each law's states, and its (virtual) torque as coefficients of the
    // state and of wheelset 1's reference.
    let rho = estimator.map_or(0.0, |e| e.reference_per_curvature_m2);
    let mut virt = vec![vec![0.0; n]; WHEELSETS];
    let mut own = vec![vec![0.0; n]; WHEELSETS];
    let mut virt_r = [0.0; WHEELSETS];
    for i in 0..WHEELSETS {
        let l = &law.wheelsets[i];
        let y = wheelset_dof(i);
        let (base, _, _) = loop_states(i);
        // The law's inputs as coefficients of the state: r = ρ κ̂ (with the
        // estimator), y the offset.
        let k = kappa(bogie_of(i));
        for r in 0..LAW_STATES {
            if law.held[i] && (r == HOLD_STATE || r == INTEGRAL_STATE) {
                continue;
            }
            for c in 0..LAW_STATES {
                m[(base + r, base + c)] = l.a[(r, c)];
            }
            m[(base + r, y)] += l.b_y[r];
            if estimator.is_some() {
                m[(base + r, k)] += l.b_c[r] * rho;
            }
            if i == 0 {
                bref[base + r] += l.b_r[r];
            }
        }
        if law.held[i] {
            // The integral stands; the ceiling integrates the steering
            // angle (the wheelset's yaw against its bogie frame's).
            m[(base + INTEGRAL_STATE, base + INTEGRAL_STATE)] = -1.0;
            let k = law.hold_rate_n_m_per_rad_s;
            m[(base + HOLD_STATE, y + 1)] = -k;
            m[(base + HOLD_STATE, bogie_dof(bogie_of(i)) + 1)] = k;
        }
        for c in 0..LAW_STATES {
            virt[i][base + c] = l.c[c];
            own[i][base + c] = l.c_own[c];
        }
        virt[i][y] += l.d_y;
        if estimator.is_some() {
            virt[i][k] += l.d_c * rho;
        }
        virt_r[i] = if i == 0 { l.d_r } else { 0.0 };
    }
    for i in 0..WHEELSETS {
        let (_, [w1, w2], t) = loop_states(i);
        // The actuator's demand: the mixed virtual torques and the curving
        // torque.
        let mut u = own[i].clone();
        let mut u_r = 0.0;
        if law.held[i] {
            // Held: the ceiling is the demand, whatever the loops ask.
            u = vec![0.0; n];
            u[loop_states(i).0 + HOLD_STATE] = 1.0;
        }
        for (j, v) in virt.iter().enumerate() {
            let f = if law.held[i] { 0.0 } else { law.mix[i][j] };
            if f != 0.0 {
                for (uc, vc) in u.iter_mut().zip(v) {
                    *uc += f * vc;
                }
                u_r += f * virt_r[j];
            }
        }
        if estimator.is_some() && !law.held[i] {
            u[kappa(bogie_of(i))] += law.wheelsets[i].u_per_curvature;
        }
        // The demand after the delay, u_d, as coefficients of the state:
        // a second-order Padé, (1 - sT/2 + s²T²/12) / (1 + sT/2 + s²T²/12)
        // = 1 - (12/T) s / (s² + (6/T) s + 12/T²), realised as
        // w1' = w2, w2' = u - (12/T²) w1 - (6/T) w2, u_d = u - (12/T) w2.
        // (A first-order one understates the phase a delay of a few ms
        // costs the 30-160 Hz modes a derivative term reaches.)
        let mut ud = u.clone();
        if delay_s > 0.0 {
            let tt = delay_s;
            for (c, uc) in u.iter().enumerate() {
                m[(w2, c)] += uc;
            }
            bref[w2] += u_r;
            m[(w1, w2)] += 1.0;
            m[(w2, w1)] -= 12.0 / (tt * tt);
            m[(w2, w2)] -= 6.0 / tt;
            ud[w2] -= 12.0 / tt;
        } else {
            m[(w1, w1)] = -1.0;
            m[(w2, w2)] = -1.0;
        }
        if lag_s > 0.0 {
            // The applied torque t follows u_d with the actuator's lag.
            for (c, udc) in ud.iter().enumerate() {
                m[(t, c)] += udc / lag;
            }
            bref[t] += u_r / lag;
            m[(t, t)] -= 1.0 / lag;
            for r in 0..NX {
                m[(r, t)] += b[(r, i)];
            }
        } else {
            // No lag: the plant gets u_d itself (a lag state of a few µs
            // would only make the matrix stiff); t is left decoupled.
            m[(t, t)] = -1.0;
            for r in 0..NX {
                for (c, udc) in ud.iter().enumerate() {
                    m[(r, c)] += b[(r, i)] * udc;
                }
                bref[r] += b[(r, i)] * u_r;
            }
        }
    }
    (m, bref)
}

/// A frequency where one wheelset's loop gain crosses 1, and the phase
/// margin there.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Crossover {
    /// `straight` or `curve`.
    pub point: String,
    /// The wheelset whose loop is broken (1..4), the others closed.
    pub wheelset: usize,
    /// Where |L| = 1.
    pub frequency_hz: f64,
    /// 180° + arg L there, without any loop delay.
    pub phase_margin_deg: f64,
}

impl Crossover {
    /// The margin left when a pure delay of `delay_s` is added to the loop.
    pub fn margin_with_delay_deg(&self, delay_s: f64) -> f64 {
        self.phase_margin_deg - 360.0 * self.frequency_hz * delay_s
    }
}

/// The loop of wheelset `i` broken at its plant input, from a closed loop
/// `m` built without delay ([`closed_loop`] with `delay_s` = 0, and with a
/// lag, whose state is where the loop is broken) and the
/// plant's input matrix `b`: returns L(j 2π f) = -(applied torque / injected
/// torque), the return ratio of the negative-feedback loop, the other three
/// loops closed.
pub struct BrokenLoop {
    resolvent: Resolvent,
}

impl BrokenLoop {
    /// Breaks wheelset `i`'s loop of `m`; `b` is the plant's input matrix.
    pub fn new(m: &DMatrix<f64>, b: &DMatrix<f64>, i: usize) -> Self {
        let (_, _, t) = loop_states(i);
        let mut m = m.clone();
        let mut input = vec![0.0; m.nrows()];
        for r in 0..NX {
            m[(r, t)] -= b[(r, i)];
            input[r] = b[(r, i)];
        }
        Self {
            resolvent: Resolvent::new(&m, &input, t),
        }
    }

    /// L(j 2π f).
    pub fn at(&self, freq_hz: f64) -> num_complex::Complex64 {
        -self.resolvent.at(freq_hz)
    }

    /// Every gain crossover from `lo` to `hi` Hz (log sweep, bisection).
    pub fn crossovers(&self, lo: f64, hi: f64) -> Vec<(f64, f64)> {
        let above = |f: f64| self.at(f).norm() >= 1.0;
        let mut out = Vec::new();
        let mut f = lo;
        let mut was = above(f);
        while f < hi {
            let next = f * 1.02;
            let now = above(next);
            if now != was {
                let (mut a, mut b) = (f, next);
                for _ in 0..40 {
                    let mid = (a * b).sqrt();
                    if above(mid) == was {
                        a = mid;
                    } else {
                        b = mid;
                    }
                }
                let fc = (a * b).sqrt();
                let pm = 180.0 + self.at(fc).arg().to_degrees();
                // arg is in (-180, 180]: the margin in (0, 360] folded to
                // (-180, 180].
                let pm = if pm > 180.0 { pm - 360.0 } else { pm };
                out.push((fc, pm));
            }
            was = now;
            f = next;
        }
        out
    }
}

/// `cfg`'s configured law, linearised at `speed_mps`.
fn configured_law(cfg: &Config, speed_mps: f64) -> LinearLaw {
    LinearLaw::of(cfg, cfg.controller.kind, speed_mps)
}

/// A named operating point: state, track geometry and yaw torques.
type OperatingPoint = (&'static str, State, Geometry, [f64; WHEELSETS]);

/// The operating points of `cfg`'s default-law run: straight track, and the
/// curving state `curve_s` into the run.
fn operating_points(cfg: &Config, curve_s: f64) -> (Vehicle, Vec<OperatingPoint>) {
    let mut run_cfg = cfg.clone();
    run_cfg.run.duration_s = curve_s;
    run_cfg.run.window_s = [0.0, curve_s];
    let curving = simrun::run(&run_cfg, Variant::Active);
    let (xc, gc, tc) = curving
        .final_point
        .expect("simrun::run records the final operating point");
    let vehicle = curving.vehicle;
    let straight_g = vehicle.straight_geometry();
    (
        vehicle,
        vec![
            ("straight", State::zeros(), straight_g, [0.0; WHEELSETS]),
            ("curve", xc, gc, tc),
        ],
    )
}

/// The loop crossovers of `cfg`'s control law (its `controller.kind`), on
/// straight track and in the curving state `curve_s` into the run, every
/// wheelset's loop broken in turn, without any loop delay (the actuator's
/// lag and the curvature estimate included).
pub fn crossovers(cfg: &Config, curve_s: f64) -> Vec<Crossover> {
    let (vehicle, points) = operating_points(cfg, curve_s);
    let law = configured_law(cfg, vehicle.speed_mps);
    let est = estimator_for(cfg);
    let mut out = Vec::new();
    for (name, x, g, t) in &points {
        let (m, _) = closed_loop(
            &vehicle,
            (x, g, t),
            &law,
            0.0,
            cfg.actuators.lag_s,
            est.as_ref(),
        );
        let (_, b) = linearise_at(&vehicle, x, g, t);
        for i in 0..WHEELSETS {
            for (f, pm) in BrokenLoop::new(&m, &b, i).crossovers(0.01, 500.0) {
                out.push(Crossover {
                    point: (*name).into(),
                    wheelset: i + 1,
                    frequency_hz: f,
                    phase_margin_deg: pm,
                });
            }
        }
    }
    out
}

/// The closed loop of `cfg`'s law at operating point `point` (`straight`
/// or `curve`, `curve_s` into the run) with a loop delay of `delay_s`
/// (Padé), and wheelset 1's reference input.
fn reference_loop(
    cfg: &Config,
    point: &str,
    curve_s: f64,
    delay_s: f64,
) -> (DMatrix<f64>, Vec<f64>) {
    let (vehicle, points) = operating_points(cfg, curve_s);
    let (_, x, g, t) = points
        .iter()
        .find(|p| p.0 == point)
        .unwrap_or(&points[points.len() - 1]);
    let law = configured_law(cfg, vehicle.speed_mps);
    closed_loop(
        &vehicle,
        (x, g, t),
        &law,
        delay_s,
        cfg.actuators.lag_s,
        estimator_for(cfg).as_ref(),
    )
}

/// y/r of wheelset 1 of `cfg`'s law at `point` (see [`reference_loop`]),
/// as complex numbers (magnitude and phase), at each of `freqs`; and the
/// -3 dB bandwidth and roll-off (see [`LoopReport`]).
pub fn reference_response(
    cfg: &Config,
    point: &str,
    curve_s: f64,
    delay_s: f64,
    freqs: &[f64],
) -> (Vec<num_complex::Complex64>, Option<f64>, Option<f64>) {
    let (m, b) = reference_loop(cfg, point, curve_s, delay_s);
    let resp = freqs
        .iter()
        .map(|&f| reference_phasor(&m, &b, wheelset_dof(0), f))
        .collect();
    let (bw, roll) = bandwidth_of(&m, &b);
    (resp, bw, roll)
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
        bandwidth_of(m, b)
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

/// Every control law of `cfg`, on straight track and in the curving state
/// the default (two-dof) controller holds `curve_s` seconds into the run.
pub fn analyse(cfg: &Config, curve_s: f64) -> Vec<LoopReport> {
    let mut run_cfg = cfg.clone();
    run_cfg.controller.kind = ControllerKind::TwoDof;
    let (vehicle, points) = operating_points(&run_cfg, curve_s);
    let (_, zero, straight_g, _) = &points[0];
    let (_, xc, gc, tc) = &points[1];
    let tick_s = cfg.run.tick_us as f64 * 1e-6;
    // One sample of computation, half a sample of zero-order hold.
    let delay_s = 1.5 * tick_s;
    let lag_s = cfg.actuators.lag_s;
    let est = estimator_for(cfg);
    let mut out = Vec::new();
    for kind in [
        ControllerKind::Paper,
        ControllerKind::Feedforward,
        ControllerKind::TwoDof,
    ] {
        let law = LinearLaw::of(cfg, kind, vehicle.speed_mps);
        let (m, b) = closed_loop(
            &vehicle,
            (zero, straight_g, &[0.0; 4]),
            &law,
            delay_s,
            lag_s,
            est.as_ref(),
        );
        out.push(report(kind.name(), "straight", &m, &b));
        let (m, b) = closed_loop(&vehicle, (xc, gc, tc), &law, delay_s, lag_s, est.as_ref());
        out.push(report(kind.name(), "curve", &m, &b));
    }
    out
}

/// How much loop delay and actuator lag a law's gains tolerate, under the
/// paper's own assumptions: the reference (and any feed-forward) from the
/// track map, so no estimator loop; each margin with the other effect
/// absent. Both operating points must stay stable; the margin is the
/// smaller of the two.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TimingMargins {
    /// `paper`, `feedforward` or `two-dof`.
    pub controller: String,
    /// Stable with neither delay nor lag, at both points.
    pub stable_ideal: bool,
    /// The delay margin: the pure loop delay (first-order Padé in every
    /// wheelset's loop, no actuator lag) at which the loop, stable without
    /// any, first loses stability; every shorter delay is stable. `None`
    /// when it is unstable without any (or stable up to the search's
    /// 50 ms). (A lightly damped loop can be stable again in a window
    /// further on; the margin is the first loss, as usual.)
    pub delay_margin_ms: Option<f64>,
    /// The same for a first-order actuator lag, with no delay.
    pub lag_margin_ms: Option<f64>,
    /// The point (`straight` or `curve`) that sets the delay margin.
    pub delay_margin_point: Option<String>,
    /// The point that sets the lag margin.
    pub lag_margin_point: Option<String>,
    /// Each operating point's own margins.
    pub points: Vec<PointMargins>,
}

/// The timing margins at one operating point.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PointMargins {
    /// `straight` or `curve`.
    pub point: String,
    /// See [`TimingMargins::delay_margin_ms`].
    pub delay_margin_ms: Option<f64>,
    /// See [`TimingMargins::lag_margin_ms`].
    pub lag_margin_ms: Option<f64>,
}

/// The first `x` in (0, `hi`] at which `stable(x)` fails, given that it
/// holds at 0 (`None` otherwise, or if it holds throughout): a scan in steps
/// of `hi` / 500, then bisection to 1e-3 of a step. Below the result every
/// scanned point is stable.
fn first_loss_of_stability(stable: impl Fn(f64) -> bool, hi: f64) -> Option<f64> {
    if !stable(0.0) {
        return None;
    }
    let step = hi / 500.0;
    let mut lo = 0.0;
    while lo + step <= hi {
        if !stable(lo + step) {
            let (mut a, mut b) = (lo, lo + step);
            while b - a > 1e-3 * step {
                let mid = 0.5 * (a + b);
                if stable(mid) {
                    a = mid;
                } else {
                    b = mid;
                }
            }
            return Some(a);
        }
        lo += step;
    }
    None
}

/// Whether the loop of `law` about point `p` is stable with a fixed
/// reference (from the track map: no estimator loop), a loop delay of
/// `delay_s` and an actuator lag of `lag_s`.
fn stable_with_map_reference(
    vehicle: &Vehicle,
    p: &OperatingPoint,
    law: &LinearLaw,
    delay_s: f64,
    lag_s: f64,
) -> bool {
    let (m, _) = closed_loop(vehicle, (&p.1, &p.2, &p.3), law, delay_s, lag_s, None);
    eigenvalues(&m).iter().all(|l| l.re < 0.0)
}

/// The timing margins (see [`TimingMargins`]) of law `kind` in `cfg`,
/// about straight track and the curving state the default law holds
/// `curve_s` into the run (the wheelsets at their reference: the point a
/// stable law of any kind holds).
pub fn timing_margins(cfg: &Config, kind: ControllerKind, curve_s: f64) -> TimingMargins {
    let mut run_cfg = cfg.clone();
    run_cfg.controller.kind = ControllerKind::TwoDof;
    let (vehicle, points) = operating_points(&run_cfg, curve_s);
    let law = LinearLaw::of(cfg, kind, vehicle.speed_mps);
    let stable_at = |p: &OperatingPoint, delay_s: f64, lag_s: f64| {
        stable_with_map_reference(&vehicle, p, &law, delay_s, lag_s)
    };
    let stable_ideal = points.iter().all(|p| stable_at(p, 0.0, 0.0));
    // The smaller margin of the two points, and which point it is; none
    // when the loop is unstable without delay and lag.
    let worst = |margin: &dyn Fn(&OperatingPoint) -> Option<f64>| {
        points
            .iter()
            .filter(|_| stable_ideal)
            .filter_map(|p| margin(p).map(|m| (m, p.0)))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map_or((None, None), |(m, name)| {
                (Some(m * 1e3), Some(name.to_string()))
            })
    };
    let delay = |p: &OperatingPoint| first_loss_of_stability(|d| stable_at(p, d, 0.0), 0.05);
    let lag = |p: &OperatingPoint| first_loss_of_stability(|l| stable_at(p, 0.0, l), 0.05);
    let (delay_margin_ms, delay_margin_point) = worst(&delay);
    let (lag_margin_ms, lag_margin_point) = worst(&lag);
    let points = points
        .iter()
        .map(|p| PointMargins {
            point: p.0.into(),
            delay_margin_ms: delay(p).filter(|_| stable_ideal).map(|x| x * 1e3),
            lag_margin_ms: lag(p).filter(|_| stable_ideal).map(|x| x * 1e3),
        })
        .collect();
    TimingMargins {
        controller: kind.name().into(),
        stable_ideal,
        delay_margin_ms,
        lag_margin_ms,
        delay_margin_point,
        lag_margin_point,
        points,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The O(n²) frequency response agrees with a full LU solve, on a
    /// badly scaled closed loop (the paper's gains, 1e7 next to 1) and on
    /// the default law's, from 1 mHz to 200 Hz.
    #[test]
    fn the_resolvent_agrees_with_a_direct_solve() {
        let cfg = Config::baseline();
        let v = Vehicle::new(&cfg.vehicle, &cfg.contact, Variant::Active, 75.0 / 3.6);
        let g = v.straight_geometry();
        for law in [
            LinearLaw::pid(&cfg.controller.paper),
            LinearLaw::of(&cfg, ControllerKind::TwoDof, v.speed_mps),
        ] {
            let (m, b) = closed_loop(
                &v,
                (&State::zeros(), &g, &[0.0; 4]),
                &law,
                1.5e-3,
                2e-3,
                None,
            );
            let r = Resolvent::new(&m, &b, wheelset_dof(0));
            let mut f = 1e-3;
            while f < 200.0 {
                let (fast, lu) = (r.at(f), response(&m, &b, wheelset_dof(0), f));
                assert!(
                    (fast - lu).norm() <= 1e-7 * lu.norm() + 1e-12,
                    "{f} Hz: {fast} vs {lu}"
                );
                f *= 1.7;
            }
        }
    }

    /// The margins mean what they say: a loop delay that uses up the
    /// worst crossover's phase margin (τ = PM / (360 f)) is where the
    /// closed loop, with that delay (Padé) in every wheelset's loop, turns
    /// unstable: stable at 0.7 τ, unstable at 1.4 τ.
    #[test]
    fn the_delay_that_uses_up_the_phase_margin_destabilises_the_loop() {
        let mut cfg = Config::baseline();
        cfg.controller.kind = ControllerKind::Feedforward;
        cfg.controller.curvature_source = controller::CurvatureSource::Gyro;
        let c = crossovers(&cfg, 20.0);
        let worst = c
            .iter()
            .filter(|x| x.point == "straight")
            .min_by(|a, b| a.phase_margin_deg.total_cmp(&b.phase_margin_deg))
            .unwrap();
        assert!(
            (2.0..3.5).contains(&worst.frequency_hz) && worst.phase_margin_deg > 30.0,
            "{worst:?}"
        );
        let tau = worst.phase_margin_deg / (360.0 * worst.frequency_hz);
        let v = Vehicle::new(
            &cfg.vehicle,
            &cfg.contact,
            Variant::Active,
            cfg.run.speed_kmh / 3.6,
        );
        let est = Estimator::of(&cfg);
        let law = LinearLaw::of(&cfg, ControllerKind::Feedforward, v.speed_mps);
        let stable = |delay: f64| {
            let (m, _) = closed_loop(
                &v,
                (&State::zeros(), &v.straight_geometry(), &[0.0; 4]),
                &law,
                delay,
                cfg.actuators.lag_s,
                Some(&est),
            );
            eigenvalues(&m).iter().all(|l| l.re < 0.0)
        };
        assert!(stable(0.7 * tau), "τ = {tau}");
        assert!(!stable(1.4 * tau), "τ = {tau}");
    }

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
        let (m, _) = closed_loop(
            &v,
            (&State::zeros(), &g, &[0.0; 4]),
            &LinearLaw::pid(&zero_gains),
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
    fn the_feedforward_law_is_stable_on_straight_track_and_in_the_curve() {
        let r = analyse(&Config::baseline(), 20.0);
        for x in r.iter().filter(|x| x.controller == "feedforward") {
            assert!(x.stable, "{x:?}");
            // The crossings bracket a real dip and a real roll-off.
            let (bw, roll) = (x.bandwidth_hz.unwrap(), x.rolloff_hz.unwrap());
            assert!(bw < roll, "{x:?}");
        }
    }

    /// The default law at the design point (75 km/h, straight and in the
    /// R 300 m curve): stable, and the offset follows its reference to
    /// -3 dB beyond the paper's 3 Hz.
    #[test]
    fn the_default_law_has_the_3_hz_servo_bandwidth() {
        let r = analyse(&Config::baseline(), 20.0);
        for x in r.iter().filter(|x| x.controller == "two-dof") {
            assert!(x.stable, "{x:?}");
            assert!(x.bandwidth_hz.unwrap() >= 3.0, "{x:?}");
        }
    }

    /// With one bogie withdrawn (its actuators passive), the other's loops
    /// stay stable and keep the 3 Hz bandwidth, at the design point on
    /// straight track and at 20 and 90 km/h.
    #[test]
    fn with_one_bogie_passive_the_other_stays_stable_and_steering() {
        let cfg = Config::baseline();
        for kmh in [20.0, 75.0, 90.0] {
            let v = Vehicle::new(&cfg.vehicle, &cfg.contact, Variant::Active, kmh / 3.6);
            let mut law = LinearLaw::of(&cfg, ControllerKind::TwoDof, v.speed_mps);
            for w in 2..4 {
                law.wheelsets[w] = WheelsetLaw::zeros();
                law.mix[w] = [0.0; WHEELSETS];
            }
            let (m, b) = closed_loop(
                &v,
                (&State::zeros(), &v.straight_geometry(), &[0.0; 4]),
                &law,
                1.5e-3,
                2e-3,
                None,
            );
            assert!(eigenvalues(&m).iter().all(|l| l.re < 0.0), "{kmh} km/h");
            let bw = bandwidth_of(&m, &b).0.unwrap();
            assert!(bw >= 3.0, "{kmh} km/h: {bw}");
        }
    }

    #[test]
    fn reference_gain_is_one_at_low_frequency_with_integral_action() {
        // The integral drives the offset to the reference: |y/r| -> 1.
        let cfg = Config::baseline();
        let v = Vehicle::new(&cfg.vehicle, &cfg.contact, Variant::Active, 75.0 / 3.6);
        let g = v.straight_geometry();
        for kind in [ControllerKind::Feedforward, ControllerKind::TwoDof] {
            let law = LinearLaw::of(&cfg, kind, v.speed_mps);
            let (m, b) = closed_loop(
                &v,
                (&State::zeros(), &g, &[0.0; 4]),
                &law,
                0.0015,
                0.002,
                None,
            );
            let k = reference_gain(&m, &b, wheelset_dof(0), 0.001);
            assert!((k - 1.0).abs() < 0.01, "{kind:?}: {k}");
            // And it rolls off well above the bandwidth.
            let hf = reference_gain(&m, &b, wheelset_dof(0), 50.0);
            assert!(hf < 0.3, "{kind:?}: {hf}");
        }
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
        let mut cfg = Config::baseline();
        cfg.controller.curvature_source = controller::CurvatureSource::Gyro;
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

    /// The paper's PID under its own assumptions (reference from the track
    /// map, no delay, no lag) is stable, and its margins are real: just
    /// inside each margin the loop is stable, just outside it is not.
    #[test]
    fn the_paper_gains_have_a_delay_and_a_lag_margin_that_mean_what_they_say() {
        let cfg = Config::baseline();
        let m = timing_margins(&cfg, ControllerKind::Paper, 20.0);
        assert!(m.stable_ideal, "{m:?}");
        let (d, l) = (m.delay_margin_ms.unwrap(), m.lag_margin_ms.unwrap());
        assert!(d > 0.0 && d < 50.0 && l > 0.0 && l < 50.0, "{m:?}");
        let mut run_cfg = cfg.clone();
        run_cfg.controller.kind = ControllerKind::TwoDof;
        let (vehicle, points) = operating_points(&run_cfg, 20.0);
        let law = LinearLaw::pid(&cfg.controller.paper);
        let stable = |delay: f64, lag: f64| {
            points
                .iter()
                .all(|p| stable_with_map_reference(&vehicle, p, &law, delay, lag))
        };
        assert!(stable(0.95 * d * 1e-3, 0.0) && !stable(1.05 * d * 1e-3, 0.0));
        assert!(stable(0.0, 0.95 * l * 1e-3) && !stable(0.0, 1.05 * l * 1e-3));
    }
}
