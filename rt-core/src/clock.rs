//! Time as an injected dependency.
//!
//! Every node gets the current time from the runtime that steps it; no node
//! reads the system clock. Time is integer nanoseconds of a monotonic clock
//! (CLOCK_MONOTONIC in process mode, a counter in simulation mode), so
//! samples from different processes on one PC compare without clock games.

use std::cell::Cell;

/// Nanoseconds in one millisecond.
pub const NS_PER_MS: u64 = 1_000_000;
/// Nanoseconds in one second.
pub const NS_PER_S: u64 = 1_000_000_000;

/// A monotonic clock.
///
/// Contract: `now_ns` never decreases between two calls on the same clock,
/// and never fails.
pub trait Clock {
    /// The current monotonic time in nanoseconds.
    fn now_ns(&self) -> u64;
}

/// The simulated clock: time moves only when the runtime advances it, so a
/// run is deterministic and as fast as the CPU allows.
#[derive(Debug, Default)]
pub struct SimClock {
    now_ns: Cell<u64>,
}

impl SimClock {
    /// A clock standing at `start_ns`.
    pub fn new(start_ns: u64) -> Self {
        Self {
            now_ns: Cell::new(start_ns),
        }
    }

    /// Moves the clock forward by `dt_ns`.
    pub fn advance(&self, dt_ns: u64) {
        self.now_ns.set(self.now_ns.get() + dt_ns);
    }
}

impl Clock for SimClock {
    fn now_ns(&self) -> u64 {
        self.now_ns.get()
    }
}

/// The gain of a first-order low-pass of time constant `tau_s` sampled
/// every `dt_s`, discretised exactly for a held input:
/// y += (1 - e^(-dt/τ)) (u - y). A zero time constant passes the input.
pub fn first_order_gain(tau_s: f64, dt_s: f64) -> f64 {
    if tau_s <= 0.0 {
        1.0
    } else {
        1.0 - (-dt_s / tau_s).exp()
    }
}

/// `1 - e^(-x)` kept for the last `x` it was asked for: a loop that asks
/// every sample with the same argument (a filter's time constant and
/// period) computes its exponential once, and gets the same bits as
/// computing it afresh.
#[derive(Debug, Clone, Copy)]
pub struct ExpGain {
    x: f64,
    gain: f64,
}

impl Default for ExpGain {
    fn default() -> Self {
        // NaN's bits match no argument worth keeping.
        Self {
            x: f64::NAN,
            gain: f64::NAN,
        }
    }
}

impl ExpGain {
    /// `1 - e^(-x)`.
    pub fn of(&mut self, x: f64) -> f64 {
        if x.to_bits() != self.x.to_bits() {
            self.x = x;
            self.gain = 1.0 - (-x).exp();
        }
        self.gain
    }

    /// [`first_order_gain`]`(tau_s, dt_s)`, to the bit.
    pub fn first_order(&mut self, tau_s: f64, dt_s: f64) -> f64 {
        if tau_s <= 0.0 {
            1.0
        } else {
            self.of(dt_s / tau_s)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The kept gain is the computed one to the bit, for the argument it
    /// is asked now, not the one it kept.
    #[test]
    fn a_kept_gain_is_the_computed_one_for_every_argument() {
        let mut g = ExpGain::default();
        for (tau, dt) in [
            (0.02, 1e-3),
            (0.02, 1e-3),
            (0.5, 1e-3),
            (0.0, 1e-3),
            (0.02, 1e-3),
        ] {
            assert_eq!(
                g.first_order(tau, dt).to_bits(),
                first_order_gain(tau, dt).to_bits()
            );
        }
        for x in [0.3, 0.3, 1e-9, 0.3] {
            assert_eq!(g.of(x).to_bits(), (1.0 - (-x).exp()).to_bits());
        }
    }

    #[test]
    fn first_order_gain_reaches_63_percent_in_one_time_constant() {
        let (tau, dt) = (0.002, 1e-4);
        let a = first_order_gain(tau, dt);
        let mut y = 0.0;
        for _ in 0..20 {
            y += a * (1.0 - y);
        }
        assert!((y - (1.0 - (-1.0f64).exp())).abs() < 1e-12, "{y}");
        assert_eq!(first_order_gain(0.0, dt), 1.0);
    }

    #[test]
    fn sim_clock_moves_only_when_advanced() {
        let c = SimClock::new(5);
        assert_eq!(c.now_ns(), 5);
        assert_eq!(c.now_ns(), 5);
        c.advance(NS_PER_MS);
        assert_eq!(c.now_ns(), 5 + NS_PER_MS);
    }
}
