//! railsteer: the library behind the one binary. Subcommands are thin; the
//! work of a run (building nodes, stepping them, recording, summarising,
//! plotting) lives here so tests call it directly.

pub mod bench;
pub mod campaign;
pub mod compare;
pub mod config;
pub mod control_analysis;
pub mod design;
pub mod envelope;
pub mod faults;
pub mod graph;
pub mod hil_peer;
pub mod plot;
pub mod process;
pub mod record;
pub mod recording;
pub mod replay;
pub mod runfolder;
pub mod simrun;
pub mod summary;
