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

pub mod alloc;
pub mod clock;
pub mod domain;
pub mod launch;
pub mod node;
pub mod rt;
pub mod timing;
