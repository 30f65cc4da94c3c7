//! Process mode: each node its own OS process, exchanging samples over
//! iceoryx2 on the real monotonic clock, under a launcher.
//!
//! - [`rt`]: real-time set-up and its attestation.
//! - [`alloc`]: counts what a loop allocates (nothing, is the rule).
//! - [`timing`]: latency histograms recorded off the 1 kHz path.
//! - [`clock`]: the monotonic clock and absolute-time sleeping.
//! - [`domain`]: the last process of a run removes its iceoryx2 leftovers.
//! - [`node`]: `railsteer node <kind>`, one node's process.
//! - [`launch`]: `railsteer launch`, the launcher.
//! - [`chain`]: the benchmark's baselines (a bare iceoryx2 chain, a bare
//!   sleep loop).

pub mod alloc;
pub mod chain;
pub mod clock;
pub mod domain;
pub mod io;
pub mod launch;
pub mod node;
pub mod rt;
pub mod timing;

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
