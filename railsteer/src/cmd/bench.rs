//! `railsteer bench`: the latency benchmark and its verdict against the
//! 3 Hz design; `railsteer bench-node`: one of its baseline processes.

use railsteer::bench::{self, BenchOptions};
use railsteer::process::chain::{self, ChainArgs, Role};
use std::path::PathBuf;

/// Options of `railsteer bench`.
#[derive(clap::Args)]
pub struct Args {
    /// A config file; every key left out keeps its default.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Measured time of the stack, s (each baseline runs as long).
    #[arg(long, default_value_t = 30.0, allow_negative_numbers = true)]
    duration: f64,
    /// Parent folder of the bench folder.
    #[arg(long, default_value = "runs")]
    out: PathBuf,
    /// Print summary.json to stdout instead of the report.
    #[arg(long)]
    json: bool,
}

/// Runs the bench; exit code 3 when the verdict is FAIL.
pub fn run(args: Args) -> anyhow::Result<u8> {
    let cfg = super::load_config(args.config.as_deref())?;
    let (dir, s) = bench::run(BenchOptions {
        bench: cfg.jobs.bench.clone(),
        cfg: cfg.stack,
        duration_s: args.duration,
        out: args.out,
    })?;
    if args.json {
        railsteer::outln!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        railsteer::out!("{}", bench::report(&s));
        railsteer::outln!("bench folder: {}", dir.display());
    }
    Ok(if s.verdict == "PASS" { 0 } else { 3 })
}

/// Options of `railsteer bench-node` (started by `railsteer bench`).
#[derive(clap::Args)]
pub struct NodeArgs {
    /// What the process does.
    #[arg(value_enum)]
    role: Role,
    /// The bench's effective config.
    #[arg(long)]
    config: PathBuf,
    /// Whose `[launch.<node>]` real-time set-up to take.
    #[arg(long, value_enum)]
    rt_of: super::node::KindArg,
    /// The round's iceoryx2 prefix.
    #[arg(long)]
    prefix: String,
    /// The round's folder.
    #[arg(long)]
    dir: PathBuf,
    /// File name stem of its histograms.
    #[arg(long)]
    name: String,
    /// Start of measuring, CLOCK_MONOTONIC ns.
    #[arg(long)]
    start_ns: u64,
    /// End of measuring, CLOCK_MONOTONIC ns.
    #[arg(long)]
    end_ns: u64,
    /// The bench's pid.
    #[arg(long)]
    parent_pid: u32,
}

/// Runs one baseline process.
pub fn run_node(args: NodeArgs) -> anyhow::Result<u8> {
    let cfg = super::load_config(Some(&args.config))?;
    let rt_of = args.rt_of.kind();
    let code = chain::run(&ChainArgs {
        role: args.role,
        cfg: cfg.stack,
        rt_of,
        prefix: args.prefix,
        dir: args.dir,
        name: args.name,
        start_ns: args.start_ns,
        end_ns: args.end_ns,
        parent_pid: args.parent_pid,
    })?;
    Ok(code as u8)
}
