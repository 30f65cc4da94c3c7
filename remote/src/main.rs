//! `railsteer-remote`: railsteer beyond the vehicle PC, over Zenoh. A
//! launch with `[bridge]` starts `railsteer-remote bridge`; on another
//! computer, `railsteer monitor --connect` and `railsteer reset --connect`
//! (or this binary's `monitor` and `reset`) reach it. It is its own binary
//! so that the stack builds without the Zenoh stack.

mod bridge;
mod client;
mod zconfig;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// railsteer over the vehicle network (Zenoh).
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The bridge of a running launch (the launcher starts it, with
    /// `[bridge] enabled = true`): reads its feed on stdin.
    Bridge {
        /// The launch's run folder.
        #[arg(long)]
        run: std::path::PathBuf,
    },
    /// The monitor's screen for a launch on another computer, through its
    /// bridge (`q` quits).
    Monitor(#[command(flatten)] railsteer::remote::RemoteArgs),
    /// Clear the latched faults of a launch on another computer, through
    /// its bridge (refused unless the bridge grants this user reset).
    Reset(#[command(flatten)] railsteer::remote::RemoteArgs),
}

/// A Zenoh error as ours: its text without the source location Zenoh
/// appends (` at /.../src/x.rs:388.`).
fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow::anyhow!("{}", without_location(&e.to_string()))
}

fn without_location(text: &str) -> &str {
    match text.rfind(" at /") {
        Some(i) if text[i..].contains(".rs:") => text[..i].trim_end_matches('.'),
        _ => text,
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Logs to stderr; `RUST_LOG` chooses the level (default: the bridge's
    // info and Zenoh's warnings, such as refused logins; a client's
    // warnings, its errors saying the rest).
    let default = match cli.command {
        Command::Bridge { .. } => "info,zenoh=warn",
        _ => "warn,zenoh=off",
    };
    railsteer::init_logging(default);
    let result = match cli.command {
        Command::Bridge { run } => bridge::run(&run),
        Command::Monitor(a) => client::monitor(&a),
        Command::Reset(a) => client::reset(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            railsteer::errln!("railsteer-remote: error: {e:#}");
            let config = e.downcast_ref::<stack::config::ConfigError>().is_some();
            ExitCode::from(if config { 2 } else { 1 })
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn zenoh_errors_lose_their_source_location_only() {
        let t = "Unable to connect to any of [Single(tcp/10.0.0.5:7447)]. Timeout! at \
                 /root/.cargo/registry/src/x/zenoh-1.10.2/src/net/runtime/orchestrator.rs:388.";
        assert_eq!(
            super::without_location(t),
            "Unable to connect to any of [Single(tcp/10.0.0.5:7447)]. Timeout!"
        );
        assert_eq!(super::without_location("look at /etc"), "look at /etc");
    }
}
