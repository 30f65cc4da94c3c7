//! A discrete PID with a filtered derivative, output limits and anti-windup.
//!
//! u = P e + I ∫e dt + D ė_f, where ė_f is the error's rate through a
//! first-order filter of time constant `derivative_filter_s` (a pure
//! derivative would amplify sensor noise by 1/dt). The integral is frozen
//! while the output is saturated in the direction the error would push it
//! further (conditional integration), so the loop recovers from saturation
//! without overshoot caused by windup. The gains of the paper read as N m of
//! wheelset yaw torque per m of offset error (baseline notes).

use serde::{Deserialize, Serialize};

/// The gains and limits of one PID.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct PidGains {
    /// Proportional gain, N m per m (paper: 1e7).
    pub p: f64,
    /// Integral gain, N m per m s (paper: 2e6).
    pub i: f64,
    /// Derivative gain, N m s per m (paper: 4.3e6).
    pub d: f64,
    /// Time constant of the derivative's low-pass filter.
    pub derivative_filter_s: f64,
    /// Output limit either side of zero, N m.
    pub output_limit: f64,
    /// Differentiate the measurement (true) instead of the error (false,
    /// the textbook and the paper's form). On the measurement, the
    /// derivative does not see the reference move: no kick when it steps,
    /// and no path from the reference's own estimator into the D term.
    pub derivative_on_measurement: bool,
}

impl Default for PidGains {
    fn default() -> Self {
        Self {
            p: 1e7,
            i: 2e6,
            d: 4.3e6,
            // The paper gives no derivative filter; one sample (1 ms) is the
            // least filtering that means anything at 1 kHz.
            derivative_filter_s: 0.001,
            output_limit: 80e3,
            derivative_on_measurement: false,
        }
    }
}

/// The controller's state.
#[derive(Debug, Clone)]
pub struct Pid {
    g: PidGains,
    dt_s: f64,
    integral: f64,
    last_error: f64,
    rate_filtered: f64,
    primed: bool,
}

impl Pid {
    /// A PID sampled every `dt_s`.
    pub fn new(gains: PidGains, dt_s: f64) -> Self {
        assert!(dt_s > 0.0 && gains.output_limit >= 0.0);
        Self {
            g: gains,
            dt_s,
            integral: 0.0,
            last_error: 0.0,
            rate_filtered: 0.0,
            primed: false,
        }
    }

    /// The gains.
    pub fn gains(&self) -> &PidGains {
        &self.g
    }

    /// Forgets the past, for a bumpless start: the first update after a
    /// reset has no derivative kick, and the integral starts at `integral`
    /// (in N m, the integral term's output).
    pub fn reset(&mut self, integral_n_m: f64) {
        self.integral = integral_n_m;
        self.rate_filtered = 0.0;
        self.primed = false;
    }

    /// The integral term's present output.
    pub fn integral_n_m(&self) -> f64 {
        self.integral
    }

    /// One sample: the error (reference minus measurement) and a
    /// feed-forward added before the limit; returns the limited output.
    /// The derivative acts on the error.
    pub fn update(&mut self, error: f64, feedforward: f64) -> f64 {
        self.update_with(error, error, feedforward)
    }

    /// One sample with the quantity to differentiate given apart: the error
    /// itself, or minus the measurement (derivative on measurement), as the
    /// gains' `derivative_on_measurement` says the caller should pass.
    pub fn update_with(&mut self, error: f64, derivative_input: f64, feedforward: f64) -> f64 {
        let rate = if self.primed {
            (derivative_input - self.last_error) / self.dt_s
        } else {
            0.0
        };
        self.primed = true;
        self.last_error = derivative_input;
        let alpha = rt_core::first_order_gain(self.g.derivative_filter_s, self.dt_s);
        self.rate_filtered += alpha * (rate - self.rate_filtered);
        let unlimited_without_i = self.g.p * error + self.g.d * self.rate_filtered + feedforward;
        let candidate = self.integral + self.g.i * error * self.dt_s;
        let limit = self.g.output_limit;
        let out_with = unlimited_without_i + candidate;
        // Conditional integration: accept the new integral unless it drives
        // an already saturated output further into its limit.
        let saturating = (out_with > limit && error > 0.0) || (out_with < -limit && error < 0.0);
        if !saturating {
            self.integral = candidate;
        }
        (unlimited_without_i + self.integral).clamp(-limit, limit)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> PidGains {
        PidGains {
            p: 2.0,
            i: 1.0,
            d: 0.5,
            derivative_filter_s: 0.0,
            output_limit: 100.0,
            derivative_on_measurement: false,
        }
    }

    #[test]
    fn derivative_on_measurement_ignores_a_reference_step() {
        let mut pid = Pid::new(
            PidGains {
                p: 0.0,
                i: 0.0,
                ..gains()
            },
            0.01,
        );
        // Measurement steady at 0, reference steps 0 -> 1: the error-based
        // derivative kicks, the measurement-based one does not.
        pid.update_with(0.0, -0.0, 0.0);
        assert_eq!(pid.update_with(1.0, -0.0, 0.0), 0.0);
        let mut kick = Pid::new(
            PidGains {
                p: 0.0,
                i: 0.0,
                ..gains()
            },
            0.01,
        );
        kick.update(0.0, 0.0);
        assert!((kick.update(1.0, 0.0) - 50.0).abs() < 1e-9);
    }

    #[test]
    fn proportional_and_integral_terms_add_up() {
        let mut pid = Pid::new(gains(), 0.01);
        // Constant error 1: P gives 2, I grows by 0.01 per sample, the
        // first sample has no derivative.
        let u1 = pid.update(1.0, 0.0);
        assert!((u1 - (2.0 + 0.01)).abs() < 1e-12);
        for _ in 0..99 {
            pid.update(1.0, 0.0);
        }
        assert!((pid.integral_n_m() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn derivative_responds_to_a_ramp_and_its_filter_smooths_a_step() {
        let mut pid = Pid::new(
            PidGains {
                p: 0.0,
                i: 0.0,
                ..gains()
            },
            0.01,
        );
        pid.update(0.0, 0.0);
        // Ramp of 1 per second: D term 0.5.
        let u = pid.update(0.01, 0.0);
        assert!((u - 0.5).abs() < 1e-9, "{u}");
        // With a filter of 0.09 s at dt 0.01 s, a step's first derivative
        // sample is 1 - e^(-1/9) of the unfiltered one.
        let mut f = Pid::new(
            PidGains {
                p: 0.0,
                i: 0.0,
                derivative_filter_s: 0.09,
                ..gains()
            },
            0.01,
        );
        f.update(0.0, 0.0);
        let u = f.update(0.001, 0.0);
        assert!(
            (u - 0.5 * 0.1 * (1.0 - (-1.0f64 / 9.0).exp())).abs() < 1e-12,
            "{u}"
        );
    }

    #[test]
    fn output_is_limited_and_the_integral_does_not_wind_up() {
        let mut pid = Pid::new(gains(), 0.01);
        for _ in 0..10_000 {
            assert!(pid.update(1000.0, 0.0).abs() <= 100.0);
        }
        // Saturated by P alone: the integral stayed where it was (zero).
        assert_eq!(pid.integral_n_m(), 0.0);
        // The error reverses: the output leaves the limit at once.
        let u = pid.update(-1.0, 0.0);
        assert!(u < 0.0, "{u}");
    }

    #[test]
    fn reset_is_bumpless() {
        let mut pid = Pid::new(gains(), 0.01);
        for _ in 0..50 {
            pid.update(5.0, 0.0);
        }
        pid.reset(3.0);
        // No derivative kick from the jump 5 -> 0.2; output is P e + I.
        let u = pid.update(0.2, 0.0);
        assert!((u - (0.4 + 3.0 + 0.2 * 0.01)).abs() < 1e-12, "{u}");
    }
}
