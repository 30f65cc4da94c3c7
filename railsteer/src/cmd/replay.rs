//! `railsteer replay RECORDING`: rerun the controller and the supervisor on
//! a recording's sensor frames and report how their outputs differ.

use anyhow::Context;
use railsteer::config::Config;
use std::path::PathBuf;

/// Options of `railsteer replay`.
#[derive(clap::Args)]
pub struct Args {
    /// A recording (`recording.mcap` of a run folder), or a run folder.
    recording: PathBuf,
    /// Replay with this config instead of the recorded one (to check a
    /// controller or supervisor change against the recorded run).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    json: bool,
}

/// Runs the replay; exit code 3 when a recomputed command differs.
pub fn run(args: Args) -> anyhow::Result<u8> {
    let path = if args.recording.is_dir() {
        args.recording.join(stack::recording::FILE)
    } else {
        args.recording.clone()
    };
    let tape = stack::recording::read(&path)?;
    let cfg = match &args.config {
        Some(p) => Config::load(p)?,
        None => {
            let text = tape.config.as_deref().with_context(|| {
                format!(
                    "{}: no config recorded; give one with --config",
                    path.display()
                )
            })?;
            Config::parse(text, &path)?
        }
    };
    let r = railsteer::replay::replay(&cfg, &tape);
    if args.json {
        railsteer::outln!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        railsteer::out!("{}", railsteer::replay::table(&r));
    }
    Ok(if r.identical_commands() { 0 } else { 3 })
}
