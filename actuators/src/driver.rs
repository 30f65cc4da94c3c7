//! The simulated actuator driver: a force servo with a first-order lag, a
//! force limit, a force-rate limit and the stroke end stops, that pushes
//! only while it holds a valid permit. Without one (withdrawn, or older than
//! the driver's own timeout, so a dead supervisor or a dead link ends the
//! same way) the force comes off ([`Withdrawal`]: down the rate limit, or,
//! with the power stage cut, at its electrical time constant) and the
//! mechanism is left free: the wheelset is held by the primary suspension
//! alone.

use linkage::LinkageParams;
use rt_core::param::{check_range, ParamError};
use serde::{Deserialize, Serialize};

/// The actuator's limits and dynamics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ActuatorParams {
    /// Largest force either way.
    pub force_limit_n: f64,
    /// Largest rate of change of the force.
    pub force_rate_limit_n_per_s: f64,
    /// Time constant of the force servo's first-order lag.
    pub lag_s: f64,
    /// A permit not heard again for this long counts as withdrawn.
    pub permit_timeout_ms: f64,
    /// How a withdrawn permit takes the force off.
    pub withdrawal: Withdrawal,
    /// With `withdrawal = "torque-off"`: the time constant the force decays
    /// with once the power stage is cut (the motor current's L/R, about a
    /// millisecond for a servo motor whose current decays into its DC link).
    pub torque_off_s: f64,
    /// The steering linkage each actuator drives.
    pub linkage: LinkageParams,
}

/// How a withdrawn permit takes an actuator's force off.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Withdrawal {
    /// The drive ramps its force down its rate limit (a controlled stop:
    /// 6.3 ms from a curving force of 12.6 kN at 2 kN/ms). The drive's own
    /// electronics do it, so a runaway drive's too, as modelled.
    #[default]
    Ramp,
    /// The permit cuts the drive's power stage (Safe Torque Off, IEC
    /// 61800-5-2): the force decays with `torque-off-s`, whatever the
    /// drive's electronics do (4.1 time constants from 12.6 kN to 1 % of
    /// 20 kN).
    TorqueOff,
}

impl Default for ActuatorParams {
    fn default() -> Self {
        Self {
            force_limit_n: 20e3,
            force_rate_limit_n_per_s: 2e6,
            lag_s: 0.002,
            // A dead supervisor must end in passive within the 20 ms
            // detection budget: 15 ms, plus the age of the last permit and
            // the driver's own wake-up (in process mode the driver shares a
            // CPU with the supervisor, so a stall of that vCPU stops both).
            permit_timeout_ms: 15.0,
            withdrawal: Withdrawal::Ramp,
            torque_off_s: 0.001,
            linkage: LinkageParams::default(),
        }
    }
}

impl ActuatorParams {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |n: &str| format!("{prefix}.{n}");
        check_range(&k("force-limit-n"), self.force_limit_n, 1.0, 1e6)?;
        check_range(
            &k("force-rate-limit-n-per-s"),
            self.force_rate_limit_n_per_s,
            1e3,
            1e10,
        )?;
        check_range(&k("lag-s"), self.lag_s, 0.0, 1.0)?;
        check_range(
            &k("permit-timeout-ms"),
            self.permit_timeout_ms,
            1.0,
            10_000.0,
        )?;
        check_range(&k("torque-off-s"), self.torque_off_s, 1e-5, 1.0)?;
        self.linkage.validate(&k("linkage"))
    }

    /// How long a withdrawn drive takes from `from_n` to below `floor_n`
    /// (either sign), s.
    pub fn time_to_fall_s(&self, from_n: f64, floor_n: f64) -> f64 {
        let (from, floor) = (from_n.abs(), floor_n.abs());
        if from <= floor {
            return 0.0;
        }
        match self.withdrawal {
            Withdrawal::Ramp => (from - floor) / self.force_rate_limit_n_per_s,
            Withdrawal::TorqueOff => self.torque_off_s * (from / floor).ln(),
        }
    }
}

/// One actuator's force servo.
#[derive(Debug, Clone)]
pub struct ForceServo {
    p: ActuatorParams,
    stroke_limit_m: f64,
    dt_s: f64,
    alpha: f64,
    /// With the power stage cut, the share of the force a step takes off,
    /// 1 - e^(-dt/τ), kept for its argument.
    torque_off_gain: rt_core::ExpGain,
    lagged_n: f64,
    force_n: f64,
}

impl ForceServo {
    /// A servo stepped every `dt_s`, with end stops at ±`stroke_limit_m`.
    pub fn new(p: ActuatorParams, stroke_limit_m: f64, dt_s: f64) -> Self {
        Self {
            alpha: rt_core::first_order_gain(p.lag_s, dt_s),
            torque_off_gain: rt_core::ExpGain::default(),
            p,
            stroke_limit_m,
            dt_s,
            lagged_n: 0.0,
            force_n: 0.0,
        }
    }

    /// The same servo, applying `force_n` now (settled there).
    pub fn starting_at(mut self, force_n: f64) -> Self {
        self.lagged_n = force_n;
        self.force_n = force_n;
        self
    }

    /// The force applied now.
    pub fn force_n(&self) -> f64 {
        self.force_n
    }

    /// One step of its nominal period towards `demand_n` (ignored without
    /// `permitted`), at the present `stroke_m`; returns the applied force.
    pub fn step(&mut self, demand_n: f64, permitted: bool, stroke_m: f64) -> f64 {
        self.step_over(demand_n, permitted, stroke_m, self.dt_s)
    }

    /// One step covering `dt_s` of real time (a driver woken late still
    /// ramps down at its rate per second, not per step).
    pub fn step_over(&mut self, demand_n: f64, permitted: bool, stroke_m: f64, dt_s: f64) -> f64 {
        let limit = self.p.force_limit_n;
        let mut target = if permitted && demand_n.is_finite() {
            demand_n.clamp(-limit, limit)
        } else {
            0.0
        };
        // At an end stop the actuator does not push further into it.
        if (stroke_m >= self.stroke_limit_m && target > 0.0)
            || (stroke_m <= -self.stroke_limit_m && target < 0.0)
        {
            target = 0.0;
        }
        let alpha = if dt_s == self.dt_s {
            self.alpha
        } else {
            rt_core::first_order_gain(self.p.lag_s, dt_s)
        };
        self.lagged_n += alpha * (target - self.lagged_n);
        if !permitted {
            // Withdrawing: no lag to wait for, straight down the rate
            // limit, or the power stage off.
            self.lagged_n = 0.0;
            if self.p.withdrawal == Withdrawal::TorqueOff {
                let off = self.torque_off_gain.first_order(self.p.torque_off_s, dt_s);
                self.force_n -= off * self.force_n;
                return self.force_n;
            }
        }
        let max_step = self.p.force_rate_limit_n_per_s * dt_s;
        self.force_n += (self.lagged_n - self.force_n).clamp(-max_step, max_step);
        self.force_n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn servo() -> ForceServo {
        ForceServo::new(ActuatorParams::default(), 0.03, 1e-3)
    }

    #[test]
    fn follows_a_step_with_a_first_order_lag_and_rate_limit() {
        let mut s = servo();
        // 10 kN demand: the lag's first step is 1 - e^(-1/2) = 39 % of it,
        // capped by 2 MN/s * 1 ms = 2 kN.
        assert!((s.step(10e3, true, 0.0) - 2e3).abs() < 1e-9);
        for _ in 0..100 {
            s.step(10e3, true, 0.0);
        }
        assert!((s.force_n() - 10e3).abs() < 1.0);
        // Limited to 20 kN.
        for _ in 0..100 {
            s.step(1e9, true, 0.0);
        }
        assert!((s.force_n() - 20e3).abs() < 1e-6);
    }

    #[test]
    fn without_permit_the_force_ramps_to_zero_at_the_rate_limit() {
        let mut s = servo();
        for _ in 0..100 {
            s.step(20e3, true, 0.0);
        }
        // 20 kN at 2 kN per ms: ten ticks to zero, and it stays there.
        for k in 1..=10 {
            let f = s.step(20e3, false, 0.0);
            assert!((f - (20e3 - 2e3 * k as f64)).abs() < 1e-6, "tick {k}: {f}");
        }
        assert_eq!(s.step(20e3, false, 0.0), 0.0);
    }

    /// With the power stage cut (`torque-off`), the force decays with its
    /// time constant, faster than down the rate limit, and a permit given
    /// again ramps it up as before; `time_to_fall_s` says the same.
    #[test]
    fn with_torque_off_the_force_decays_at_its_time_constant() {
        let p = ActuatorParams {
            withdrawal: Withdrawal::TorqueOff,
            torque_off_s: 1e-3,
            ..ActuatorParams::default()
        };
        let mut s = ForceServo::new(p.clone(), 0.03, 1e-3);
        for _ in 0..100 {
            s.step(12.6e3, true, 0.0);
        }
        // A runaway's force from 12.6 kN to below 1 % of 20 kN: 5 ticks
        // (4.1 time constants), against 7 down the rate limit.
        let ticks = (1..=20)
            .find(|_| s.step(12.6e3, false, 0.0) < 200.0)
            .unwrap();
        assert_eq!(ticks, 5);
        assert!((s.force_n() - 12.6e3 * (-5.0f64).exp()).abs() < 1e-6);
        assert!((p.time_to_fall_s(12.6e3, 200.0) - 4.143e-3).abs() < 1e-6);
        let ramp = ActuatorParams::default();
        assert!((ramp.time_to_fall_s(-12.6e3, 200.0) - 6.2e-3).abs() < 1e-9);
        assert_eq!(ramp.time_to_fall_s(150.0, 200.0), 0.0);
        // Permitted again: up through the lag, within the rate limit.
        let before = s.force_n();
        let f = s.step(12.6e3, true, 0.0);
        assert!(f > before && f - before <= 2e3 + 1e-9, "{before} to {f}");
    }

    #[test]
    fn does_not_push_into_an_end_stop_or_on_nan() {
        let mut s = servo();
        for _ in 0..100 {
            s.step(5e3, true, 0.031);
        }
        assert_eq!(s.force_n(), 0.0);
        for _ in 0..100 {
            s.step(-5e3, true, 0.031);
        }
        assert!(
            s.force_n() < -4.9e3,
            "pulling away from the stop is allowed"
        );
        let mut s = servo();
        for _ in 0..100 {
            s.step(f64::NAN, true, 0.0);
        }
        assert_eq!(s.force_n(), 0.0);
    }
}
