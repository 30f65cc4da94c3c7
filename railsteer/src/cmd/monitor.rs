//! `railsteer monitor`: a terminal view of a running launch (ratatui), fed
//! by the launcher's live status (see `railsteer::live`): the mode and the
//! latched fault, per wheelset the offset against its reference and the
//! force, each node's missed deadlines and lost samples, and the end-to-end
//! latency. It reads the run folder's `live.sock` and nothing else, so it
//! cannot disturb the run. `q` (or Esc, or Ctrl-C) quits. With
//! `--connect`, `railsteer-remote monitor` shows a launch on another
//! computer, through its bridge.

use anyhow::{bail, Context};
use railsteer::live::{LiveStatus, SOCKET};
use railsteer::monitor::Update;
use std::io::BufRead as _;
use std::path::{Path, PathBuf};
use std::sync::mpsc;

/// Options of `railsteer monitor`.
#[derive(clap::Args)]
pub struct Args {
    /// The run folder of the running launch [default: the newest one under
    /// `runs/` that is running].
    #[arg(long, conflicts_with = "connect")]
    run: Option<PathBuf>,
    #[command(flatten)]
    remote: railsteer::remote::RemoteArgs,
}

/// The newest launch folder under `runs/` whose launcher serves a status
/// now.
fn newest_running(runs: &Path) -> anyhow::Result<PathBuf> {
    let mut found: Vec<(std::time::SystemTime, PathBuf)> = std::fs::read_dir(runs)
        .with_context(|| {
            format!(
                "reading {} (give the run folder with --run)",
                runs.display()
            )
        })?
        .flatten()
        .map(|e| e.path())
        // A launcher killed outright leaves its socket behind: only one
        // that answers is a running launch.
        .filter(|p| std::os::unix::net::UnixStream::connect(p.join(SOCKET)).is_ok())
        .filter_map(|p| Some((std::fs::metadata(p.join(SOCKET)).ok()?.modified().ok()?, p)))
        .collect();
    found.sort();
    match found.pop() {
        Some((_, p)) => Ok(p),
        None => bail!(
            "no running launch under {} (no {SOCKET} there answers); give its run folder with --run",
            runs.display()
        ),
    }
}

/// Runs `railsteer monitor`.
pub fn run(args: Args) -> anyhow::Result<u8> {
    if args.remote.connect.is_some() {
        return Err(railsteer::remote::exec("monitor", &args.remote));
    }
    let dir = match args.run {
        Some(d) => d,
        None => newest_running(Path::new("runs"))?,
    };
    let sock = dir.join(SOCKET);
    if !dir.is_dir() {
        bail!("{} is not a run folder", dir.display());
    }
    if !dir.join(railsteer::runfolder::LAUNCH_PREFIX_FILE).is_file() {
        bail!(
            "{} is not a launch's run folder (a simulation's has no live status to watch)",
            dir.display()
        );
    }
    let stream = std::os::unix::net::UnixStream::connect(&sock).with_context(|| {
        format!(
            "connecting to {} (is the launch in {} running?)",
            sock.display(),
            dir.display()
        )
    })?;
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(stream).lines() {
            let Ok(line) = line else { break };
            match serde_json::from_str::<LiveStatus>(&line) {
                Ok(s) => {
                    if tx.send(Update::Status(Box::new(s))).is_err() {
                        return;
                    }
                }
                Err(e) => tracing::warn!("a status line that does not parse: {e}"),
            }
        }
        let _ = tx.send(Update::Closed("the launcher went away".into()));
    });
    railsteer::monitor::show(&dir.display().to_string(), rx)?;
    Ok(0)
}
