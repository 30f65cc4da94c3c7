//! The real clock of process mode: `CLOCK_MONOTONIC`, shared by every
//! process on the machine, so times stamped in one node compare with
//! times read in another.

use nix::sys::time::TimeSpec;
use nix::time::{clock_gettime, clock_nanosleep, ClockId, ClockNanosleepFlags};

/// Nanoseconds of `CLOCK_MONOTONIC`.
#[allow(clippy::disallowed_methods)] // The real clock itself.
pub fn monotonic_ns() -> u64 {
    // clock_gettime on CLOCK_MONOTONIC cannot fail on Linux (the clock
    // always exists and the pointer is valid); 0 is never returned in
    // practice and would only read as "very late".
    clock_gettime(ClockId::CLOCK_MONOTONIC)
        .map(|t| t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64)
        .unwrap_or(0)
}

/// Sleeps until the absolute monotonic time `at_ns` (`TIMER_ABSTIME`, so a
/// late wake-up never shifts the next one). A signal ends the sleep early;
/// the caller's loop checks its stop flag and sleeps again.
#[allow(clippy::disallowed_methods)] // The real clock itself.
pub fn sleep_until(at_ns: u64) {
    let t = TimeSpec::new(
        (at_ns / 1_000_000_000) as i64,
        (at_ns % 1_000_000_000) as i64,
    );
    let _ = clock_nanosleep(
        ClockId::CLOCK_MONOTONIC,
        ClockNanosleepFlags::TIMER_ABSTIME,
        &t,
    );
}

/// Time of one run: nanoseconds since the launcher's epoch, the common
/// zero of every node of the run.
#[derive(Debug, Clone, Copy)]
pub struct RunClock {
    epoch_ns: u64,
}

impl RunClock {
    /// A clock whose zero is the monotonic instant `epoch_ns`.
    pub fn new(epoch_ns: u64) -> Self {
        Self { epoch_ns }
    }

    /// The run's zero on `CLOCK_MONOTONIC`.
    pub fn epoch_ns(&self) -> u64 {
        self.epoch_ns
    }

    /// Now, in run time.
    pub fn now(&self) -> u64 {
        monotonic_ns().saturating_sub(self.epoch_ns)
    }

    /// Sleeps until run time `at_ns`.
    pub fn sleep_until(&self, at_ns: u64) {
        sleep_until(self.epoch_ns + at_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_absolute_sleep_ends_at_or_after_its_instant() {
        let c = RunClock::new(monotonic_ns());
        let t0 = c.now();
        c.sleep_until(t0 + 2_000_000);
        // Logical order only: never earlier than asked (no upper bound is
        // asserted on this machine).
        assert!(c.now() >= t0 + 2_000_000);
        // An instant in the past returns at once and does not panic.
        c.sleep_until(0);
    }
}
