//! railsteer: the library behind the one binary. The stack itself (config,
//! graph, simulation runtime, node processes, faults, the run's record) is
//! the `stack` crate; this is what drives it: the launcher, the jobs
//! (compare, fault campaigns, benchmark, envelope, replay, the HIL peer)
//! and the run folder with its summary and plots, as library code so tests
//! call it directly.

pub mod bench;
pub mod campaign;
pub mod compare;
pub mod config;
pub mod envelope;
pub mod hil_peer;
pub mod host;
pub mod live;
pub mod monitor;
pub mod plot;
pub mod process;
pub mod remote;
pub mod replay;
pub mod reset;
pub mod runfolder;
pub mod summary;
pub mod sweep;
pub mod trim;

/// Logs to stderr (coloured on a terminal); `RUST_LOG` chooses the level,
/// `default` when it is unset. For the binaries' `main`.
pub fn init_logging(default: &str) {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default)),
        )
        .init();
}
