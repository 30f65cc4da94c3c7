//! The reference offset and the curvature it is computed from.

/// Eq. (7): the lateral offset at which a coned wheelset rolls purely,
/// y = a r0 κ / λ, with `half_gauge_m` = a, `wheel_radius_m` = r0, the
/// signed curvature κ (positive in a right-hand curve, where +y is outer)
/// and the conicity λ.
pub fn pure_rolling_offset_m(
    half_gauge_m: f64,
    wheel_radius_m: f64,
    conicity: f64,
    curvature_1pm: f64,
) -> f64 {
    half_gauge_m * wheel_radius_m * curvature_1pm / conicity
}

/// Estimates the track curvature from a bogie frame's yaw rate and the
/// vehicle speed: κ = −ω / V (the frame turns clockwise, ω < 0, in a
/// right-hand curve), smoothed by a first-order low-pass filter.
///
/// Below `min_speed_mps` the ratio is meaningless; the estimate then decays
/// to zero, which makes the reference zero: the safe, centred choice.
#[derive(Debug, Clone)]
pub struct CurvatureEstimator {
    alpha: f64,
    min_speed_mps: f64,
    estimate_1pm: f64,
}

impl CurvatureEstimator {
    /// A filter of time constant `tau_s` sampled every `dt_s`.
    pub fn new(tau_s: f64, dt_s: f64, min_speed_mps: f64) -> Self {
        assert!(tau_s >= 0.0 && dt_s > 0.0);
        Self {
            alpha: rt_core::first_order_gain(tau_s, dt_s),
            min_speed_mps,
            estimate_1pm: 0.0,
        }
    }

    /// Takes one sample; returns the filtered curvature.
    pub fn update(&mut self, yaw_rate_radps: f64, speed_mps: f64) -> f64 {
        let raw = if speed_mps >= self.min_speed_mps && yaw_rate_radps.is_finite() {
            -yaw_rate_radps / speed_mps
        } else {
            0.0
        };
        self.estimate_1pm += self.alpha * (raw - self.estimate_1pm);
        self.estimate_1pm
    }

    /// The current estimate.
    pub fn estimate_1pm(&self) -> f64 {
        self.estimate_1pm
    }

    /// Starts the filter at `curvature_1pm`.
    pub fn reset(&mut self, curvature_1pm: f64) {
        self.estimate_1pm = curvature_1pm;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq_7_gives_5_14_mm_for_the_baseline() {
        // a = 1.435 / 2, r0 = 0.43 m, λ = 0.2, R = 300 m (the paper: 5.13).
        let y = pure_rolling_offset_m(0.7175, 0.43, 0.2, 1.0 / 300.0);
        assert!((y * 1e3 - 5.142).abs() < 0.001, "{}", y * 1e3);
        assert!(pure_rolling_offset_m(0.7175, 0.43, 0.2, -1.0 / 300.0) < 0.0);
    }

    #[test]
    fn curvature_estimate_settles_on_minus_yaw_rate_over_speed() {
        let mut est = CurvatureEstimator::new(0.1, 1e-3, 2.0);
        let v = 75.0 / 3.6;
        let mut k = 0.0;
        for _ in 0..2000 {
            k = est.update(-v / 300.0, v);
        }
        assert!((k - 1.0 / 300.0).abs() < 1e-9);
        // One time constant after a step: 63 % of the way.
        let mut est = CurvatureEstimator::new(0.1, 1e-3, 2.0);
        for _ in 0..100 {
            k = est.update(-v / 300.0, v);
        }
        let frac = k * 300.0;
        assert!((frac - (1.0 - (-1.0f64).exp())).abs() < 0.01, "{frac}");
    }

    #[test]
    fn at_standstill_or_on_bad_data_the_estimate_decays_to_zero() {
        let mut est = CurvatureEstimator::new(0.01, 1e-3, 2.0);
        est.reset(1.0 / 300.0);
        for _ in 0..1000 {
            est.update(-0.1, 0.5);
        }
        assert!(est.estimate_1pm().abs() < 1e-12);
        est.reset(1.0 / 300.0);
        for _ in 0..1000 {
            est.update(f64::NAN, 20.0);
        }
        assert!(est.estimate_1pm().abs() < 1e-12);
    }
}
