//! The real-time runtime of process mode: one node per OS process on the
//! real monotonic clock, its loop run by the [`Executor`] on a
//! [`Schedule`]. The simulation runtime ([`crate::SimRuntime`]) is its
//! deterministic twin behind the same [`crate::Clock`] and port traits.
//!
//! - [`executor`]: the loop (periodic with a phase, or woken by an input's
//!   event with a deadline), the launcher's control, health counters, the
//!   fault plan's gate.
//! - [`clock`]: `CLOCK_MONOTONIC`, absolute sleeps, the run's epoch.
//! - [`rt`]: the real-time set-up and its attestation.
//! - [`timing`]: latency histograms recorded off the 1 kHz path.
//! - [`ports`]: subscribers that measure their hop and end-to-end age.
//! - [`alloc`]: counts what a loop allocates (nothing, is the rule).
//! - [`domain`]: the last process of a run removes its iceoryx2 leftovers.

pub mod alloc;
pub mod clock;
pub mod domain;
pub mod executor;
pub mod ports;
pub mod rt;
pub mod timing;

pub use clock::RunClock;
pub use executor::{Executor, Finished, Gate, Schedule, Wake, GAP_SLACK_NS};

/// A flag raised by SIGTERM, SIGINT or SIGHUP: every process of a run
/// handles these itself, to stop in order (iceoryx2 installs no handler
/// until its first wait, and ours are disabled).
pub fn stop_flag() -> anyhow::Result<std::sync::Arc<std::sync::atomic::AtomicBool>> {
    use anyhow::Context;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    for sig in [
        signal_hook::consts::SIGTERM,
        signal_hook::consts::SIGINT,
        signal_hook::consts::SIGHUP,
    ] {
        signal_hook::flag::register(sig, std::sync::Arc::clone(&stop))
            .context("installing signal flags")?;
    }
    Ok(stop)
}
