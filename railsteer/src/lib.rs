//! railsteer: the library behind the one binary. The stack itself (config,
//! graph, simulation runtime, node processes, faults, the run's record) is
//! the `stack` crate; this is what drives it: the launcher, the jobs
//! (compare, fault campaigns, benchmark, envelope, replay, the HIL peer)
//! and the run folder with its summary and plots, as library code so tests
//! call it directly.

pub mod bench;
pub mod campaign;
pub mod compare;
pub mod config;
pub mod envelope;
pub mod hil_peer;
pub mod host;
pub mod live;
pub mod monitor;
pub mod plot;
pub mod process;
pub mod remote;
pub mod replay;
pub mod reset;
pub mod runfolder;
pub mod summary;
