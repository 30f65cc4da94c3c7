//! What the two-degree-of-freedom law knows of the plant it steers: each
//! wheelset's lateral offset response to its own yaw torque, as a
//! low-order model scheduled on speed.
//!
//! The model is design data, identified offline from the linearised
//! vehicle (the `railsteer` crate fits it, at straight track, with the
//! other wheelsets' actuators passive), not simulator state:
//!
//! ```text
//!            y(s)          1 + s/z
//!  P(s) = ------- = G0 ---------------------------
//!            T(s)       1 + 2ζ s/ωn + s²/ωn²
//! ```
//!
//! G0 is the DC gain (m of offset per N m of torque), ωn the kinematic
//! mode of the wheelset on its primary yaw stiffness (it grows with speed
//! and with the square root of conicity), ζ its damping, and z a zero that
//! stands for what the second-order shape misses above the mode: the
//! bogie frame, on which the torque reacts, yaws the other way and so
//! the true plant has a right-half-plane zero there. A feed-forward can
//! only invert the minimum-phase part: the model carries the zero's
//! magnitude (its mirror image, in the left half-plane) and leaves its
//! phase to the feedback.

use rt_core::msg::WHEELSETS;

/// The number of speeds the model is tabulated at.
pub const MODEL_SPEEDS: usize = 12;

/// The model at one speed, for one wheelset position.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ModelPoint {
    /// G0, m per N m.
    pub dc_gain_m_per_n_m: f64,
    /// ωn, rad/s.
    pub natural_rad_s: f64,
    /// ζ.
    pub damping: f64,
    /// z, rad/s.
    pub zero_rad_s: f64,
}

impl ModelPoint {
    /// Whether every figure is finite and positive (a usable model).
    pub fn is_valid(&self) -> bool {
        [
            self.dc_gain_m_per_n_m,
            self.natural_rad_s,
            self.damping,
            self.zero_rad_s,
        ]
        .iter()
        .all(|x| x.is_finite() && *x > 0.0)
    }

    fn lerp(&self, o: &ModelPoint, x: f64) -> ModelPoint {
        let l = |a: f64, b: f64| a + (b - a) * x;
        ModelPoint {
            dc_gain_m_per_n_m: l(self.dc_gain_m_per_n_m, o.dc_gain_m_per_n_m),
            natural_rad_s: l(self.natural_rad_s, o.natural_rad_s),
            damping: l(self.damping, o.damping),
            zero_rad_s: l(self.zero_rad_s, o.zero_rad_s),
        }
    }
}

/// The model tabulated over speed, for a bogie's leading and trailing
/// wheelset (the two bogies alike), with the bogie's static decoupler.
///
/// The two wheelsets of a bogie are coupled through its frame, on which
/// their torques react: at low conicity the trailing wheelset moves more
/// under the leading one's torque than under its own, and two independent
/// integrators fight each other. The law's feedback therefore computes one
/// virtual torque per wheelset and applies them through the decoupler
/// D = G(0)⁻¹ diag G(0) (G(0) the bogie's 2 × 2 DC gain from torques to
/// offsets): at DC each virtual torque then moves its own wheelset only, by
/// the diagonal gain. (Near the kinematic mode the coupling is dynamic, and
/// a static decoupler in the feed-forward path would make it worse: the
/// feed-forward acts on each wheelset's own actuator.) The model points
/// describe each wheelset's response to its own torque.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SteeringModel {
    /// Ascending speeds, m/s.
    pub speeds_mps: [f64; MODEL_SPEEDS],
    /// Per speed: the leading wheelset's model, then the trailing one's.
    pub points: [[ModelPoint; 2]; MODEL_SPEEDS],
    /// D: the torque on the bogie's wheelset `row` (0 leading, 1
    /// trailing) per unit of the virtual torque of wheelset `column`.
    pub decoupler: [[f64; 2]; 2],
}

impl SteeringModel {
    /// The same model at every speed (for tests and hand-made designs).
    pub fn uniform(leading: ModelPoint, trailing: ModelPoint) -> Self {
        Self {
            speeds_mps: std::array::from_fn(|k| 1.0 + k as f64),
            points: [[leading, trailing]; MODEL_SPEEDS],
            decoupler: [[1.0, 0.0], [0.0, 1.0]],
        }
    }

    /// The physical torque on wheelset `w` for the virtual torques `v` of
    /// all four.
    pub fn mix(&self, w: usize, v: &[f64; WHEELSETS]) -> f64 {
        let first = w - w % 2;
        let row = &self.decoupler[w % 2];
        row[0] * v[first] + row[1] * v[first + 1]
    }

    /// Whether the table is usable: ascending speeds, every point valid.
    pub fn is_valid(&self) -> bool {
        self.speeds_mps.windows(2).all(|w| w[1] > w[0])
            && self.points.iter().flatten().all(ModelPoint::is_valid)
            && self.decoupler.iter().flatten().all(|x| x.is_finite())
    }

    /// Wheelset `w`'s model at `speed_mps`, interpolated linearly between
    /// the tabulated speeds and held at the ends.
    pub fn at(&self, w: usize, speed_mps: f64) -> ModelPoint {
        debug_assert!(w < WHEELSETS);
        let pos = w % 2;
        let s = &self.speeds_mps;
        // Below the table, and a NaN speed: the lowest speed's model.
        if speed_mps.is_nan() || speed_mps <= s[0] {
            return self.points[0][pos];
        }
        for k in 1..MODEL_SPEEDS {
            if speed_mps <= s[k] {
                let x = (speed_mps - s[k - 1]) / (s[k] - s[k - 1]);
                return self.points[k - 1][pos].lerp(&self.points[k][pos], x);
            }
        }
        self.points[MODEL_SPEEDS - 1][pos]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(g: f64) -> ModelPoint {
        ModelPoint {
            dc_gain_m_per_n_m: g,
            natural_rad_s: 10.0 * g,
            damping: 0.3,
            zero_rad_s: 50.0,
        }
    }

    #[test]
    fn the_model_is_interpolated_over_speed_and_held_at_the_ends() {
        let mut m = SteeringModel::uniform(p(1.0), p(2.0));
        for k in 0..MODEL_SPEEDS {
            m.points[k] = [p(k as f64 + 1.0), p(10.0 * (k as f64 + 1.0))];
        }
        assert!(m.is_valid());
        // Speeds 1, 2, 3, ... m/s.
        assert_eq!(m.at(0, 2.5).dc_gain_m_per_n_m, 2.5);
        assert_eq!(m.at(3, 2.5).dc_gain_m_per_n_m, 25.0);
        assert_eq!(m.at(2, 0.0), p(1.0));
        assert_eq!(m.at(0, f64::NAN), p(1.0));
        assert_eq!(m.at(0, 1e3), p(12.0));
        // Identity decoupler: each wheelset gets its own virtual torque.
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!([m.mix(0, &v), m.mix(1, &v), m.mix(2, &v), m.mix(3, &v)], v);
        m.decoupler = [[0.5, 0.25], [-1.0, 2.0]];
        assert_eq!(m.mix(2, &v), 0.5 * 3.0 + 0.25 * 4.0);
        assert_eq!(m.mix(1, &v), -1.0 + 4.0);
        m.points[3][1].damping = 0.0;
        assert!(!m.is_valid());
        assert!(!SteeringModel::default().is_valid());
    }
}
