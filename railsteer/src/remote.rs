//! What the `railsteer` binary knows of the remote tools: the Zenoh bridge
//! and the monitor and reset that reach it from another computer live in
//! their own binary, `railsteer-remote` (package `railsteer-remote`), so
//! that the stack builds without the Zenoh stack; `railsteer monitor
//! --connect` and `railsteer reset --connect` hand over to it, and a launch
//! with `[bridge]` starts it.

use anyhow::Context as _;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The remote tools' binary, beside `railsteer`'s.
pub const BIN: &str = "railsteer-remote";

/// The file the bridge writes in the run folder once it serves.
pub const READY: &str = "bridge.json";

/// The file (in the run folder's `nodes/`) where the bridge says what it
/// served.
pub const SERVED: &str = "bridge-served.json";

/// The key of the monitor's status, under `railsteer/<vehicle-id>/`.
pub const STATUS_KEY: &str = "status";

/// The key of the supervisor's log (one entry per change of mode or fault).
pub const LOG_KEY: &str = "supervisor/log";

/// The queryable that clears the latched faults.
pub const RESET_KEY: &str = "reset";

/// What the bridge writes to [`READY`].
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct BridgeReady {
    /// The endpoint it listens on.
    pub listen: String,
    /// The keys' prefix, `railsteer/<vehicle-id>`.
    pub keys: String,
    /// Whether access control is on (users and grants).
    pub access_control: bool,
    /// Its process id.
    pub pid: u32,
}

/// What the bridge got from the launch (`nodes/bridge.json`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct BridgeStats {
    /// The endpoint it listened on.
    pub listen: String,
    /// Its keys' prefix, `railsteer/<vehicle-id>`.
    pub keys: String,
    /// Samples written to it.
    pub samples: u64,
    /// Samples left out to keep each topic at `bridge.rate-hz`.
    pub decimated: u64,
    /// Samples the recorder dropped because the feed was behind (a bridge
    /// that did not keep up).
    pub dropped: u64,
    /// Log entries (changes of mode or fault) written to it.
    pub log_entries: u64,
    /// Plant-clock time when its pipe broke (it died during the run), s;
    /// none when it took the feed to the end.
    pub gone_at_s: Option<f64>,
    /// How it ended (`exit code 0`, `killed by SIGKILL`, ...).
    pub exit: String,
    /// What it published and answered, by its own count (none when it did
    /// not end on its own).
    pub served: Option<BridgeServed>,
}

/// What the bridge served (`nodes/bridge-served.json`).
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct BridgeServed {
    /// Samples published, per topic.
    pub samples: std::collections::BTreeMap<String, u64>,
    /// Statuses published.
    pub statuses: u64,
    /// Log entries published.
    pub log_entries: u64,
    /// Input lines that did not parse.
    pub bad_lines: u64,
    /// Resets asked for and passed to the supervisor.
    pub resets: u64,
    /// Resets refused (no access control, or the supervisor did not
    /// answer).
    pub resets_refused: u64,
}

/// One entry of the supervisor's log, as the bridge publishes it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct LogEntry {
    /// The permit's stamp, ns on the run's clock.
    pub stamp_ns: u64,
    /// How much it matters.
    pub severity: tape::live::Severity,
    /// What changed.
    pub message: String,
}

/// The path of `railsteer-remote`: beside the running binary.
pub fn binary() -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe().context("finding the railsteer binary")?;
    let bin = exe.with_file_name(BIN);
    if bin.is_file() {
        Ok(bin)
    } else {
        anyhow::bail!(
            "{} is not built (the bridge and the remote monitor and reset bring the Zenoh stack, \
             a build of its own): build it with `cargo build --release -p {BIN}`",
            bin.display()
        )
    }
}

/// `--connect` and what goes with it: reach a launch on another computer
/// through its bridge.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct RemoteArgs {
    /// Reach a launch on another computer through its Zenoh bridge, at
    /// this endpoint (`tcp/HOST:PORT`, the bridge's `listen`).
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: Option<String>,
    /// With --connect: the vehicle's id [default: the one vehicle the
    /// bridge serves].
    #[arg(long, requires = "connect")]
    pub vehicle: Option<String>,
    /// With --connect: the user to authenticate as (a bridge with access
    /// control refuses anyone else).
    #[arg(long, requires = "connect")]
    pub user: Option<String>,
    /// With --user: a file whose first line is the password [default: the
    /// RAILSTEER_PASSWORD environment variable].
    #[arg(long, requires = "user")]
    pub password_file: Option<PathBuf>,
}

impl RemoteArgs {
    /// The options as `railsteer-remote` takes them.
    pub fn to_args(&self) -> Vec<std::ffi::OsString> {
        let mut v = Vec::new();
        let mut put = |k: &str, x: Option<std::ffi::OsString>| {
            if let Some(x) = x {
                v.push(k.into());
                v.push(x);
            }
        };
        put("--connect", self.connect.clone().map(Into::into));
        put("--vehicle", self.vehicle.clone().map(Into::into));
        put("--user", self.user.clone().map(Into::into));
        put(
            "--password-file",
            self.password_file.clone().map(Into::into),
        );
        v
    }
}

/// Replaces this process by `railsteer-remote <command> <args>`; returns
/// only the error that prevented it.
pub fn exec(command: &str, args: &RemoteArgs) -> anyhow::Error {
    use std::os::unix::process::CommandExt as _;
    match binary() {
        Ok(bin) => {
            let e = std::process::Command::new(&bin)
                .arg(command)
                .args(args.to_args())
                .exec();
            anyhow::Error::new(e).context(format!("running {}", bin.display()))
        }
        Err(e) => e,
    }
}
