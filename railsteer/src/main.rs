//! `railsteer`: one binary, one subcommand per job. Each subcommand lives in
//! its own file under `cmd/` and is a thin layer over the library.

mod cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Counts what a node's loop allocates; each launch reports the count.
#[global_allocator]
static ALLOCATOR: rt_core::exec::alloc::CountingAllocator = rt_core::exec::alloc::CountingAllocator;

/// railsteer: the active steering bogie, simulated, launched and measured.
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the paper's scenario (or your config's) in simulation mode and
    /// write a run folder.
    Sim(cmd::sim::Args),
    /// Run the conventional and the active vehicle on one scenario and
    /// compare them (wear reduction per wheel, figures with both).
    Compare(cmd::compare::Args),
    /// Analyse the vehicle model.
    #[command(subcommand)]
    Analyze(cmd::analyze::Analysis),
    /// Show the configuration.
    #[command(subcommand)]
    Config(cmd::config::ConfigCommand),
    /// Run the process set (plant, sensors, supervisor, actuators,
    /// controller) over iceoryx2 on the real clock, with real-time
    /// scheduling, and write a run folder.
    Launch(cmd::launch::Args),
    /// A terminal view of a running launch: mode and faults, offsets
    /// against references, forces, each node's misses, end-to-end latency
    /// (`q` quits).
    Monitor(cmd::monitor::Args),
    /// Clear the latched faults of a running launch (the supervisor re-arms
    /// after a healthy interval).
    Reset(cmd::reset::Args),
    /// Fault injection: the built-in campaign.
    #[command(subcommand)]
    Faults(cmd::faults::FaultsCommand),
    /// Combine the slices of a sharded campaign or envelope (`--shard I/N`)
    /// into the report of one unsharded run, bit for bit.
    Merge(cmd::merge::Args),
    /// Benchmark the loop's latency against the 3 Hz design: the stack
    /// alternated with a bare iceoryx2 chain and a bare sleep loop, and a
    /// verdict from the linearised loop.
    Bench(cmd::bench::Args),
    /// One baseline process of a bench (the bench starts these).
    #[command(hide = true)]
    BenchNode(cmd::bench::NodeArgs),
    /// The vehicle behind a UDP I/O link (plant, sensor hardware, actuator
    /// servos), as a HIL simulator: for a launch with `io.backend = "udp"`.
    HilPeer(cmd::hil_peer::Args),
    /// Rerun the controller and the supervisor on a recording's sensor
    /// frames and report how the commands differ from the recorded ones.
    Replay(cmd::replay::Args),
    /// One node of a launch (the launcher starts these).
    #[command(hide = true)]
    Node(cmd::node::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Logs to stderr; `RUST_LOG` chooses the level (default: info).
    railsteer::init_logging("info");
    let result = match cli.command {
        Command::Sim(args) => cmd::sim::run(args),
        Command::Compare(args) => cmd::compare::run(args),
        Command::Analyze(a) => cmd::analyze::run(a),
        Command::Config(c) => cmd::config::run(c).map(|()| 0),
        Command::Launch(args) => cmd::launch::run(args),
        Command::Node(args) => cmd::node::run(args),
        Command::Faults(c) => cmd::faults::run(c),
        Command::Merge(args) => cmd::merge::run(args),
        Command::Reset(args) => cmd::reset::run(args),
        Command::Monitor(args) => cmd::monitor::run(args),
        Command::Bench(args) => cmd::bench::run(args),
        Command::Replay(args) => cmd::replay::run(args),
        Command::HilPeer(args) => cmd::hil_peer::run(args),
        Command::BenchNode(args) => cmd::bench::run_node(args),
    };
    match result {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            railsteer::errln!("railsteer: error: {e:#}");
            ExitCode::from(cmd::exit_code(&e))
        }
    }
}
