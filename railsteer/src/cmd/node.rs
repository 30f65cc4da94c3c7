//! `railsteer node <kind>`: one node of a launch (started by the launcher,
//! not by hand).

use railsteer::config::Config;
use rt_core::NodeKind;
use stack::node::{run as run_node, NodeArgs};

/// The node kinds, as typed.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum KindArg {
    /// The simulated vehicle.
    Plant,
    /// The sensors.
    Sensors,
    /// The supervisor.
    Supervisor,
    /// The actuator drivers.
    Actuators,
    /// The controller.
    Controller,
}

impl KindArg {
    /// The node kind.
    pub fn kind(self) -> NodeKind {
        match self {
            KindArg::Plant => NodeKind::Plant,
            KindArg::Sensors => NodeKind::Sensors,
            KindArg::Supervisor => NodeKind::Supervisor,
            KindArg::Actuators => NodeKind::Actuators,
            KindArg::Controller => NodeKind::Controller,
        }
    }
}

/// Options of `railsteer node`.
#[derive(clap::Args)]
pub struct Args {
    /// Which node.
    #[arg(value_enum)]
    kind: KindArg,
    /// The run's effective config.
    #[arg(long)]
    config: std::path::PathBuf,
    /// The run's iceoryx2 prefix.
    #[arg(long)]
    prefix: String,
    /// The run's zero, CLOCK_MONOTONIC nanoseconds.
    #[arg(long)]
    epoch_ns: u64,
    /// The run folder.
    #[arg(long)]
    dir: std::path::PathBuf,
    /// The launcher's pid.
    #[arg(long)]
    launcher_pid: u32,
    /// The run's fault plan (injection enabled).
    #[arg(long)]
    faults: Option<std::path::PathBuf>,
}

/// Runs one node; returns its exit code.
pub fn run(args: Args) -> anyhow::Result<u8> {
    let kind = args.kind.kind();
    let code = run_node(&NodeArgs {
        kind,
        cfg: Config::load(&args.config)?.stack,
        prefix: args.prefix,
        epoch_ns: args.epoch_ns,
        dir: args.dir,
        launcher_pid: args.launcher_pid,
        faults: args.faults,
    })?;
    Ok(code as u8)
}
