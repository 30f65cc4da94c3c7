//! `railsteer hil-peer`: the vehicle behind the UDP I/O link.

use anyhow::Context;
use railsteer::hil_peer::{self, PeerOptions};
use rt_core::exec::clock::monotonic_ns;

/// Options of `railsteer hil-peer`.
#[derive(clap::Args)]
pub struct Args {
    /// A config file (`[io]` names the link's addresses); every key left
    /// out keeps its default.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Parent folder of the new run folder.
    #[arg(long, default_value = "runs")]
    pub out: std::path::PathBuf,
    /// Print peer.json to stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// The exact run folder (a launch gives its own `peer/`).
    #[arg(long, hide = true)]
    pub dir: Option<std::path::PathBuf>,
    /// The run's zero on CLOCK_MONOTONIC (a launch gives its own).
    #[arg(long, hide = true)]
    pub epoch_ns: Option<u64>,
    /// The launching process: the peer ends with it.
    #[arg(long, hide = true)]
    pub launcher_pid: Option<u32>,
}

/// Runs `railsteer hil-peer`.
pub fn run(args: Args) -> anyhow::Result<u8> {
    if let Some(pid) = args.launcher_pid {
        nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM)
            .context("setting the parent-death signal")?;
        if nix::unistd::getppid().as_raw() as u32 != pid {
            anyhow::bail!("the launcher (pid {pid}) is gone");
        }
    }
    let cfg = super::load_config(args.config.as_deref())?;
    let stop = rt_core::exec::stop_flag()?;
    let dir = match args.dir {
        Some(d) => {
            std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
            d
        }
        None => railsteer::runfolder::new_run_dir(&args.out, "hil-peer")?,
    };
    let io = &cfg.io;
    railsteer::errln!(
        "hil-peer: measurements {} -> {}, demands {} <- {} (feedback back); \
         holding the car until the first demand",
        io.box_sensors_addr,
        io.sensors_addr,
        io.box_actuators_addr,
        io.actuators_addr
    );
    let report = hil_peer::run(PeerOptions {
        cfg: cfg.stack,
        dir: dir.clone(),
        epoch_ns: args.epoch_ns.unwrap_or_else(monotonic_ns),
        stop,
    })?;
    if args.json {
        railsteer::outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        let d = &report.demands;
        railsteer::outln!(
            "hil-peer ended ({}): {} ticks simulated ({:.1} s) after {} held, {} periods missed, \
             {} loop allocations",
            report.ended,
            report.ticks,
            report.ticks as f64 * 1e-3,
            report.held_ticks,
            report.deadline_misses,
            report.loop_allocations
        );
        railsteer::outln!(
            "demands: {} received, {} accepted, {} lost; dropped: length {}, magic {}, \
             version {}, kind {}, crc {}, sender {}, order {}, age {}",
            d.received,
            d.accepted,
            d.lost,
            d.bad_length,
            d.bad_magic,
            d.bad_version,
            d.bad_kind,
            d.bad_crc,
            d.bad_sender,
            d.out_of_order,
            d.too_old
        );
        railsteer::outln!(
            "sent: {} measurements, {} feedback ({} + {} failed); watchdog held {} ticks",
            report.measurements.sent,
            d.sent,
            report.measurements.send_failed,
            d.send_failed,
            report.watchdog_ticks
        );
        railsteer::outln!("run folder: {}", dir.display());
    }
    Ok(0)
}
