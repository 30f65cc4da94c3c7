//! The subcommands.

pub mod analyze;
pub mod compare;
pub mod config;
pub mod sim;

use railsteer::config::{Config, ConfigError};
use std::path::Path;

/// Exit code 2 for anything the user typed wrong (config, flags), 1 for
/// everything else.
pub fn exit_code(e: &anyhow::Error) -> u8 {
    if e.downcast_ref::<ConfigError>().is_some()
        || e.downcast_ref::<rt_core::param::ParamError>().is_some()
    {
        2
    } else {
        1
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
