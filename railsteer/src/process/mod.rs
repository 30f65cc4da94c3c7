//! Process mode as the app drives it: each node its own OS process
//! (`stack::node`) under a launcher. The runtime itself (executor, clock,
//! RT set-up, timing, allocation counting, domain clean-up) is
//! `rt_core::exec`.
//!
//! - [`launch`]: `railsteer launch`, the launcher.
//! - [`chain`]: the benchmark's baselines (a bare iceoryx2 chain, a bare
//!   sleep loop).

pub mod chain;
pub mod launch;
