//! The controller's plant model, identified from the vehicle model: what a
//! control engineer does once, offline, for a vehicle and its wheels.
//!
//! At each of [`MODEL_SPEEDS`] speeds from 10 to 120 km/h the vehicle is
//! linearised on straight track (`plant::stability::linearise_at`), and the
//! frequency response of a leading and of a trailing wheelset's offset to
//! its own torque (the other actuators passive) is fitted, in log magnitude from 0.1 to 6 Hz, by the
//! model of [`controller::model`]: DC gain exactly, then ωn, ζ and z by a
//! shrinking grid search.

use crate::config::Config;
use controller::{ModelPoint, SteeringModel, MODEL_SPEEDS};
use nalgebra::DMatrix;
use num_complex::Complex64;
use plant::model::{wheelset_dof, State};
use plant::stability::{linearise_at, Resolvent};
use plant::{Variant, Vehicle};
use rt_core::msg::WHEELSETS;

/// The speeds the model is tabulated at, km/h.
pub fn model_speeds_kmh() -> [f64; MODEL_SPEEDS] {
    std::array::from_fn(|k| 10.0 * (k as f64 + 1.0))
}

/// The fitted frequencies, Hz: 30 points, log-spaced from 0.1 to 6 Hz.
fn fit_frequencies() -> Vec<f64> {
    (0..30).map(|k| 0.1 * 60f64.powf(k as f64 / 29.0)).collect()
}

/// The largest zero the fit may place: beyond it, the zero is outside
/// the band the model describes anyway.
const MAX_ZERO_RAD_S: f64 = 2.0 * std::f64::consts::PI * 50.0;

/// Output `out` of x' = a x + b u (input column `input` of `b`), as a
/// frequency response.
fn resolvent(a: &DMatrix<f64>, b: &DMatrix<f64>, input: usize, out: usize) -> Resolvent {
    let col: Vec<f64> = (0..a.nrows()).map(|r| b[(r, input)]).collect();
    Resolvent::new(a, &col, out)
}

/// |P(j2πf)| / G0 of the model at `p`.
pub fn model_magnitude(p: &ModelPoint, f: f64) -> f64 {
    let w = std::f64::consts::TAU * f;
    let wn = p.natural_rad_s;
    (Complex64::new(1.0, w / p.zero_rad_s)
        / Complex64::new(1.0 - w * w / (wn * wn), 2.0 * p.damping * w / wn))
    .norm()
}

/// The bogie's static decoupler D = G(0)⁻¹ diag G(0) (see
/// [`SteeringModel`]), from front bogie's 2 × 2 DC gain of the linearised
/// `vehicle`; the identity if G(0) is singular.
pub fn decoupler(vehicle: &Vehicle) -> [[f64; 2]; 2] {
    let (a, b) = linearise_at(
        vehicle,
        &State::zeros(),
        &vehicle.straight_geometry(),
        &[0.0; WHEELSETS],
    );
    let g = |r: usize, c: usize| resolvent(&a, &b, c, wheelset_dof(r)).at(1e-5).re;
    let (g11, g12, g21, g22) = (g(0, 0), g(0, 1), g(1, 0), g(1, 1));
    let det = g11 * g22 - g12 * g21;
    let singular = det.is_nan() || det.abs() <= 1e-12 * (g11 * g22).abs();
    if singular {
        return [[1.0, 0.0], [0.0, 1.0]];
    }
    // G⁻¹ = [g22 -g12; -g21 g11] / det, times diag(g11, g22).
    [
        [g22 * g11 / det, -g12 * g22 / det],
        [-g21 * g11 / det, g11 * g22 / det],
    ]
}

/// The fitted model of wheelset `w`'s response to a virtual torque
/// through the mix `d` (D's column w: the torques on its bogie's two
/// wheelsets per unit), of the linearised `vehicle` (straight track, the
/// other bogie passive). With the identity, its response to its own torque.
pub fn fit_wheelset(vehicle: &Vehicle, w: usize, d: &[[f64; 2]; 2]) -> ModelPoint {
    let (fs, target, g0) = fit_target(vehicle, w, d);
    search(&fs, &target, g0, SearchGrid::cost)
}

/// What [`fit_wheelset`] fits: the frequencies, the linearised vehicle's
/// log magnitude there relative to its DC gain, and the DC gain.
fn fit_target(vehicle: &Vehicle, w: usize, d: &[[f64; 2]; 2]) -> (Vec<f64>, Vec<f64>, f64) {
    let (a, b) = linearise_at(
        vehicle,
        &State::zeros(),
        &vehicle.straight_geometry(),
        &[0.0; WHEELSETS],
    );
    let out = wheelset_dof(w);
    // The input column of the virtual torque: D's column for w.
    let first = w - w % 2;
    let col = nalgebra::DMatrix::from_fn(a.nrows(), 1, |r, _| {
        d[0][w % 2] * b[(r, first)] + d[1][w % 2] * b[(r, first + 1)]
    });
    let r = resolvent(&a, &col, 0, out);
    let g0 = r.at(1e-4).re;
    let fs = fit_frequencies();
    let target: Vec<f64> = fs
        .iter()
        .map(|&f| (r.at(f).norm() / g0.abs()).ln())
        .collect();
    (fs, target, g0)
}

/// The fit's shrinking grid search for the model point of DC gain `g0`
/// whose log magnitude at `fs` is nearest `target`, by `cost` (a grid
/// point's squared error).
fn search(
    fs: &[f64],
    target: &[f64],
    g0: f64,
    cost: impl Fn(&SearchGrid, usize, usize, usize, &[f64]) -> f64,
) -> ModelPoint {
    let tau = std::f64::consts::TAU;
    // Search in ln ωn, ζ and ln z; each round shrinks the box around the
    // best point to a quarter of its width.
    let (mut wn_lo, mut wn_hi) = ((tau * 0.1f64).ln(), (tau * 10.0f64).ln());
    let (mut ze_lo, mut ze_hi) = (0.02f64, 1.5f64);
    let (mut z_lo, mut z_hi) = (1.0f64.ln(), MAX_ZERO_RAD_S.ln());
    let mut best = (f64::INFINITY, ModelPoint::default());
    for _ in 0..5 {
        let at = |lo: f64, hi: f64, q: usize| lo + (hi - lo) * q as f64 / (GRID - 1) as f64;
        let grid = SearchGrid::new(
            fs,
            std::array::from_fn(|i| at(wn_lo, wn_hi, i).exp()),
            std::array::from_fn(|j| at(ze_lo, ze_hi, j)),
            std::array::from_fn(|k| at(z_lo, z_hi, k).exp()),
        );
        for i in 0..GRID {
            for j in 0..GRID {
                for k in 0..GRID {
                    let c = cost(&grid, i, j, k, target);
                    if c < best.0 {
                        best = (
                            c,
                            ModelPoint {
                                dc_gain_m_per_n_m: g0,
                                natural_rad_s: grid.wn[i],
                                damping: grid.zeta[j],
                                zero_rad_s: grid.z[k],
                            },
                        );
                    }
                }
            }
        }
        let p = best.1;
        let shrink = |lo: &mut f64, hi: &mut f64, centre: f64, floor: f64, ceil: f64| {
            let half = (*hi - *lo) / 8.0;
            *lo = (centre - half).max(floor);
            *hi = (centre + half).min(ceil);
        };
        shrink(
            &mut wn_lo,
            &mut wn_hi,
            p.natural_rad_s.ln(),
            f64::MIN,
            f64::MAX,
        );
        shrink(&mut ze_lo, &mut ze_hi, p.damping, 0.01, 3.0);
        shrink(
            &mut z_lo,
            &mut z_hi,
            p.zero_rad_s.ln(),
            f64::MIN,
            MAX_ZERO_RAD_S.ln(),
        );
    }
    best.1
}

/// Points per axis of the fit's search grid.
const GRID: usize = 13;

/// One round of the fit's grid: the model's log magnitude
/// ln |P/G0| = ½ ln(1 + (ω/z)²) − ½ ln((1 − ω²/ωn²)² + (2ζω/ωn)²)
/// splits into a part of z alone and a part of ωn and ζ alone, so each is
/// tabulated once per frequency and a grid point's cost is sums only
/// (13³ points × 30 frequencies of logarithms and complex divisions
/// before, 13 + 13² × 30 now).
struct SearchGrid {
    wn: [f64; GRID],
    zeta: [f64; GRID],
    z: [f64; GRID],
    /// ½ ln(1 + (ω/z_k)²), per k, per frequency.
    zero: Vec<f64>,
    /// ½ ln((1 − ω²/ωn_i²)² + (2ζ_j ω/ωn_i)²), per (i, j), per frequency.
    pole: Vec<f64>,
    freqs: usize,
}

impl SearchGrid {
    fn new(fs: &[f64], wn: [f64; GRID], zeta: [f64; GRID], z: [f64; GRID]) -> Self {
        let w: Vec<f64> = fs.iter().map(|f| std::f64::consts::TAU * f).collect();
        let zero = z
            .iter()
            .flat_map(|z| w.iter().map(move |w| 0.5 * (1.0 + (w / z).powi(2)).ln()))
            .collect();
        let pole = wn
            .iter()
            .flat_map(|wn| zeta.iter().map(move |ze| (wn, ze)))
            .flat_map(|(wn, ze)| {
                w.iter().map(move |w| {
                    let re = 1.0 - w * w / (wn * wn);
                    let im = 2.0 * ze * w / wn;
                    0.5 * (re * re + im * im).ln()
                })
            })
            .collect();
        Self {
            wn,
            zeta,
            z,
            zero,
            pole,
            freqs: fs.len(),
        }
    }

    /// The squared error in log magnitude against `target` at grid point
    /// (ωn_i, ζ_j, z_k).
    fn cost(&self, i: usize, j: usize, k: usize, target: &[f64]) -> f64 {
        let n = self.freqs;
        let zero = &self.zero[k * n..(k + 1) * n];
        let pole = &self.pole[(i * GRID + j) * n..(i * GRID + j + 1) * n];
        zero.iter()
            .zip(pole)
            .zip(target)
            .map(|((z, p), t)| (z - p - t).powi(2))
            .sum()
    }
}

/// The controller's plant model for `cfg`'s active vehicle: fitted once
/// per vehicle and contact data in a process (a fit takes a noticeable
/// fraction of a second; a study such as `analyze envelope` asks for the
/// same vehicle's model many times).
pub fn steering_model(cfg: &Config) -> SteeringModel {
    type Key = (plant::VehicleParams, plant::ContactParams);
    static FITTED: std::sync::Mutex<Vec<(Key, SteeringModel)>> = std::sync::Mutex::new(Vec::new());
    let key = (cfg.vehicle.clone(), cfg.contact.clone());
    // A poisoned lock only means another fit panicked; the list is intact.
    let lock = || FITTED.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((_, m)) = lock().iter().find(|(k, _)| *k == key) {
        return *m;
    }
    let m = fit_steering_model(cfg);
    let mut list = lock();
    if list.len() >= 64 {
        list.remove(0);
    }
    list.push((key, m));
    m
}

/// The fit behind [`steering_model`], without the cache.
pub fn fit_steering_model(cfg: &Config) -> SteeringModel {
    let speeds = model_speeds_kmh();
    // The DC gains do not depend on speed (creep forces scale as 1/V only
    // in their damping terms): one decoupler for all.
    let d = decoupler(&Vehicle::new(
        &cfg.vehicle,
        &cfg.contact,
        Variant::Active,
        speeds[5] / 3.6,
    ));
    let points = std::array::from_fn(|k| {
        let v = Vehicle::new(&cfg.vehicle, &cfg.contact, Variant::Active, speeds[k] / 3.6);
        let own = [[1.0, 0.0], [0.0, 1.0]];
        [fit_wheelset(&v, 0, &own), fit_wheelset(&v, 1, &own)]
    });
    SteeringModel {
        speeds_mps: speeds.map(|s| s / 3.6),
        points,
        decoupler: d,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tabulated cost is the model's own: over the grids of real fits
    /// (both wheelsets of the baseline and of a low-friction, high-conicity
    /// vehicle, at three speeds), the search with the cost computed point
    /// by point from [`model_magnitude`] ends at the same model, bit for
    /// bit.
    #[test]
    fn the_tabulated_search_finds_what_the_direct_cost_finds() {
        let direct = |g: &SearchGrid, i: usize, j: usize, k: usize, target: &[f64]| {
            let p = ModelPoint {
                dc_gain_m_per_n_m: 1.0,
                natural_rad_s: g.wn[i],
                damping: g.zeta[j],
                zero_rad_s: g.z[k],
            };
            fit_frequencies()
                .iter()
                .zip(target)
                .map(|(&f, &t)| (model_magnitude(&p, f).ln() - t).powi(2))
                .sum::<f64>()
        };
        let base = Config::baseline();
        let mut other = Config::baseline();
        other.contact.friction_coefficient = 0.15;
        other.vehicle.conicity_active = 0.3;
        let mut compared = 0;
        for cfg in [&base, &other] {
            for kmh in [20.0, 60.0, 90.0] {
                let v = Vehicle::new(&cfg.vehicle, &cfg.contact, Variant::Active, kmh / 3.6);
                for w in 0..2 {
                    let (fs, target, g0) = fit_target(&v, w, &[[1.0, 0.0], [0.0, 1.0]]);
                    let fast = search(&fs, &target, g0, SearchGrid::cost);
                    assert_eq!(fast, search(&fs, &target, g0, direct), "{kmh} km/h, ws {w}");
                    assert_eq!(fast, fit_wheelset(&v, w, &[[1.0, 0.0], [0.0, 1.0]]));
                    compared += 1;
                }
            }
        }
        assert_eq!(compared, 12);
    }

    /// The fit describes the baseline plant: DC gain exact, the kinematic
    /// mode where the linearised vehicle has it (its frequency grows with
    /// speed), and the magnitude within 25 % from 0.1 to 6 Hz at every
    /// speed of the envelope.
    #[test]
    fn the_fitted_model_follows_the_linearised_plant() {
        let cfg = Config::baseline();
        let m = steering_model(&cfg);
        assert!(m.is_valid(), "{m:?}");
        let mut last_wn = 0.0;
        for kmh in [20.0, 40.0, 60.0, 75.0, 90.0] {
            let v = Vehicle::new(&cfg.vehicle, &cfg.contact, Variant::Active, kmh / 3.6);
            let (a, b) = linearise_at(&v, &State::zeros(), &v.straight_geometry(), &[0.0; 4]);
            let d = m.decoupler;
            // D's columns: the torques on the two wheelsets per virtual one.
            let columns = [[d[0][0], d[1][0]], [d[0][1], d[1][1]]];
            for (w, dc) in columns.iter().enumerate() {
                let p = m.at(w, kmh / 3.6);
                // Decoupled at DC: a virtual torque through D moves its own
                // wheelset by its own DC gain, and leaves the other where
                // it is.
                let col =
                    DMatrix::from_fn(a.nrows(), 1, |r, _| dc[0] * b[(r, 0)] + dc[1] * b[(r, 1)]);
                let own_r = resolvent(&a, &b, w, wheelset_dof(w));
                let own = own_r.at(1e-4).re;
                let through_d = resolvent(&a, &col, 0, wheelset_dof(w)).at(1e-4).re;
                let other = resolvent(&a, &col, 0, wheelset_dof(1 - w)).at(1e-4).re;
                assert!((through_d - own).abs() < 1e-6 * own, "{kmh} ws{w}");
                assert!(other.abs() < 1e-6 * own, "{kmh} ws{w}: {other}");
                let g0 = own;
                assert!((p.dc_gain_m_per_n_m - g0).abs() < 0.02 * g0, "{kmh} ws{w}");
                for f in fit_frequencies() {
                    let truth = own_r.at(f).norm() / g0;
                    let ratio = model_magnitude(&p, f) / truth;
                    assert!(
                        (0.75..1.33).contains(&ratio),
                        "{kmh} km/h ws{w} {f:.2} Hz: {ratio}"
                    );
                }
            }
            let wn = m.at(0, kmh / 3.6).natural_rad_s;
            assert!(wn > last_wn, "{kmh}: {wn}");
            last_wn = wn;
        }
        // About 2.2 Hz at 75 km/h (the kinematic mode of the notes).
        let f75 = m.at(0, 75.0 / 3.6).natural_rad_s / std::f64::consts::TAU;
        assert!((1.8..2.6).contains(&f75), "{f75}");
    }
}
