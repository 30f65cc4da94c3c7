//! `railsteer reset`: clear the latched faults of a running launch, on this
//! machine (`--run`) or through its bridge (`--connect`).

use railsteer::remote::RemoteArgs;

/// Options of `railsteer reset`.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("where").required(true).args(["run", "connect"])))]
pub struct Args {
    /// The run folder of the running launch (it names the run's prefix).
    #[arg(long)]
    run: Option<std::path::PathBuf>,
    #[command(flatten)]
    remote: RemoteArgs,
}

/// Sends one reset request to the supervisor of the launch running in
/// `--run` (or, with `--connect`, asks its bridge to), and reports the mode
/// it answers with.
pub fn run(args: Args) -> anyhow::Result<u8> {
    let Some(run) = args.run else {
        return Err(railsteer::remote::exec("reset", &args.remote));
    };
    let mode = railsteer::reset::request(&run)?;
    railsteer::outln!("supervisor mode after the reset: {mode}");
    Ok(0)
}
