//! Linear stability of the passive vehicle on straight track.
//!
//! The model is linearised numerically about the centred state on straight,
//! level track (where the creep law is linear and the flange spring is not
//! engaged), so the analysis and the time simulation share one set of
//! equations. The critical (hunting) speed is the lowest speed at which an
//! eigenvalue crosses into the right half-plane.

use crate::model::{Geometry, State, Vehicle, DOF_NAMES, NQ, NX};
use crate::sim::Integrator;
use nalgebra::{DMatrix, DVector};
use num_complex::Complex64;
use rt_core::msg::WHEELSETS;

/// One eigenvalue of the linearised vehicle, with what moves most in it.
#[derive(Debug, Clone, PartialEq)]
pub struct Mode {
    /// The eigenvalue (1/s).
    pub eigenvalue: Complex64,
    /// Damped natural frequency |Im λ| / 2π.
    pub frequency_hz: f64,
    /// Damping ratio -Re λ / |λ| (negative: unstable).
    pub damping_ratio: f64,
    /// The degree of freedom with the largest share of the mode's kinetic
    /// energy.
    pub dominant_dof: &'static str,
    /// That share, 0..1.
    pub participation: f64,
}

/// The Jacobian of the equations of motion at the centred state on straight
/// track, by central differences.
pub fn linearise(vehicle: &Vehicle) -> DMatrix<f64> {
    linearise_at(
        vehicle,
        &State::zeros(),
        &vehicle.straight_geometry(),
        &[0.0; WHEELSETS],
    )
    .0
}

/// The Jacobians (A, B) of the equations of motion about any operating
/// point: state `x`, track geometry `g` and wheelset yaw torques `torque`,
/// by central differences. B has one column per wheelset torque (N m).
///
/// About a curving state the creep law is no longer at its linear origin:
/// the saturated tangent stiffness changes the modes, which is what a
/// closed-loop analysis in the curve must see.
pub fn linearise_at(
    vehicle: &Vehicle,
    x: &State,
    g: &Geometry,
    torque: &[f64; WHEELSETS],
) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut a = DMatrix::zeros(NX, NX);
    for k in 0..NX {
        // Steps of 1 µm / 1 µrad (and per second) keep the SHE term's
        // curvature (O(β)) and rounding both far below the result.
        let h = 1e-6;
        let (mut xp, mut xm) = (*x, *x);
        xp[k] += h;
        xm[k] -= h;
        let col =
            (vehicle.derivatives(&xp, g, torque) - vehicle.derivatives(&xm, g, torque)) / (2.0 * h);
        for r in 0..NX {
            a[(r, k)] = col[r];
        }
    }
    let mut b = DMatrix::zeros(NX, WHEELSETS);
    for i in 0..WHEELSETS {
        let (mut tp, mut tm) = (*torque, *torque);
        tp[i] += 1.0;
        tm[i] -= 1.0;
        let col = (vehicle.derivatives(x, g, &tp) - vehicle.derivatives(x, g, &tm)) / 2.0;
        for r in 0..NX {
            b[(r, i)] = col[r];
        }
    }
    (a, b)
}

/// The eigenvalues of `a`, by a real Schur decomposition with a bounded
/// number of QR iterations (nalgebra's default is unbounded, which can hang
/// on a badly scaled matrix). A decomposition that does not converge gives
/// NaN eigenvalues, which every caller treats as unstable.
pub fn eigenvalues(a: &DMatrix<f64>) -> Vec<Complex64> {
    match balance(a).try_schur(1e-14, 100_000) {
        Some(schur) => schur.complex_eigenvalues().iter().copied().collect(),
        None => vec![Complex64::new(f64::NAN, f64::NAN); a.nrows()],
    }
}

/// Parlett-Reinsch balancing: a diagonal similarity D⁻¹ A D, with powers
/// of two so it is exact, that makes each row and its column about equally
/// large. The eigenvalues are unchanged; their computed accuracy is not:
/// a closed loop whose gains are 1e10 next to plant terms of 1 loses every
/// digit of its slow modes without it.
pub fn balance(a: &DMatrix<f64>) -> DMatrix<f64> {
    balance_with_scaling(a).0
}

/// [`balance`], with the diagonal of D: the balanced matrix is D⁻¹ A D, so
/// a state x of A is D x̃ of the balanced one.
pub fn balance_with_scaling(a: &DMatrix<f64>) -> (DMatrix<f64>, Vec<f64>) {
    let n = a.nrows();
    let mut m = a.clone();
    let mut d = vec![1.0; n];
    let radix = 2.0_f64;
    for _ in 0..100 {
        let mut converged = true;
        for i in 0..n {
            let (mut c, mut r) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    c += m[(j, i)].abs();
                    r += m[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let (mut f, s) = (1.0, c + r);
            let (mut cc, mut rr) = (c, r);
            while cc < rr / radix {
                cc *= radix;
                rr /= radix;
                f *= radix;
            }
            while cc >= rr * radix {
                cc /= radix;
                rr *= radix;
                f /= radix;
            }
            if (cc + rr) < 0.95 * s {
                converged = false;
                d[i] *= f;
                for j in 0..n {
                    m[(i, j)] /= f;
                }
                for j in 0..n {
                    m[(j, i)] *= f;
                }
            }
        }
        if converged {
            break;
        }
    }
    (m, d)
}

/// Every mode of the linearised vehicle: oscillatory ones once (Im λ > 0),
/// real ones as they are; sorted by frequency, then by decay.
pub fn modes(vehicle: &Vehicle) -> Vec<Mode> {
    let a = linearise(vehicle);
    let eig = eigenvalues(&a);
    let ac: DMatrix<Complex64> = a.map(|v| Complex64::new(v, 0.0));
    let mut out: Vec<Mode> = eig
        .iter()
        .filter(|l| l.im >= -1e-9)
        .map(|&l| mode_of(&ac, l, vehicle))
        .collect();
    out.sort_by(|x, y| {
        x.frequency_hz
            .total_cmp(&y.frequency_hz)
            .then(x.eigenvalue.re.total_cmp(&y.eigenvalue.re))
    });
    out
}

/// Inverse iteration for the eigenvector of `l`, then the kinetic-energy
/// share m_k |v_k|² of each degree of freedom.
fn dominant(a: &DMatrix<Complex64>, l: Complex64, vehicle: &Vehicle) -> (&'static str, f64) {
    let shift = l + Complex64::new(1e-7 * (1.0 + l.norm()), 1e-7 * (1.0 + l.norm()));
    let m = a - DMatrix::<Complex64>::identity(NX, NX) * shift;
    let lu = m.lu();
    let mut v = nalgebra::DVector::<Complex64>::from_element(NX, Complex64::new(1.0, 0.3));
    for _ in 0..3 {
        match lu.solve(&v) {
            Some(next) => {
                let n = next.norm();
                if !(n.is_finite() && n > 0.0) {
                    break;
                }
                v = next / Complex64::new(n, 0.0);
            }
            None => break,
        }
    }
    let energy: Vec<f64> = (0..NQ)
        .map(|k| vehicle.inertia[k] * v[k].norm_sqr())
        .collect();
    let total: f64 = energy.iter().sum();
    let (k, e) = energy
        .iter()
        .enumerate()
        .max_by(|x, y| x.1.total_cmp(y.1))
        .expect("14 degrees of freedom");
    (DOF_NAMES[k], if total > 0.0 { e / total } else { 0.0 })
}

/// The largest real part of any eigenvalue at `speed_mps`.
pub fn max_real_part(vehicle: &Vehicle, speed_mps: f64) -> f64 {
    eigenvalues(&linearise(&vehicle.at_speed(speed_mps)))
        .iter()
        .map(|l| if l.re.is_nan() { f64::INFINITY } else { l.re })
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The step's margin: a step is taken as integrable when every decaying
/// mode still decays at [`STEP_MARGIN`] times the step. 1.39 is the margin
/// the creep check always had (|λh| at most 2.0 with RK4, against its
/// 2.785 on the real axis); with Heun's method it leaves |λh| at most 1.44
/// there (against 2).
pub const STEP_MARGIN: f64 = 1.39;

/// The decaying eigenvalues of the linearised vehicle (on straight track
/// at its speed: no flange, no end stop, whose springs are checked on their
/// own). A mode that grows in the model itself (hunting above the critical
/// speed) is the physics, not the step's, and is left out, as is any
/// eigenvalue the decomposition could not give.
pub fn decaying_eigenvalues(vehicle: &Vehicle) -> Vec<Complex64> {
    eigenvalues(&linearise(vehicle))
        .into_iter()
        .filter(|l| l.re.is_finite() && l.im.is_finite() && l.re < 0.0)
        .collect()
}

/// Whether `integrator` at step `step_s` lets the mode of eigenvalue `l`
/// decay as it does, with [`STEP_MARGIN`] on the step.
pub fn step_integrates(integrator: Integrator, l: Complex64, step_s: f64) -> bool {
    integrator.amplification(l * (STEP_MARGIN * step_s)) <= 1.0
}

/// Whether `integrator` at step `step_s` integrates a mass `mass` on a
/// spring `stiffness` and a damper `damping` (the roots of m s² + c s + k):
/// for a contact's spring, which the linearisation on straight track does
/// not see. Each root must decay with [`STEP_MARGIN`] on the step, and at
/// the step itself at least at [`KEPT_DAMPING`] of its own rate: Heun's
/// method feeds a lightly damped oscillation (|R(iy)|² = 1 + y⁴/4), and a
/// stiff contact spring's mode kept stable by its damper alone would ring
/// far longer in the steps than in the vehicle. (RK4 takes damping away
/// there, never adds it.)
pub fn oscillator_integrates(
    integrator: Integrator,
    mass: f64,
    damping: f64,
    stiffness: f64,
    step_s: f64,
) -> bool {
    let disc = Complex64::new(damping * damping - 4.0 * mass * stiffness, 0.0).sqrt();
    [(-damping + disc), (-damping - disc)].iter().all(|&r| {
        let l = r / (2.0 * mass);
        step_integrates(integrator, l, step_s)
            && integrator.amplification(l * step_s).ln() <= KEPT_DAMPING * l.re * step_s
    })
}

/// The share of a contact mode's own decay rate that its steps must keep
/// ([`oscillator_integrates`]).
pub const KEPT_DAMPING: f64 = 0.9;

/// The largest `x` in [0, `hi`] for which `ok(x)` holds, where `ok` holds
/// from 0 up to a boundary (by bisection, to 1e-6 of `hi`).
pub fn largest_that_holds(hi: f64, ok: impl Fn(f64) -> bool) -> f64 {
    let (mut a, mut b) = (0.0, hi);
    while b - a > 1e-6 * hi {
        let mid = 0.5 * (a + b);
        if ok(mid) {
            a = mid;
        } else {
            b = mid;
        }
    }
    a
}

/// The mode of eigenvalue `l` as [`modes`] describes it (its frequency,
/// damping and dominant motion).
pub fn describe(vehicle: &Vehicle, l: Complex64) -> Mode {
    mode_of(
        &linearise(vehicle).map(|v| Complex64::new(v, 0.0)),
        l,
        vehicle,
    )
}

/// The mode of eigenvalue `l` of `a` (the linearised `vehicle`).
fn mode_of(a: &DMatrix<Complex64>, l: Complex64, vehicle: &Vehicle) -> Mode {
    let (dominant_dof, participation) = dominant(a, l, vehicle);
    Mode {
        eigenvalue: l,
        frequency_hz: l.im.abs() / (2.0 * std::f64::consts::PI),
        damping_ratio: -l.re / l.norm(),
        dominant_dof,
        participation,
    }
}

/// The lowest speed in (`min_mps`, `max_mps`] at which the linear vehicle is
/// unstable, found by a scan in `step_mps` steps and bisection to 0.01 m/s;
/// `None` when it is stable up to `max_mps`.
pub fn critical_speed(vehicle: &Vehicle, min_mps: f64, max_mps: f64, step_mps: f64) -> Option<f64> {
    let unstable = |v: f64| max_real_part(vehicle, v) > 1e-9;
    let mut lo = min_mps;
    if unstable(lo) {
        return Some(lo);
    }
    while lo < max_mps {
        let hi = (lo + step_mps).min(max_mps);
        if unstable(hi) {
            let (mut a, mut b) = (lo, hi);
            while b - a > 0.01 {
                let mid = 0.5 * (a + b);
                if unstable(mid) {
                    b = mid;
                } else {
                    a = mid;
                }
            }
            return Some(b);
        }
        lo = hi;
    }
    None
}

/// The frequency response of one output of x' = m x + b u, at many
/// frequencies: one balancing and Hessenberg reduction (O(n³)), then O(n²)
/// per frequency instead of a full LU each.
pub struct Resolvent {
    h: DMatrix<f64>,
    rhs: DVector<f64>,
    row: DVector<f64>,
}

impl Resolvent {
    /// Output `output` of x' = m x + b u.
    pub fn new(m: &DMatrix<f64>, b: &[f64], output: usize) -> Self {
        // m = D m̃ D⁻¹ and m̃ = Q H Qᵀ: x = D Q (jω - H)⁻¹ Qᵀ D⁻¹ b.
        let (mb, d) = balance_with_scaling(m);
        let (q, h) = mb.hessenberg().unpack();
        let n = m.nrows();
        let db = DVector::from_fn(n, |r, _| b[r] / d[r]);
        Self {
            rhs: q.transpose() * db,
            row: q.row(output).transpose() * d[output],
            h,
        }
    }

    /// The response at `freq_hz` (NaN if jω is an eigenvalue).
    pub fn at(&self, freq_hz: f64) -> Complex64 {
        let n = self.h.nrows();
        let jw = Complex64::new(0.0, std::f64::consts::TAU * freq_hz);
        // (jω - H) x = rhs, H upper Hessenberg: Gaussian elimination with
        // pivoting between neighbouring rows keeps the form.
        let mut a: Vec<Complex64> = (0..n * n)
            .map(|k| {
                let (r, c) = (k / n, k % n);
                let v = Complex64::new(-self.h[(r, c)], 0.0);
                if r == c {
                    v + jw
                } else {
                    v
                }
            })
            .collect();
        let mut x: Vec<Complex64> = self.rhs.iter().map(|&v| Complex64::new(v, 0.0)).collect();
        for k in 0..n.saturating_sub(1) {
            if a[(k + 1) * n + k].norm() > a[k * n + k].norm() {
                for j in k..n {
                    a.swap(k * n + j, (k + 1) * n + j);
                }
                x.swap(k, k + 1);
            }
            let pivot = a[k * n + k];
            if pivot.norm() == 0.0 {
                return Complex64::new(f64::NAN, f64::NAN);
            }
            let l = a[(k + 1) * n + k] / pivot;
            if l.norm() != 0.0 {
                for j in k..n {
                    let v = a[k * n + j];
                    a[(k + 1) * n + j] -= l * v;
                }
                let v = x[k];
                x[k + 1] -= l * v;
            }
        }
        for i in (0..n).rev() {
            let mut s = x[i];
            for j in i + 1..n {
                s -= a[i * n + j] * x[j];
            }
            let pivot = a[i * n + i];
            if pivot.norm() == 0.0 {
                return Complex64::new(f64::NAN, f64::NAN);
            }
            x[i] = s / pivot;
        }
        self.row.iter().zip(&x).map(|(&r, &xi)| xi * r).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::{ContactParams, Variant, VehicleParams};

    fn vehicle(variant: Variant, kmh: f64) -> Vehicle {
        Vehicle::new(
            &VehicleParams::default(),
            &ContactParams::default(),
            variant,
            kmh / 3.6,
        )
    }

    #[test]
    fn a_free_wheelset_hunts_at_the_klingel_frequency() {
        // Independent check: a wheelset whose suspension is almost nothing
        // oscillates kinematically at ω = V sqrt(λ / (b0 r0)) (Klingel).
        let mut params = VehicleParams::default();
        params.primary.lateral_stiffness_n_per_m = 1e3;
        params.primary.longitudinal_stiffness_n_per_m = 1e3;
        let v = Vehicle::new(&params, &ContactParams::default(), Variant::Active, 10.0);
        let klingel = 10.0 * (0.2_f64 / (0.75 * 0.43)).sqrt() / (2.0 * std::f64::consts::PI);
        let found = modes(&v)
            .into_iter()
            .filter(|m| m.dominant_dof.starts_with("wheelset"))
            .any(|m| (m.frequency_hz - klingel).abs() / klingel < 0.05);
        assert!(found, "no wheelset mode near {klingel} Hz");
    }

    #[test]
    fn rk4_holds_an_undamped_stiff_spring_and_heuns_method_none() {
        // A yaw spring of 1e9 N m/rad on a 965 kg m² wheelset: ωh = 1.0 at
        // 1 ms. RK4 integrates it undamped (its stable interval on the
        // imaginary axis is 2√2, 2.03 on 1.39 times the step); Heun's
        // method grows any undamped mode, and holds a damped one.
        let (inertia, h) = (965.0, 1e-3);
        assert!(oscillator_integrates(Integrator::Rk4, inertia, 0.0, 1e9, h));
        assert!(!oscillator_integrates(
            Integrator::Rk4,
            inertia,
            0.0,
            5e9,
            h
        ));
        assert!(!oscillator_integrates(
            Integrator::Heun,
            inertia,
            0.0,
            1e3,
            h
        ));
        // The flange's spring and damper on a 1400 kg wheelset.
        assert!(oscillator_integrates(
            Integrator::Heun,
            1400.0,
            1e4,
            30e6,
            h
        ));
    }

    #[test]
    fn the_baseline_vehicle_is_stable_at_line_speed_and_hunts_above_its_critical_speed() {
        for variant in [Variant::Conventional, Variant::Active] {
            let v = vehicle(variant, 80.0);
            assert!(
                max_real_part(&v, 80.0 / 3.6) < 0.0,
                "{variant:?} unstable at 80 km/h"
            );
            let vc = critical_speed(&v, 5.0, 200.0, 5.0).expect("a critical speed below 720 km/h");
            assert!(vc * 3.6 > 140.0, "{variant:?}: {} km/h", vc * 3.6);
            assert!(max_real_part(&v, vc * 0.98) <= 1e-9);
            assert!(max_real_part(&v, vc * 1.02) > 0.0);
        }
    }

    #[test]
    fn input_matrix_puts_torque_on_the_wheelset_and_its_bogie_only() {
        use crate::model::{bogie_dof, wheelset_dof};
        let v = vehicle(Variant::Active, 75.0);
        let (_, b) = linearise_at(&v, &State::zeros(), &v.straight_geometry(), &[0.0; 4]);
        for i in 0..4 {
            for r in 0..NX {
                let expect = if r == NQ + wheelset_dof(i) + 1 {
                    1.0 / v.inertia[wheelset_dof(i) + 1]
                } else if r == NQ + bogie_dof(i / 2) + 1 {
                    -1.0 / v.inertia[bogie_dof(i / 2) + 1]
                } else {
                    0.0
                };
                assert!((b[(r, i)] - expect).abs() < 1e-12, "row {r} col {i}");
            }
        }
    }

    #[test]
    fn balancing_keeps_the_eigenvalues_of_a_badly_scaled_matrix() {
        // A similarity with factors 1e-6 .. 1e6 of a matrix with known
        // eigenvalues -1, -2, -3 ± 4j.
        let base = DMatrix::from_row_slice(
            4,
            4,
            &[
                -1.0, 1.0, 0.0, 0.0, //
                0.0, -2.0, 1.0, 0.0, //
                0.0, 0.0, -3.0, 4.0, //
                0.0, 0.0, -4.0, -3.0,
            ],
        );
        let d = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1e-6, 1.0, 1e3, 1e6]));
        let di = DMatrix::from_diagonal(&nalgebra::DVector::from_vec(vec![1e6, 1.0, 1e-3, 1e-6]));
        let scaled = &di * &base * &d;
        let mut ev = eigenvalues(&scaled);
        ev.sort_by(|a, b| a.re.total_cmp(&b.re).then(a.im.total_cmp(&b.im)));
        let expect = [(-3.0, -4.0), (-3.0, 4.0), (-2.0, 0.0), (-1.0, 0.0)];
        for (l, (re, im)) in ev.iter().zip(expect) {
            assert!((l.re - re).abs() < 1e-9 && (l.im - im).abs() < 1e-9, "{l}");
        }
    }

    #[test]
    fn lower_conicity_raises_the_critical_speed() {
        let conv = critical_speed(&vehicle(Variant::Conventional, 80.0), 5.0, 200.0, 5.0).unwrap();
        let act = critical_speed(&vehicle(Variant::Active, 80.0), 5.0, 200.0, 5.0).unwrap();
        assert!(conv > act, "conventional {conv} m/s, active {act} m/s");
    }
}
