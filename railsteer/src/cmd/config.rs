//! `railsteer config show`.

use std::path::PathBuf;

/// Configuration commands.
#[derive(clap::Subcommand)]
pub enum ConfigCommand {
    /// Print the effective configuration (defaults merged with --config) as
    /// TOML, ready to edit and pass back with --config.
    Show {
        /// A config file; every key left out keeps its default.
        #[arg(long)]
        config: Option<PathBuf>,
    },
}

/// Runs a configuration command.
pub fn run(c: ConfigCommand) -> anyhow::Result<()> {
    match c {
        ConfigCommand::Show { config } => {
            let cfg = super::load_config(config.as_deref())?;
            railsteer::out!("{}", cfg.to_toml());
            Ok(())
        }
    }
}
