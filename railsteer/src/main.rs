//! `railsteer`: one binary, one subcommand per job. Each subcommand lives in
//! its own file under `cmd/` and is a thin layer over the library.

mod cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// railsteer: the active steering bogie, simulated, launched and measured.
#[derive(Parser)]
#[command(version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the paper's scenario (or your config's) in simulation mode and
    /// write a run folder.
    Sim(cmd::sim::Args),
    /// Run the conventional and the active vehicle on one scenario and
    /// compare them (wear reduction per wheel, figures with both).
    Compare(cmd::compare::Args),
    /// Analyse the vehicle model.
    #[command(subcommand)]
    Analyze(cmd::analyze::Analysis),
    /// Show the configuration.
    #[command(subcommand)]
    Config(cmd::config::ConfigCommand),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(args) => cmd::sim::run(args),
        Command::Compare(args) => cmd::compare::run(args),
        Command::Analyze(a) => cmd::analyze::run(a),
        Command::Config(c) => cmd::config::run(c),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("railsteer: error: {e:#}");
            ExitCode::from(cmd::exit_code(&e))
        }
    }
}
