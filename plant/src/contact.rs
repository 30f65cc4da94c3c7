//! Wheel-rail contact: Hertz contact of a coned wheel on a crowned rail,
//! Kalker's linear creep coefficients, Shen-Hedrick-Elkins saturation and the
//! wear index of the paper's Eq. (20).

use crate::params::{ContactParams, VehicleParams};

/// Complete elliptic integrals of the first and second kind, K(e) and E(e),
/// of eccentricity `e` (modulus), by the arithmetic-geometric mean.
pub fn elliptic_k_e(e: f64) -> (f64, f64) {
    assert!((0.0..1.0).contains(&e), "eccentricity {e} outside [0, 1)");
    let mut a = 1.0_f64;
    let mut b = (1.0 - e * e).sqrt();
    let mut c = e;
    let mut sum = c * c / 2.0;
    let mut pow2 = 0.5;
    for _ in 0..40 {
        if c.abs() < 1e-16 {
            break;
        }
        let an = (a + b) / 2.0;
        let bn = (a * b).sqrt();
        c = (a - b) / 2.0;
        pow2 *= 2.0;
        sum += pow2 * c * c;
        a = an;
        b = bn;
    }
    let k = std::f64::consts::PI / (2.0 * a);
    (k, k * (1.0 - sum))
}

/// The Hertzian contact ellipse.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HertzContact {
    /// Semi-axis in the rolling direction.
    pub a_m: f64,
    /// Semi-axis in the lateral direction.
    pub b_m: f64,
    /// Peak contact pressure.
    pub p0_pa: f64,
}

/// Hertz contact of two bodies with relative curvatures `big_a` (rolling
/// direction) and `big_b` (lateral), `A = (1/R1x + 1/R2x)/2` etc., pressed
/// by `load_n`, with the combined modulus `e_star` (1/E* = Σ(1-ν²)/E).
pub fn hertz(big_a: f64, big_b: f64, load_n: f64, e_star: f64) -> HertzContact {
    // Let the major semi-axis lie along the smaller relative curvature. With
    // c the major, d the minor semi-axis and e² = 1 - (d/c)²:
    //   Bigger/Smaller = ((c/d)² E(e) - K(e)) / (K(e) - E(e))   (Johnson 3.?)
    //   c³ = 3 P (K - E) / (2 π e² E* Smaller)
    let (small, big) = if big_a <= big_b {
        (big_a, big_b)
    } else {
        (big_b, big_a)
    };
    let target = big / small;
    let ratio = |e: f64| {
        let (k, ee) = elliptic_k_e(e);
        (ee / (1.0 - e * e) - k) / (k - ee)
    };
    // ratio(e) rises monotonically from 1 at e -> 0 to infinity at e -> 1.
    let (mut lo, mut hi) = (1e-6_f64, 1.0 - 1e-12);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if ratio(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let e = 0.5 * (lo + hi);
    let (k, ee) = elliptic_k_e(e);
    let major =
        (3.0 * load_n * (k - ee) / (2.0 * std::f64::consts::PI * e * e * e_star * small)).cbrt();
    let minor = major * (1.0 - e * e).sqrt();
    let (a_m, b_m) = if big_a <= big_b {
        (major, minor)
    } else {
        (minor, major)
    };
    HertzContact {
        a_m,
        b_m,
        p0_pa: 3.0 * load_n / (2.0 * std::f64::consts::PI * a_m * b_m),
    }
}

/// Kalker's table of the creepage coefficients C11 and C22, for Poisson's
/// ratio 0, 0.25 and 0.5 (Kalker 1967, as reprinted in Garg & Dukkipati
/// and Iwnicki's handbook). Rows: `g` = a/b for a <= b, then b/a for a > b
/// (a in the rolling direction), represented here by the single abscissa
/// x = a/b on a log scale.
// Table values, not approximations of π.
#[allow(clippy::approx_constant)]
const KALKER: [(f64, [f64; 3], [f64; 3]); 19] = [
    // (a/b, C11 at ν = 0, 0.25, 0.5, C22 at ν = 0, 0.25, 0.5)
    (0.1, [2.51, 3.31, 4.85], [2.51, 2.52, 2.53]),
    (0.2, [2.59, 3.37, 4.81], [2.59, 2.63, 2.66]),
    (0.3, [2.68, 3.44, 4.80], [2.68, 2.75, 2.81]),
    (0.4, [2.78, 3.53, 4.82], [2.78, 2.88, 2.98]),
    (0.5, [2.88, 3.62, 4.83], [2.88, 3.01, 3.14]),
    (0.6, [2.98, 3.72, 4.91], [2.98, 3.14, 3.31]),
    (0.7, [3.09, 3.81, 4.97], [3.09, 3.28, 3.48]),
    (0.8, [3.19, 3.91, 5.05], [3.19, 3.41, 3.65]),
    (0.9, [3.29, 4.01, 5.12], [3.29, 3.54, 3.82]),
    (1.0, [3.40, 4.12, 5.20], [3.40, 3.67, 3.98]),
    (1.0 / 0.9, [3.51, 4.22, 5.30], [3.51, 3.81, 4.16]),
    (1.0 / 0.8, [3.65, 4.36, 5.42], [3.65, 3.99, 4.39]),
    (1.0 / 0.7, [3.82, 4.54, 5.58], [3.82, 4.21, 4.67]),
    (1.0 / 0.6, [4.06, 4.78, 5.80], [4.06, 4.50, 5.04]),
    (1.0 / 0.5, [4.37, 5.10, 6.11], [4.37, 4.90, 5.56]),
    (1.0 / 0.4, [4.84, 5.57, 6.57], [4.84, 5.48, 6.31]),
    (1.0 / 0.3, [5.57, 6.34, 7.34], [5.57, 6.40, 7.51]),
    (1.0 / 0.2, [6.96, 7.78, 8.82], [6.96, 8.14, 9.79]),
    (1.0 / 0.1, [10.7, 11.7, 12.9], [10.7, 12.8, 16.0]),
];

/// Kalker's C11 and C22 for a contact ellipse of semi-axes `a` (rolling) and
/// `b` (lateral) and Poisson's ratio `nu`: linear in ν between the table's
/// columns, linear in ln(a/b) between its rows, clamped at the table's ends.
pub fn kalker_c11_c22(a: f64, b: f64, nu: f64) -> (f64, f64) {
    let x = (a / b).ln();
    let col = |row: &[f64; 3]| {
        if nu <= 0.25 {
            row[0] + (row[1] - row[0]) * nu / 0.25
        } else {
            row[1] + (row[2] - row[1]) * (nu - 0.25) / 0.25
        }
    };
    let n = KALKER.len();
    let (i0, t) = if x <= KALKER[0].0.ln() {
        (0, 0.0)
    } else if x >= KALKER[n - 1].0.ln() {
        (n - 2, 1.0)
    } else {
        let i = (0..n - 1)
            .find(|&i| x < KALKER[i + 1].0.ln())
            .expect("x lies inside the table");
        let (x0, x1) = (KALKER[i].0.ln(), KALKER[i + 1].0.ln());
        (i, (x - x0) / (x1 - x0))
    };
    let lerp = |u: f64, v: f64| u + (v - u) * t;
    (
        lerp(col(&KALKER[i0].1), col(&KALKER[i0 + 1].1)),
        lerp(col(&KALKER[i0].2), col(&KALKER[i0 + 1].2)),
    )
}

/// The linear creep coefficients of one wheel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CreepCoefficients {
    /// Longitudinal, f11 = G a b C11.
    pub f11_n: f64,
    /// Lateral, f22 = G a b C22.
    pub f22_n: f64,
    /// The Hertz contact they come from.
    pub hertz: HertzContact,
}

/// Creep coefficients from Hertz contact of the wheel (rolling radius r0,
/// straight cone laterally) on the rail (straight longitudinally, crowned
/// laterally) at the static wheel load; overridden by non-zero `f11-n` and
/// `f22-n` in the config.
pub fn creep_coefficients(vehicle: &VehicleParams, contact: &ContactParams) -> CreepCoefficients {
    let nu = contact.poisson_ratio;
    let e = contact.youngs_modulus_pa;
    let e_star = e / (2.0 * (1.0 - nu * nu));
    let g_mod = e / (2.0 * (1.0 + nu));
    let load = vehicle.static_wheel_load_n(contact.gravity_mps2);
    let big_a = 0.5 / vehicle.wheel_radius_m;
    let big_b = 0.5 / contact.rail_crown_radius_m;
    let h = hertz(big_a, big_b, load, e_star);
    let (c11, c22) = kalker_c11_c22(h.a_m, h.b_m, nu);
    let ab = h.a_m * h.b_m;
    CreepCoefficients {
        f11_n: if contact.f11_n > 0.0 {
            contact.f11_n
        } else {
            g_mod * ab * c11
        },
        f22_n: if contact.f22_n > 0.0 {
            contact.f22_n
        } else {
            g_mod * ab * c22
        },
        hertz: h,
    }
}

/// Shen-Hedrick-Elkins saturation: the factor by which the linear creep
/// force of magnitude `linear_n` is scaled, given the friction limit
/// `limit_n` = μN. The saturated magnitude is μN (β - β²/3 + β³/27) for
/// β = |F|/μN <= 3, and μN beyond.
pub fn she_factor(linear_n: f64, limit_n: f64) -> f64 {
    if linear_n <= 0.0 {
        return 1.0;
    }
    if linear_n >= 3.0 * limit_n {
        return limit_n / linear_n;
    }
    // Multiplications by the constants' reciprocals: this is on the
    // derivative's path, eight times per evaluation and more, where a
    // division's latency counts.
    let beta = linear_n / limit_n;
    1.0 - beta * (1.0 / 3.0 - beta * (1.0 / 27.0))
}

/// The wear index of Eq. (20) from the wear number Tγ = |Fx ξx + Fy ξy| (N).
pub fn wear_index(t_gamma_n: f64) -> f64 {
    if t_gamma_n <= 160.0 {
        0.005 * t_gamma_n
    } else {
        0.025 * t_gamma_n - 3.2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn elliptic_integrals_match_tabulated_values() {
        // Abramowitz & Stegun table 17.1, modulus k = sin 30° = 0.5:
        // K = 1.685750354812596, E = 1.467462209339427.
        let (k, e) = elliptic_k_e(0.5);
        assert!((k - 1.685_750_354_812_596).abs() < 1e-12);
        assert!((e - 1.467_462_209_339_427).abs() < 1e-12);
        let (k, e) = elliptic_k_e(0.0);
        assert!((k - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!((e - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
    }

    #[test]
    fn hertz_reduces_to_the_circular_contact_of_two_spheres() {
        // Equal curvatures: a = b = (3 P R / 4 E*)^(1/3) with R = 1/(2A).
        let (p, e_star, r) = (10e3, 100e9, 0.5);
        let big = 0.5 / r;
        let h = hertz(big, big * 1.0001, p, e_star);
        let exact = (3.0 * p * r / (4.0 * e_star)).cbrt();
        assert!((h.a_m - exact).abs() / exact < 1e-4, "{} {}", h.a_m, exact);
        assert!((h.b_m - exact).abs() / exact < 1e-4);
        assert!(
            (h.p0_pa - 3.0 * p / (2.0 * std::f64::consts::PI * exact * exact)).abs() / h.p0_pa
                < 1e-3
        );
    }

    #[test]
    fn hertz_ellipse_is_longer_along_the_flatter_direction() {
        let h = hertz(1.0, 2.0, 50e3, 110e9);
        assert!(h.a_m > h.b_m);
        let h2 = hertz(2.0, 1.0, 50e3, 110e9);
        assert!((h2.a_m - h.b_m).abs() < 1e-15 && (h2.b_m - h.a_m).abs() < 1e-15);
    }

    #[test]
    fn kalker_table_lookup_hits_its_nodes() {
        let (c11, c22) = kalker_c11_c22(1.0, 1.0, 0.25);
        assert!((c11 - 4.12).abs() < 1e-12 && (c22 - 3.67).abs() < 1e-12);
        let (c11, c22) = kalker_c11_c22(2.0, 1.0, 0.5);
        assert!((c11 - 6.11).abs() < 1e-12 && (c22 - 5.56).abs() < 1e-12);
        // Half-way in ν between 0.25 and 0.5 at a/b = 0.5.
        let (c11, _) = kalker_c11_c22(0.5, 1.0, 0.375);
        assert!((c11 - (3.62 + 4.83) / 2.0).abs() < 1e-12);
    }

    #[test]
    fn baseline_creep_coefficients_match_the_baseline_notes() {
        // Baseline notes: "f11 near 8.9 MN and f22 near 8.1 MN".
        let c = creep_coefficients(&VehicleParams::default(), &ContactParams::default());
        assert!((c.f11_n - 8.9e6).abs() < 0.15e6, "f11 = {}", c.f11_n);
        assert!((c.f22_n - 8.1e6).abs() < 0.15e6, "f22 = {}", c.f22_n);
        // The wheel (r0 = 0.43 m) is flatter than the rail crown (0.30 m)
        // along its own direction, so the ellipse is longer in x.
        assert!(c.hertz.a_m > c.hertz.b_m);
        // Overrides win.
        let contact = ContactParams {
            f11_n: 1.0e6,
            ..ContactParams::default()
        };
        assert_eq!(
            creep_coefficients(&VehicleParams::default(), &contact).f11_n,
            1.0e6
        );
    }

    #[test]
    fn she_saturation_is_linear_at_first_and_bounded_by_friction() {
        assert!((she_factor(1.0, 1e6) - 1.0).abs() < 1e-6);
        // At β = 3 the saturated force reaches μN exactly.
        assert!((3.0 * she_factor(3.0, 1.0) - 1.0).abs() < 1e-15);
        for beta in [0.5, 1.0, 2.0, 2.99, 3.0, 10.0, 1e3] {
            let f = beta * she_factor(beta, 1.0);
            assert!(f <= 1.0 + 1e-12 && f > 0.0, "β = {beta}: {f}");
        }
        // Monotone in the linear force.
        let mut last = 0.0;
        for i in 1..100 {
            let beta = i as f64 * 0.05;
            let f = beta * she_factor(beta, 1.0);
            assert!(f >= last - 1e-12, "β = {beta}");
            last = f;
        }
    }

    #[test]
    fn wear_index_follows_eq_20_and_is_continuous_at_160_n() {
        assert_eq!(wear_index(0.0), 0.0);
        assert!((wear_index(100.0) - 0.5).abs() < 1e-12);
        assert!((wear_index(160.0) - 0.8).abs() < 1e-12);
        assert!((wear_index(200.0) - 1.8).abs() < 1e-12);
        assert!((wear_index(160.0 + 1e-9) - 0.8).abs() < 1e-6);
    }
}
