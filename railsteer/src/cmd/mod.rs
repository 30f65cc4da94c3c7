//! The subcommands.

pub mod analyze;
pub mod bench;
pub mod compare;
pub mod config;
pub mod faults;
pub mod hil_peer;
pub mod launch;
pub mod merge;
pub mod monitor;
pub mod node;
pub mod replay;
pub mod reset;
pub mod sim;

use railsteer::config::{Config, ConfigError};
use std::path::Path;

/// Exit code 2 for anything the user typed wrong (config, flags), 1 for
/// everything else.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    if e.downcast_ref::<ConfigError>().is_some()
        || e.downcast_ref::<rt_core::param::ParamError>().is_some()
        || e.downcast_ref::<railsteer::sweep::MergeError>().is_some()
        || e.downcast_ref::<railsteer::trim::TrimError>().is_some()
    {
        2
    } else {
        1
    }
}

/// The options every run command takes.
#[derive(clap::Args)]
pub struct RunArgs {
    /// A config file; every key left out keeps its default.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Seed of the pseudo-random generators [default: the config's `run.seed`].
    #[arg(long, allow_negative_numbers = true)]
    pub seed: Option<u64>,
    /// Parent folder of the new run folder.
    #[arg(long, default_value = "runs")]
    pub out: std::path::PathBuf,
    /// Print summary.json to stdout instead of the table.
    #[arg(long)]
    pub json: bool,
}

impl RunArgs {
    /// The config these options name, with `--seed` applied.
    pub fn load(&self) -> Result<Config, ConfigError> {
        let mut cfg = load_config(self.config.as_deref())?;
        if let Some(seed) = self.seed {
            cfg.run.seed = seed;
        }
        Ok(cfg)
    }
}

/// The config from `--config`, or the built-in defaults.
pub fn load_config(path: Option<&Path>) -> Result<Config, ConfigError> {
    match path {
        Some(p) => Config::load(p),
        None => Ok(Config::baseline()),
    }
}

/// The wall clock, for the CLI's own report of how fast a run went. Nodes
/// never see it: they get time from the runtime.
#[allow(clippy::disallowed_methods)]
pub fn wall_now() -> std::time::Instant {
    std::time::Instant::now()
}

/// Wall seconds since `t0` (from [`wall_now`]).
#[allow(clippy::disallowed_methods)]
pub fn wall_seconds_since(t0: std::time::Instant) -> f64 {
    t0.elapsed().as_secs_f64()
}

/// `--live [ADDR]`: serve the run live to the Foxglove app, on ADDR or,
/// given bare, on the config's `live.address`.
#[derive(clap::Args)]
pub struct LiveArg {
    /// Serve the run live to the Foxglove app over its WebSocket protocol,
    /// on ADDR (host:port; port 0 picks a free one) [default address: the
    /// config's `live.address`, 127.0.0.1:8765]. `[live] enabled = true`
    /// in the config does the same without the option.
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = "")]
    pub live: Option<String>,
}

impl LiveArg {
    /// Applies the option to `cfg`'s `[live]`; a malformed address is an
    /// error naming `--live`.
    pub fn apply(&self, cfg: &mut Config) -> Result<(), ConfigError> {
        let Some(a) = &self.live else {
            return Ok(());
        };
        cfg.live.enabled = true;
        if !a.is_empty() {
            cfg.live.address = a.parse().map_err(|_| ConfigError::Range {
                path: "--live".into(),
                error: rt_core::param::ParamError {
                    key: "--live".into(),
                    value: a.clone(),
                    expected: "an address host:port, e.g. 127.0.0.1:8765 or 0.0.0.0:8765".into(),
                },
            })?;
        }
        Ok(())
    }
}
