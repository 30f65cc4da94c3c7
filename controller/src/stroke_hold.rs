//! Holding an actuator short of its end stop: an override on the steering
//! torque.
//!
//! In a curve tighter than the linkage can steer radially (R 150 m needs
//! 7 mrad of yaw against the frame, about 35 mm of stroke, and more with
//! the frame's own angle of attack; the mechanism has 30), the offset loop asks for
//! ever more yaw, the stroke runs onto its end stop, the end stop's
//! stiffness takes over the wheelset's yaw and the loop is no longer in
//! control. The supervisor then latches `actuator-end-stop` and the bogie
//! runs passive, in flange contact, at the full angle of attack.
//!
//! What steers best there is the most radial yaw the linkage has: the
//! stroke held `margin-m` inside its limit, and the flange doing the
//! guiding the creep forces cannot. So once the stroke comes within
//! `arming-m` of that holding point, the hold puts a ceiling on the torque
//! in the direction that moves the stroke further out (over whatever the
//! offset loop asks for, like the actuator's capacity):
//!
//!   C' = Ki (s_hold - |s|),  C ≤ T + K (s_hold - |s|)⁺,
//!
//! an integral loop on the stroke error, whose ceiling never stands more
//! than K times the remaining distance above the outward torque T
//! applied, so it binds as the stroke reaches the holding point instead
//! of after winding up. K = `gain` k_ψ |dψ/ds| (the stroke's quasi-static
//! stiffness against torque: the primary yaw stiffness through the
//! linkage), Ki = K 2π `integral-hz`: the loop crosses over near
//! `integral-hz`, an order below the wheelset's 20 Hz yaw mode in the
//! primary suspension, which a proportional stroke feedback through the
//! sample delay and the actuator lag excites. When the ceiling binds, the
//! offset loop's integrals stop pushing outward (the law takes back their
//! step, as at the capacity). Well inside the arming band the hold lets go
//! and forgets its state.

use rt_core::param::{check_range, ParamError};
use serde::{Deserialize, Serialize};

/// `[controller.stroke-hold]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct StrokeHoldParams {
    /// Whether the hold runs (the two-dof law only).
    pub enabled: bool,
    /// The stroke is held this far inside its limit (the supervisor's
    /// end-stop check fires at 0.5 mm inside it).
    pub margin_m: f64,
    /// The hold arms this far inside its holding point.
    pub arming_m: f64,
    /// The stroke stiffness K the hold works with, in units of the
    /// quasi-static one (the primary yaw stiffness through the linkage).
    pub gain: f64,
    /// Corner of its integral action.
    pub integral_hz: f64,
}

impl Default for StrokeHoldParams {
    fn default() -> Self {
        Self {
            enabled: true,
            margin_m: 3e-3,
            arming_m: 2e-3,
            gain: 1.0,
            integral_hz: 1.0,
        }
    }
}

impl StrokeHoldParams {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |n: &str| format!("{prefix}.{n}");
        check_range(&k("margin-m"), self.margin_m, 0.0, 0.05)?;
        check_range(&k("arming-m"), self.arming_m, 1e-4, 0.05)?;
        check_range(&k("gain"), self.gain, 0.01, 100.0)?;
        check_range(&k("integral-hz"), self.integral_hz, 0.0, 50.0)?;
        Ok(())
    }
}

/// What the hold knows of one actuator this sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StrokeNow {
    /// The stroke the actuator reports, m (NaN: not known).
    pub stroke_m: f64,
    /// The wheelset's steering angle at that stroke, rad (its sign is the
    /// yaw torque's that moves the stroke further out).
    pub steering_rad: f64,
    /// The stroke limit either side of nominal, m.
    pub limit_m: f64,
    /// The primary yaw stiffness, N m/rad.
    pub yaw_stiffness_n_m_per_rad: f64,
}

/// One actuator's hold.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StrokeHold {
    armed: bool,
    /// The ceiling on the outward torque, N m.
    ceiling_n_m: f64,
    binding: bool,
}

impl StrokeHold {
    /// Lets go and forgets.
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// Whether the ceiling bound the last sample's torque.
    pub fn binding(&self) -> bool {
        self.binding
    }

    /// Whether the hold is armed (the stroke near its holding point).
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// One sample of `dt_s`: the bounds (lower, upper) on the yaw torque
    /// for an actuator at `now` whose law asks for `demand_n_m`, N m
    /// (unbounded while the hold is not armed).
    pub fn bounds(
        &mut self,
        p: &StrokeHoldParams,
        now: &StrokeNow,
        demand_n_m: f64,
        dt_s: f64,
    ) -> (f64, f64) {
        let open = (f64::NEG_INFINITY, f64::INFINITY);
        let hold_m = now.limit_m - p.margin_m;
        let s = now.stroke_m.abs();
        let known = s.is_finite() && now.steering_rad.is_finite() && demand_n_m.is_finite();
        if !p.enabled || !known || s <= 1e-4 {
            self.reset();
            return open;
        }
        let e = hold_m - s;
        let outward = now.steering_rad.signum();
        let applied = outward * demand_n_m;
        // The stroke's stiffness against torque, quasi-static: the primary
        // yaw stiffness through the linkage's ratio at this stroke.
        let k_stroke = p.gain * now.yaw_stiffness_n_m_per_rad * (now.steering_rad / s).abs();
        let headroom = k_stroke * e.max(0.0);
        if !self.armed {
            if e > p.arming_m {
                return open;
            }
            self.armed = true;
            self.ceiling_n_m = applied + headroom;
        }
        let ceiling = self.ceiling_n_m;
        self.binding = applied > ceiling;
        let ki = k_stroke * std::f64::consts::TAU * p.integral_hz;
        self.ceiling_n_m = (ceiling + ki * e * dt_s).min(applied.min(ceiling) + headroom);
        if !self.binding && e > 1.5 * p.arming_m {
            self.reset();
            return open;
        }
        if outward > 0.0 {
            (f64::NEG_INFINITY, ceiling)
        } else {
            (-ceiling, f64::INFINITY)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(stroke_m: f64) -> StrokeNow {
        StrokeNow {
            stroke_m,
            // The baseline linkage: about -0.2 rad of steering per m of
            // stroke.
            steering_rad: -0.2 * stroke_m,
            limit_m: 0.030,
            yaw_stiffness_n_m_per_rad: 13.2e6,
        }
    }

    /// Far from its end stop the hold leaves the torque alone.
    #[test]
    fn away_from_the_end_stop_the_hold_is_open() {
        let p = StrokeHoldParams::default();
        let mut h = StrokeHold::default();
        for s in [0.0, 0.010, -0.020, 0.0249] {
            assert_eq!(
                h.bounds(&p, &at(s), 5e4, 1e-3),
                (f64::NEG_INFINITY, f64::INFINITY)
            );
            assert!(!h.armed());
        }
    }

    /// A toy actuator whose stroke follows the torque statically, with an
    /// offset loop that asks for ever more: the hold stops the stroke at
    /// its holding point, 3 mm inside the limit, and bounds only the
    /// outward side.
    #[test]
    fn a_stroke_driven_outward_stops_at_the_holding_point() {
        let p = StrokeHoldParams::default();
        let mut h = StrokeHold::default();
        // Negative stroke: steering positive, outward torque positive.
        let stroke_of = |torque: f64| -torque / 13.2e6 / 0.2;
        let mut torque = 0.0;
        let mut stroke = 0.0;
        for k in 0..5000 {
            let demand = 40.0 * k as f64; // 200 kN m by the end
            let (lo, hi) = h.bounds(&p, &at(stroke), demand, 1e-3);
            assert!(lo <= hi);
            assert_eq!(lo, f64::NEG_INFINITY, "only the outward side is bounded");
            torque = demand.clamp(lo, hi);
            // The actuator's lag: the stroke follows with 20 ms.
            stroke += (stroke_of(torque) - stroke) * (1e-3 / 0.02);
        }
        assert!(h.binding());
        assert!((stroke.abs() - 0.027).abs() < 1e-4, "{stroke}");
        assert!(torque < 200e3 * 0.5, "{torque}");
    }

    /// The demand falls back (the curve ends): the hold lets go.
    #[test]
    fn the_hold_lets_go_when_the_law_asks_for_less() {
        let p = StrokeHoldParams::default();
        let mut h = StrokeHold::default();
        h.bounds(&p, &at(0.0275), -1e5, 1e-3);
        assert!(h.armed());
        let mut last = (0.0, 0.0);
        for _ in 0..10 {
            last = h.bounds(&p, &at(0.020), -1e4, 1e-3);
        }
        assert!(!h.armed());
        assert_eq!(last, (f64::NEG_INFINITY, f64::INFINITY));
    }

    /// A demand that is not a number (a law fed one) while the hold is
    /// armed opens the hold instead of leaving a NaN ceiling behind.
    #[test]
    fn a_demand_that_is_not_a_number_opens_the_hold() {
        let p = StrokeHoldParams::default();
        let mut h = StrokeHold::default();
        h.bounds(&p, &at(0.0275), -1e5, 1e-3);
        assert!(h.armed());
        let open = (f64::NEG_INFINITY, f64::INFINITY);
        assert_eq!(h.bounds(&p, &at(0.0275), f64::NAN, 1e-3), open);
        assert!(!h.armed());
        // And it arms again, with a finite ceiling, on the next number.
        let (lo, hi) = h.bounds(&p, &at(0.0275), -1e5, 1e-3);
        assert!(
            h.armed() && lo.is_finite() && hi == f64::INFINITY,
            "{lo} {hi}"
        );
    }

    /// An unknown stroke bounds nothing.
    #[test]
    fn without_a_stroke_the_hold_is_open() {
        let p = StrokeHoldParams::default();
        let mut h = StrokeHold::default();
        let now = StrokeNow {
            stroke_m: f64::NAN,
            ..at(0.029)
        };
        assert_eq!(
            h.bounds(&p, &now, 1e5, 1e-3),
            (f64::NEG_INFINITY, f64::INFINITY)
        );
    }
}
