//! The Zenoh bridge beside a launch (`[bridge]`): `railsteer-remote
//! bridge`, a child outside the real-time set. The launcher feeds it from
//! its recorder (never from the nodes' services): a bounded hand-off to a
//! thread of the launcher that keeps each topic at `bridge.rate-hz`, turns
//! each change of the supervisor's mode or fault into a log entry, and
//! writes the lines to the bridge's stdin. A bridge that stalls fills the
//! pipe, then the hand-off, and the recorder counts what it drops; a bridge
//! that dies ends the feed, and the run goes on: nothing of the control
//! loop or of the supervision waits for the bridge, or watches it.
//!
//! The lines are `<topic>\t<stamp_ns>\t<JSON>` (the JSON of the recording;
//! for `supervisor/log` a [`crate::remote::LogEntry`]).

use super::children::{describe_status, wait_or_kill};
use super::nap;
use crate::remote::{BridgeReady, BridgeStats, LogEntry, LOG_KEY, READY};
use anyhow::{bail, Context as _};
use rt_core::exec::clock::monotonic_ns;
use stack::config::Config;
use std::io::Write as _;
use std::os::unix::process::CommandExt as _;
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::Duration;
use tape::live::{Decimator, Item, LiveFeed, ModeLog};

/// A running bridge and its feed.
pub struct Bridge {
    child: Child,
    feed: LiveFeed,
    thread: std::thread::JoinHandle<BridgeStats>,
}

/// The users `users-file` names (Zenoh's dictionary: `user:password`
/// lines, blank lines skipped), or an error naming the file and the line
/// that is wrong.
pub fn read_users(path: &Path) -> anyhow::Result<Vec<String>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("bridge.users-file: cannot read {}", path.display()))?;
    let mut users = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        match line.split_once(':') {
            Some((u, p)) if !u.trim().is_empty() && !p.trim().is_empty() => {
                users.push(u.trim().to_string())
            }
            _ => bail!(
                "bridge.users-file {} line {}: expected `user:password`",
                path.display(),
                i + 1
            ),
        }
    }
    if users.is_empty() {
        bail!("bridge.users-file {} names no user", path.display());
    }
    Ok(users)
}

/// Checks what the bridge will need before anything starts: its binary,
/// and the users file with every grant's user in it.
pub fn check(cfg: &Config) -> anyhow::Result<()> {
    crate::remote::binary()?;
    check_users(cfg)
}

/// The users file, with every grant's user in it (when access control is
/// on).
pub fn check_users(cfg: &Config) -> anyhow::Result<()> {
    let b = &cfg.bridge;
    if b.has_access_control() {
        let users = read_users(&b.users_file)?;
        if let Some((i, g)) = b
            .grant
            .iter()
            .enumerate()
            .find(|(_, g)| !users.contains(&g.user))
        {
            bail!(
                "bridge.grant[{i}].user `{}` is not in bridge.users-file {}",
                g.user,
                b.users_file.display()
            );
        }
    }
    Ok(())
}

impl Bridge {
    /// Starts the bridge for the run in `dir` and waits until it serves
    /// (it writes `bridge.json`); an error says why it did not.
    pub fn start(cfg: &Config, dir: &Path, epoch: u64) -> anyhow::Result<Self> {
        let bin = crate::remote::binary()?;
        let _ = std::fs::remove_file(dir.join(READY));
        let mut child = rt_core::exec::domain::without_inherited_fds(&mut Command::new(&bin))
            .arg("bridge")
            .arg("--run")
            .arg(dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .process_group(0)
            .spawn()
            .with_context(|| format!("cannot start {} bridge", bin.display()))?;
        let limit = (cfg.launch.ready_timeout_s * 1e9) as u64;
        let t0 = monotonic_ns();
        let ready: BridgeReady = loop {
            if let Ok(r) = stack::node::report::read_json(&dir.join(READY)) {
                break r;
            }
            if let Ok(Some(s)) = child.try_wait() {
                bail!(
                    "the bridge ended while coming up: {} (see its log above)",
                    describe_status(s).0
                );
            }
            if monotonic_ns() - t0 > limit {
                let _ = child.kill();
                let _ = child.wait();
                bail!(
                    "the bridge did not come up within launch.ready-timeout-s = {} s",
                    cfg.launch.ready_timeout_s
                );
            }
            nap(10);
        };
        tracing::info!(
            "bridge: {} serves {}/** ({})",
            ready.listen,
            ready.keys,
            if ready.access_control {
                "access control on"
            } else {
                "no access control: watch only, no remote reset"
            }
        );
        let stdin = child.stdin.take().context("the bridge's stdin")?;
        let (feed, rx) = tape::live::handoff();
        let stats = BridgeStats {
            listen: ready.listen,
            keys: ready.keys,
            ..BridgeStats::default()
        };
        let rate = cfg.bridge.rate_hz;
        let thread = std::thread::Builder::new()
            .name("bridge-feed".into())
            .spawn(move || feed_bridge(rx, stdin, rate, epoch, stats))
            .context("starting the bridge's feed thread")?;
        Ok(Self {
            child,
            feed,
            thread,
        })
    }

    /// The recorder's end of the feed.
    pub fn feed(&self) -> LiveFeed {
        self.feed.clone()
    }

    /// Once the recorder has finished (its feeds are gone): waits for the
    /// feed to drain and the bridge to exit on the end of its input,
    /// killing it after `launch.stop-timeout-s`; writes and returns what
    /// it got.
    pub fn finish(mut self, cfg: &Config, dir: &Path) -> BridgeStats {
        let dropped = self.feed.dropped();
        drop(self.feed);
        let limit = (cfg.launch.stop_timeout_s * 1e9) as u64;
        let t0 = monotonic_ns();
        // A stopped bridge blocks the feed's write: killing it breaks the
        // pipe and frees the thread.
        let mut killed = false;
        while !self.thread.is_finished() {
            if !killed && monotonic_ns() - t0 > limit {
                tracing::warn!(
                    "the bridge did not take its feed within {} s: killing it",
                    cfg.launch.stop_timeout_s
                );
                let _ = self.child.kill();
                killed = true;
            }
            nap(5);
        }
        let mut stats = self.thread.join().unwrap_or_default();
        stats.dropped = dropped;
        let status = wait_or_kill(&mut self.child, cfg.launch.stop_timeout_s, "the bridge");
        stats.exit = status.map_or_else(|| "killed".into(), |s| describe_status(s).0);
        stats.served =
            stack::node::report::read_json(&dir.join("nodes").join(crate::remote::SERVED)).ok();
        let _ = std::fs::remove_file(dir.join(READY));
        let _ = std::fs::write(
            dir.join("nodes").join("bridge.json"),
            serde_json::to_string_pretty(&stats).unwrap_or_default(),
        );
        stats
    }
}

/// The feed's thread: decimates, logs mode changes, writes lines; flushes
/// whenever the hand-off is empty. Ends when the recorder's feeds are gone
/// or the bridge's pipe breaks.
fn feed_bridge(
    rx: Receiver<Item>,
    stdin: ChildStdin,
    rate_hz: f64,
    epoch: u64,
    mut stats: BridgeStats,
) -> BridgeStats {
    let mut out = std::io::BufWriter::with_capacity(64 * 1024, stdin);
    let mut rate = Decimator::new(rate_hz);
    let mut modes = ModeLog::new(crate::live::describe_fault);
    let mut line = Vec::with_capacity(4096);
    loop {
        let item = match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(item) => item,
            Err(RecvTimeoutError::Timeout) => {
                if out.flush().is_err() {
                    break gone(stats, epoch);
                }
                continue;
            }
            Err(RecvTimeoutError::Disconnected) => {
                let _ = out.flush();
                break stats;
            }
        };
        line.clear();
        if let Some((severity, message)) = item.permit.as_ref().and_then(|p| modes.change(p)) {
            let entry = LogEntry {
                stamp_ns: item.stamp_ns,
                severity,
                message,
            };
            let _ = write!(line, "{LOG_KEY}\t{}\t", item.stamp_ns);
            let _ = serde_json::to_writer(&mut line, &entry);
            line.push(b'\n');
            stats.log_entries += 1;
        }
        if rate.admit(item.ch, item.stamp_ns) {
            let _ = write!(line, "{}\t{}\t", item.ch.topic(), item.stamp_ns);
            line.extend_from_slice(&item.json);
            line.push(b'\n');
            stats.samples += 1;
        } else {
            stats.decimated += 1;
        }
        if out.write_all(&line).is_err() {
            break gone(stats, epoch);
        }
    }
}

/// The bridge's pipe broke: say so, once, and when.
fn gone(mut stats: BridgeStats, epoch: u64) -> BridgeStats {
    let at = monotonic_ns().saturating_sub(epoch) as f64 * 1e-9;
    tracing::warn!("the bridge went away at {at:.1} s; the run goes on without it");
    stats.gone_at_s = Some(at);
    stats
}
