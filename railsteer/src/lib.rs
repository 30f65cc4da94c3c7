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

/// `println!` for the command line's reports, without its panic on a
/// failed write. When the reader has gone (`railsteer launch | head`, a
/// closed terminal, `2>&-`), the line is dropped and the job goes on to its
/// end: a launch still stops in order and writes its run folder, where
/// everything a report says is kept.
#[macro_export]
macro_rules! outln {
    ($($arg:tt)*) => { $crate::__report!(stdout, writeln, $($arg)*) };
}

/// `print!` without its panic (see [`outln!`]).
#[macro_export]
macro_rules! out {
    ($($arg:tt)*) => { $crate::__report!(stdout, write, $($arg)*) };
}

/// `eprintln!` without its panic (see [`outln!`]).
#[macro_export]
macro_rules! errln {
    ($($arg:tt)*) => { $crate::__report!(stderr, writeln, $($arg)*) };
}

/// `eprint!` without its panic (see [`outln!`]).
#[macro_export]
macro_rules! err {
    ($($arg:tt)*) => { $crate::__report!(stderr, write, $($arg)*) };
}

/// The four above: `$how!` (`write` or `writeln`) to `std::io::$stream()`,
/// the error dropped.
#[doc(hidden)]
#[macro_export]
macro_rules! __report {
    ($stream:ident, $how:ident, $($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = $how!(std::io::$stream(), $($arg)*);
    }};
}

/// Logs to stderr (coloured on a terminal); `RUST_LOG` chooses the level,
/// `default` when it is unset. For the binaries' `main`. A log line that
/// cannot be written is dropped: the subscriber's own report of the failed
/// write would go to the same closed stderr with `eprintln!`, and panic.
pub fn init_logging(default: &str) {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .log_internal_errors(false)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default)),
        )
        .init();
}
