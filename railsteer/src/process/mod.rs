//! Process mode as the app drives it: each node its own OS process under
//! a launcher. The runtime itself (executor, clock, RT set-up, timing,
//! allocation counting, domain clean-up) is `rt_core::exec`.
//!
//! - [`node`]: `railsteer node <kind>`, one node's process: its ports and
//!   backend, its schedule, its reports.
//! - [`report`]: what the nodes write into the run folder, read back.
//! - [`io`]: the `[io]` config's UDP link ends.
//! - [`launch`]: `railsteer launch`, the launcher.
//! - [`chain`]: the benchmark's baselines (a bare iceoryx2 chain, a bare
//!   sleep loop).

pub mod chain;
pub mod io;
pub mod launch;
pub mod node;
mod plan;
pub mod report;
