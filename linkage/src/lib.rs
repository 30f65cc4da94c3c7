//! The steering linkage (paper Fig. 3): the actuator mover A slides along x
//! at height k·l1 and is tied by the actuator link AB (length la) to the end
//! B of the driving link, which turns about O. The driving link is a
//! straight lever: B is k·l1 above O, P is l1 below it. The steering link PC
//! (length l2) pushes the axle box C, which lies on the x axis at La from
//! the wheelset's centre, so the wheelset yaws by (x_C − x_C(0)) / La.
//!
//! With θ the driving link's angle:
//!
//! - Eq. (8):  x_C(θ) = −l1 sin θ + sqrt(l2² − l1² cos² θ)
//! - Eq. (9):  ψ_w = (x_C(θ) − x_C(0)) / La
//! - Eq. (12): x_a(θ) = k l1 sin θ + sqrt(la² − (k l1 − k l1 cos θ)²)
//!
//! and the stroke is x_a − la (x_a(0) = la). The force on each axle box per
//! half of the actuator force is given two ways: as printed in the paper
//! (Eqs. 15-19, with Eq. 18's denominator read as 2 l1 la², see the baseline
//! notes), and by exact statics (virtual work on the rigid, massless links):
//! F_C / (F_a/2) = (dx_a/dθ) / (dx_C/dθ) in magnitude. The plant uses the
//! exact form.

use rt_core::param::{check_range, ParamError};
use serde::{Deserialize, Serialize};

/// Dimensions of the linkage (paper Fig. 4 and Table 1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct LinkageParams {
    /// OP, the short arm of the driving link (Fig. 4: 0.07 m).
    pub driving_link_m: f64,
    /// k, the lever ratio OB / OP (5).
    pub lever_ratio: f64,
    /// PC, the steering link (0.654 m).
    pub steering_link_m: f64,
    /// AB, the actuator link (0.15 m).
    pub actuator_link_m: f64,
    /// La, from the wheelset's centre to the axle box C (assumed 1.0 m).
    pub axle_box_arm_m: f64,
    /// The actuator's stroke limit either side of nominal (±30 mm), where
    /// the mechanism meets its end stops.
    pub stroke_limit_m: f64,
    /// Yaw stiffness of the end stops, felt by the wheelset once the
    /// stroke would pass its limit (assumed: the paper gives none).
    pub end_stop_yaw_stiffness_n_m_per_rad: f64,
    /// Yaw stiffness of the mechanism with the actuator's rod locked (the
    /// `actuator-jammed` fault): what the rod, links and bearings yield,
    /// assumed 1e9 N m/rad (a rod of about 4e7 N/m through the 5 m lever).
    pub locked_yaw_stiffness_n_m_per_rad: f64,
}

impl Default for LinkageParams {
    fn default() -> Self {
        Self {
            driving_link_m: 0.07,
            lever_ratio: 5.0,
            steering_link_m: 0.654,
            actuator_link_m: 0.15,
            axle_box_arm_m: 1.0,
            stroke_limit_m: 0.030,
            end_stop_yaw_stiffness_n_m_per_rad: 50e6,
            locked_yaw_stiffness_n_m_per_rad: 1e9,
        }
    }
}

impl LinkageParams {
    /// Checks every field, and that the linkage can reach its stroke limits.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |n: &str| format!("{prefix}.{n}");
        check_range(&k("driving-link-m"), self.driving_link_m, 0.01, 0.5)?;
        check_range(&k("lever-ratio"), self.lever_ratio, 1.0, 20.0)?;
        check_range(
            &k("steering-link-m"),
            self.steering_link_m,
            2.0 * self.driving_link_m,
            3.0,
        )?;
        check_range(&k("actuator-link-m"), self.actuator_link_m, 0.02, 1.0)?;
        check_range(&k("axle-box-arm-m"), self.axle_box_arm_m, 0.3, 1.5)?;
        // Eq. (13): the stroke must stay inside what the links can reach.
        let kl1 = self.lever_ratio * self.driving_link_m;
        let reach =
            ((self.actuator_link_m + kl1).powi(2) - kl1 * kl1).sqrt() - self.actuator_link_m;
        check_range(
            &k("stroke-limit-m"),
            self.stroke_limit_m,
            0.001,
            0.9 * reach,
        )?;
        check_range(
            &k("end-stop-yaw-stiffness-n-m-per-rad"),
            self.end_stop_yaw_stiffness_n_m_per_rad,
            1e5,
            1e10,
        )?;
        check_range(
            &k("locked-yaw-stiffness-n-m-per-rad"),
            self.locked_yaw_stiffness_n_m_per_rad,
            1e5,
            1e10,
        )?;
        Ok(())
    }
}

/// One point of the linkage's motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkagePose {
    /// Driving link angle θ1.
    pub theta_rad: f64,
    /// Actuator stroke x_a − la.
    pub stroke_m: f64,
    /// Wheelset steering angle relative to the bogie, Eq. (9).
    pub steering_rad: f64,
    /// Axle-box force per half actuator force, exact statics.
    pub force_ratio_exact: f64,
    /// The same from the paper's printed Eqs. (15)-(19).
    pub force_ratio_printed: f64,
}

/// The linkage, ready to evaluate.
#[derive(Debug, Clone)]
pub struct Linkage {
    p: LinkageParams,
    x_c0: f64,
    theta_max: f64,
}

impl Linkage {
    /// A linkage of validated dimensions.
    pub fn new(p: LinkageParams) -> Self {
        let x_c0 = (p.steering_link_m.powi(2) - p.driving_link_m.powi(2)).sqrt();
        // Where the actuator link would stand perpendicular to the mover's
        // track (Eq. 14), with a margin, and never beyond a right angle.
        let c = (1.0 - p.actuator_link_m / (p.lever_ratio * p.driving_link_m)).max(-1.0);
        let theta_max = (0.9 * c.acos()).min(1.5);
        Self { p, x_c0, theta_max }
    }

    /// The dimensions.
    pub fn params(&self) -> &LinkageParams {
        &self.p
    }

    fn kl1(&self) -> f64 {
        self.p.lever_ratio * self.p.driving_link_m
    }

    /// Eq. (8).
    fn x_c(&self, th: f64) -> f64 {
        let (l1, l2) = (self.p.driving_link_m, self.p.steering_link_m);
        -l1 * th.sin() + (l2 * l2 - (l1 * th.cos()).powi(2)).sqrt()
    }

    fn dx_c(&self, th: f64) -> f64 {
        let (l1, l2) = (self.p.driving_link_m, self.p.steering_link_m);
        let c = th.cos();
        -l1 * c + l1 * l1 * c * th.sin() / (l2 * l2 - (l1 * c).powi(2)).sqrt()
    }

    /// Eq. (12).
    fn x_a(&self, th: f64) -> f64 {
        let kl1 = self.kl1();
        let la = self.p.actuator_link_m;
        kl1 * th.sin() + (la * la - (kl1 - kl1 * th.cos()).powi(2)).sqrt()
    }

    fn dx_a(&self, th: f64) -> f64 {
        let kl1 = self.kl1();
        let la = self.p.actuator_link_m;
        let h = kl1 - kl1 * th.cos();
        kl1 * th.cos() - h * kl1 * th.sin() / (la * la - h * h).sqrt()
    }

    /// Eq. (9): steering angle at driving-link angle θ.
    pub fn steering_at_theta(&self, th: f64) -> f64 {
        (self.x_c(th) - self.x_c0) / self.p.axle_box_arm_m
    }

    /// The largest driving-link angle the mechanism can take.
    pub fn theta_max(&self) -> f64 {
        self.theta_max
    }

    /// The driving-link angle that gives `stroke_m` (Eq. 12), clamped to
    /// the mechanism's range; 0 for a stroke that is not a number.
    ///
    /// In closed form: with T = AB + stroke and squaring out the root,
    /// Eq. (12) is linear in sin θ and cos θ,
    /// A sin θ + B cos θ = C with A = 2 T kl1, B = 2 kl1², C = T² + B − AB²,
    /// whose root through θ = 0 is θ = 2 atan((C − B) / (A + √(A² + B² − C²)));
    /// C − B = stroke (2 AB + stroke), so nothing cancels near the middle and
    /// the middle is exactly 0. No root (a stroke past what the mechanism
    /// reaches) is the end of the range on its side. One `atan` where
    /// Newton's method took four or five iterations of sines and cosines:
    /// twelve of these solves run per simulated tick.
    pub fn theta_for_stroke(&self, stroke_m: f64) -> f64 {
        if !stroke_m.is_finite() {
            return 0.0;
        }
        let kl1 = self.kl1();
        let la = self.p.actuator_link_m;
        let t = la + stroke_m;
        let (a, b) = (2.0 * t * kl1, 2.0 * kl1 * kl1);
        let rise = stroke_m * (2.0 * la + stroke_m);
        let c = rise + b;
        let disc = a * a + b * b - c * c;
        if disc < 0.0 {
            return self.theta_max.copysign(stroke_m);
        }
        self.clamp_theta(2.0 * (rise / (a + disc.sqrt())).atan())
    }

    /// The driving-link angle that gives steering angle `psi_rad` (Eq. 9),
    /// clamped to the mechanism's range; 0 for an angle that is not a
    /// number.
    ///
    /// In closed form: with X = x_c0 + La ψ, squaring out the root of
    /// Eq. (8) leaves sin θ = (x_c0² − X²) / (2 X OP), written as
    /// −La ψ (2 x_c0 + La ψ) / (2 X OP) so that nothing cancels near ψ = 0.
    pub fn theta_for_steering(&self, psi_rad: f64) -> f64 {
        if !psi_rad.is_finite() {
            return 0.0;
        }
        let d = self.p.axle_box_arm_m * psi_rad;
        let x = self.x_c0 + d;
        let s = -d * (2.0 * self.x_c0 + d) / (2.0 * x * self.p.driving_link_m);
        self.clamp_theta(s.clamp(-1.0, 1.0).asin())
    }

    fn clamp_theta(&self, th: f64) -> f64 {
        th.clamp(-self.theta_max, self.theta_max)
    }

    /// The steering angles at the two stroke limits, (at -limit, at +limit).
    pub fn steering_at_stroke_limits(&self) -> (f64, f64) {
        let l = self.p.stroke_limit_m;
        (
            self.pose_at_stroke(-l).steering_rad,
            self.pose_at_stroke(l).steering_rad,
        )
    }

    /// The pose at a driving-link angle.
    pub fn pose(&self, th: f64) -> LinkagePose {
        LinkagePose {
            theta_rad: th,
            stroke_m: self.x_a(th) - self.p.actuator_link_m,
            steering_rad: self.steering_at_theta(th),
            force_ratio_exact: (self.dx_a(th) / self.dx_c(th)).abs(),
            force_ratio_printed: self.printed_force_ratio(th).abs(),
        }
    }

    /// The pose at an actuator stroke.
    pub fn pose_at_stroke(&self, stroke_m: f64) -> LinkagePose {
        self.pose(self.theta_for_stroke(stroke_m))
    }

    /// Eqs. (15)-(19) as printed, F_wx / (F_a / 2), with Eq. (18)'s
    /// denominator read as 2 l1 la².
    pub fn printed_force_ratio(&self, th: f64) -> f64 {
        let l1 = self.p.driving_link_m;
        let kl1 = self.kl1();
        let la = self.p.actuator_link_m;
        let xa = self.x_a(th);
        let (s, c) = th.sin_cos();
        let x1 = (xa - kl1 * s) * (xa * xa - la * la) / (2.0 * kl1 * la * la);
        let x2 = (kl1 - kl1 * c) * (la * la - xa * xa + 2.0 * kl1 * la) / (2.0 * kl1 * la * la);
        let x3 = (xa - kl1 * s) * (la * la - xa * xa + 2.0 * kl1 * la) / (2.0 * l1 * la * la);
        let x4 = (kl1 - kl1 * c) * (xa * xa - la * la) / (2.0 * l1 * la * la);
        x1 * s + x2 * s + x3 * c - x4 * c
    }

    /// The yaw torque on the wheelset from actuator force `force_n` at a
    /// steering angle (exact statics): τ = F_a (dx_a/dψ), the two axle
    /// boxes each carrying half. Positive force yaws the wheelset the way a
    /// positive stroke does.
    pub fn yaw_torque(&self, force_n: f64, steering_rad: f64) -> f64 {
        let th = self.theta_for_steering(steering_rad);
        let dpsi = self.dx_c(th) / self.p.axle_box_arm_m;
        force_n * self.dx_a(th) / dpsi
    }

    /// The actuator force that gives yaw torque `torque_n_m` at a steering
    /// angle (the inverse of [`Linkage::yaw_torque`]).
    pub fn force_for_torque(&self, torque_n_m: f64, steering_rad: f64) -> f64 {
        let th = self.theta_for_steering(steering_rad);
        let dpsi = self.dx_c(th) / self.p.axle_box_arm_m;
        torque_n_m * dpsi / self.dx_a(th)
    }

    /// The actuator force that gives yaw torque `torque_n_m` with the
    /// actuator at `stroke_m` (one inverse instead of two).
    pub fn force_for_torque_at_stroke(&self, torque_n_m: f64, stroke_m: f64) -> f64 {
        self.force_for_torque_at_theta(torque_n_m, self.theta_for_stroke(stroke_m))
    }

    /// The same at the driving-link angle `theta_rad` (from
    /// [`Linkage::theta_for_stroke`], solved once for several uses).
    pub fn force_for_torque_at_theta(&self, torque_n_m: f64, theta_rad: f64) -> f64 {
        let th = theta_rad;
        torque_n_m * (self.dx_c(th) / self.p.axle_box_arm_m) / self.dx_a(th)
    }

    /// The yaw torque that force `force_n` gives with the actuator at
    /// `stroke_m` (the inverse of [`Linkage::force_for_torque_at_stroke`]).
    pub fn torque_for_force_at_stroke(&self, force_n: f64, stroke_m: f64) -> f64 {
        self.torque_for_force_at_theta(force_n, self.theta_for_stroke(stroke_m))
    }

    /// The same at the driving-link angle `theta_rad`.
    pub fn torque_for_force_at_theta(&self, force_n: f64, theta_rad: f64) -> f64 {
        let th = theta_rad;
        force_n * self.dx_a(th) / (self.dx_c(th) / self.p.axle_box_arm_m)
    }

    /// The stroke at a steering angle.
    pub fn stroke_for_steering(&self, steering_rad: f64) -> f64 {
        self.x_a(self.theta_for_steering(steering_rad)) - self.p.actuator_link_m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Newton's method on Eqs. (12) and (9), as the solves were before
    /// their closed forms: the reference they are checked against.
    fn newton(l: &Linkage, mut th: f64, f: impl Fn(f64) -> f64, df: impl Fn(f64) -> f64) -> f64 {
        let lim = l.theta_max();
        th = th.clamp(-lim, lim);
        for _ in 0..12 {
            let step = f(th) / df(th);
            if !step.is_finite() {
                break;
            }
            th = (th - step).clamp(-lim, lim);
            if step.abs() < 1e-13 {
                break;
            }
        }
        th
    }

    /// The closed forms solve Eqs. (12) and (9) as Newton's method does:
    /// to 1e-14 rad over 1.5 times the stroke range (and its steering
    /// angles), at the end of the mechanism's range beyond what it reaches,
    /// and 0 for what is not a number.
    #[test]
    fn the_closed_form_solves_match_newtons_method() {
        let l = baseline();
        let lim = l.params().stroke_limit_m * 1.5;
        let (psi_lo, psi_hi) = l.steering_at_stroke_limits();
        let mut worst: f64 = 0.0;
        for k in -600..=600 {
            let stroke = lim * k as f64 / 600.0;
            let target = l.params().actuator_link_m + stroke;
            let reference = newton(
                &l,
                stroke / l.kl1(),
                |th| l.x_a(th) - target,
                |th| l.dx_a(th),
            );
            let th = l.theta_for_stroke(stroke);
            worst = worst.max((th - reference).abs());
            assert!((l.x_a(th) - target).abs() < 1e-14, "{stroke}");
            let psi = 1.5 * (psi_hi - psi_lo) / 2.0 * k as f64 / 600.0;
            let la = l.params().axle_box_arm_m;
            let reference = newton(
                &l,
                -psi * la / l.params().driving_link_m,
                |th| l.steering_at_theta(th) - psi,
                |th| l.dx_c(th) / la,
            );
            let th = l.theta_for_steering(psi);
            worst = worst.max((th - reference).abs());
            assert!((l.steering_at_theta(th) - psi).abs() < 1e-14, "{psi}");
        }
        assert!(worst < 1e-14, "{worst:e} rad");
        // The middle exactly; past what the mechanism reaches, the end of
        // its range, as Newton's method ends there.
        assert_eq!(l.theta_for_stroke(0.0), 0.0);
        assert_eq!(l.theta_for_steering(0.0), 0.0);
        for far in [-1.0, 1.0] {
            let target = l.params().actuator_link_m + far;
            let reference = newton(&l, far / l.kl1(), |th| l.x_a(th) - target, |th| l.dx_a(th));
            assert_eq!(l.theta_for_stroke(far), reference, "stroke {far} m");
            assert_eq!(reference.abs(), l.theta_max());
            let la = l.params().axle_box_arm_m;
            let psi = 0.5 * far;
            let reference = newton(
                &l,
                -psi * la / l.params().driving_link_m,
                |th| l.steering_at_theta(th) - psi,
                |th| l.dx_c(th) / la,
            );
            assert_eq!(l.theta_for_steering(psi), reference, "steering {psi} rad");
        }
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(l.theta_for_stroke(bad), 0.0);
            assert_eq!(l.theta_for_steering(bad), 0.0);
        }
    }

    fn baseline() -> Linkage {
        let p = LinkageParams::default();
        p.validate("actuators.linkage").unwrap();
        Linkage::new(p)
    }

    /// Table test over the stroke range, against the paper's Fig. 4 and the
    /// baseline notes: steering angle linear in stroke, about 0.3° at 26 mm;
    /// printed force ratio about 5.4 at one end and 4.5 at the other; exact
    /// ratio within 1 % of k = 5.
    #[test]
    fn linkage_over_the_stroke_range_matches_fig_4() {
        let l = baseline();
        let slope = l.pose_at_stroke(1e-4).steering_rad / 1e-4;
        let mut printed = Vec::new();
        for mm in (-30..=30).step_by(5) {
            let stroke = mm as f64 * 1e-3;
            let p = l.pose_at_stroke(stroke);
            assert!((p.stroke_m - stroke).abs() < 1e-12, "{mm} mm");
            // Linear: within 2 % of the small-stroke slope.
            if mm != 0 {
                let lin = slope * stroke;
                assert!(
                    (p.steering_rad - lin).abs() < 0.02 * lin.abs(),
                    "{mm} mm: {} vs {lin}",
                    p.steering_rad
                );
            }
            assert!(
                (p.force_ratio_exact - 5.0).abs() < 0.05,
                "{mm} mm: exact {}",
                p.force_ratio_exact
            );
            printed.push(p.force_ratio_printed);
        }
        let deg26 = l.pose_at_stroke(0.026).steering_rad.abs().to_degrees();
        assert!((deg26 - 0.3).abs() < 0.03, "{deg26}° at 26 mm");
        let (lo, hi) = (printed[0].min(printed[12]), printed[0].max(printed[12]));
        assert!(
            (hi - 5.4).abs() < 0.15 && (lo - 4.5).abs() < 0.15,
            "printed ends {lo} .. {hi}"
        );
        // Monotone between the ends, as Fig. 4(b) shows.
        let rising = printed[12] > printed[0];
        for w in printed.windows(2) {
            assert_eq!(w[1] > w[0], rising, "{printed:?}");
        }
    }

    #[test]
    fn inverse_kinematics_round_trip() {
        let l = baseline();
        for mm in [-29.0, -10.0, 0.5, 17.0, 29.0] {
            let s = mm * 1e-3;
            let psi = l.pose_at_stroke(s).steering_rad;
            assert!((l.stroke_for_steering(psi) - s).abs() < 1e-12, "{mm}");
        }
    }

    #[test]
    fn torque_and_force_are_inverse_and_near_the_lever_law() {
        // At nominal, τ = F_a · k · La by the lever law.
        let l = baseline();
        let t = l.yaw_torque(1000.0, 0.0);
        assert!((t.abs() - 1000.0 * 5.0 * 1.0).abs() < 1e-6 * 5000.0, "{t}");
        let psi = l.pose_at_stroke(0.02).steering_rad;
        let f = l.force_for_torque(30_000.0, psi);
        assert!((l.yaw_torque(f, psi) - 30_000.0).abs() < 1e-6);
        assert!((l.force_for_torque_at_stroke(30_000.0, 0.02) - f).abs() < 1e-6 * f.abs());
    }

    #[test]
    fn out_of_range_inputs_give_finite_answers_at_the_mechanism_limit() {
        let l = baseline();
        for x in [-10.0, -1.0, 1.0, 10.0, f64::NAN, f64::INFINITY] {
            let th = l.theta_for_steering(x);
            assert!(th.is_finite() && th.abs() <= l.theta_max(), "{x}: {th}");
            assert!(l.yaw_torque(1000.0, x).is_finite(), "{x}");
            assert!(l.stroke_for_steering(x).is_finite(), "{x}");
            assert!(l.theta_for_stroke(x).is_finite(), "{x}");
        }
        let (lo, hi) = l.steering_at_stroke_limits();
        assert!(
            lo > 0.0 && hi < 0.0,
            "positive stroke steers clockwise: {lo} {hi}"
        );
    }

    #[test]
    fn an_unreachable_stroke_limit_is_refused() {
        let p = LinkageParams {
            stroke_limit_m: 0.5,
            ..LinkageParams::default()
        };
        assert_eq!(p.validate("a.l").unwrap_err().key, "a.l.stroke-limit-m");
    }
}
