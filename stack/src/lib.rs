//! The stack assembled from its crates: what a run of railsteer is, with
//! no command line around it.
//!
//! - [`config`]: the stack's config sections, parsed and range-checked.
//! - [`graph`]: the node set wired once, on a transport (in-process topics
//!   or iceoryx2) and a backend, with the fault tap on published samples.
//! - [`simrun`]: the simulation runtime, the deterministic twin of process
//!   mode on the same graph.
//! - [`node`]: one node as its own OS process (`railsteer node <kind>`): its
//!   ports, backend, schedule on `rt_core::exec` and reports.
//! - [`faults`]: fault plans and their injection.
//! - [`monitor`]: the command monitor, the controller's computation done
//!   again in the supervisor's process for the supervisor to compare.
//! - [`record`]: the time series a run records, one row builder.
//! - [`recording`]: a simulation run's every sample into a `tape`
//!   recording.
//! - [`design`], [`control_analysis`]: the steering model the two-dof law
//!   is designed on, and the closed loop linearised.

pub mod config;
pub mod control_analysis;
pub mod design;
pub mod faults;
pub mod graph;
pub mod monitor;
pub mod node;
pub mod parts;
pub mod record;
pub mod recording;
pub mod simrun;
