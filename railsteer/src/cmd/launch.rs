//! `railsteer launch`: the process set on the real clock.

use railsteer::process::launch::{launch, LaunchOptions};

/// Options of `railsteer launch`.
#[derive(clap::Args)]
pub struct Args {
    /// A config file; every key left out keeps its default.
    #[arg(long)]
    pub config: Option<std::path::PathBuf>,
    /// Scenario length in seconds [default: the config's `run.duration-s`].
    #[arg(long, allow_negative_numbers = true)]
    pub duration: Option<f64>,
    /// Parent folder of the new run folder.
    #[arg(long, default_value = "runs")]
    pub out: std::path::PathBuf,
    /// Print summary.json to stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// No live status line, even on a terminal.
    #[arg(long)]
    pub quiet: bool,
    /// A fault plan: the launcher kills and freezes nodes, the nodes apply
    /// data faults (refused by a config with
    /// `launch.forbid-fault-injection = true`).
    #[arg(long)]
    pub faults: Option<std::path::PathBuf>,
    /// Play the sensor frames of this recording (a run folder's
    /// recording.mcap) at their original timing instead of measuring the
    /// plant: `io.backend = "replay"`, `io.replay = FILE`.
    #[arg(long)]
    pub replay: Option<std::path::PathBuf>,
    /// Run ordinary-priority load beside the set for the whole run: a busy
    /// loop on every CPU, memory and I/O pressure (stress-ng, which
    /// scripts/tools.sh installs). The summary's `host` part then says
    /// which faults the machine's stalls caused.
    #[arg(long)]
    pub load: bool,
    /// Check the config and this machine's real-time rights (each node's
    /// set-up applied to a scratch thread, the shared-memory folder)
    /// without running: exit 0 when the machine gives every node what the
    /// config asks, 6 when not.
    #[arg(long)]
    pub check: bool,
    #[command(flatten)]
    pub live: super::LiveArg,
}

/// Exit code of `launch --check` when the machine refuses part of what the
/// config asks.
pub const EXIT_CHECK_FAILED: u8 = 6;

/// Exit code of a launch in which a node ended abnormally (the run folder
/// is still written).
pub const EXIT_NODE_FAILED: u8 = 3;

/// Exit code of a launch whose nodes all ran to the end but whose
/// supervisor latched a fault (the car ran passive from then on, or until a
/// reset): a script or a service manager can tell it from a clean run.
pub const EXIT_FAULT_LATCHED: u8 = 5;

/// Runs `railsteer launch`; returns the exit code.
pub fn run(args: Args) -> anyhow::Result<u8> {
    let mut cfg = super::load_config(args.config.as_deref())?;
    args.live.apply(&mut cfg)?;
    if let Some(r) = args.replay {
        cfg.io.backend = railsteer::config::IoBackend::Replay;
        cfg.io.replay = std::path::absolute(&r).unwrap_or(r);
    }
    if let Some(d) = args.duration {
        if !(d.is_finite() && d > 0.0 && d <= 86_400.0) {
            return Err(railsteer::config::ConfigError::Range {
                path: "--duration".into(),
                error: rt_core::param::ParamError {
                    key: "--duration".into(),
                    value: format!("{d:?}"),
                    expected: "seconds in (0, 86400]".into(),
                },
            }
            .into());
        }
    }
    if args.check {
        let items = railsteer::process::launch::check(&cfg.stack);
        let ok = items.iter().all(|i| i.ok);
        if args.json {
            let v = serde_json::json!({ "ok": ok, "checks": items });
            railsteer::outln!("{}", serde_json::to_string_pretty(&v)?);
        } else {
            railsteer::outln!(
                "config {}: valid",
                args.config
                    .as_deref()
                    .map_or("(built-in defaults)".to_string(), |p| p
                        .display()
                        .to_string())
            );
            for i in &items {
                railsteer::outln!(
                    "{} {:<40} {}",
                    if i.ok { "ok  " } else { "FAIL" },
                    i.what,
                    i.detail
                );
            }
            railsteer::outln!(
                "{}",
                if ok {
                    "this machine gives every node what the config asks"
                } else {
                    "this machine refuses part of what the config asks (launch.require-rt = true \
                     would refuse to run)"
                }
            );
        }
        return Ok(if ok { 0 } else { EXIT_CHECK_FAILED });
    }
    let out = launch(LaunchOptions {
        cfg: cfg.stack,
        duration_s: args.duration,
        out: args.out,
        status: !args.quiet,
        faults: args.faults,
        load: args.load,
    })?;
    let s = &out.summary;
    if args.json {
        railsteer::outln!("{}", serde_json::to_string_pretty(s)?);
    } else {
        super::sim::print_table(s, &out.dir);
        if let Some(l) = &s.launch {
            railsteer::outln!("node        steps-missed  lost  exit");
            for e in &l.node_exits {
                railsteer::outln!(
                    "{:<11} {:>12}  {:>4}  {}",
                    e.node,
                    l.deadline_misses.get(&e.node).copied().unwrap_or(0),
                    l.lost_samples.get(&e.node).copied().unwrap_or(0),
                    e.how
                );
            }
            railsteer::outln!(
                "faults: {}",
                if s.faults.is_empty() {
                    "none".to_string()
                } else {
                    s.faults
                        .iter()
                        .map(|f| format!("{} at {} ({:.3} s)", f.code, f.target, f.detected_s))
                        .collect::<Vec<_>>()
                        .join(", ")
                }
            );
            if let Some(load) = &l.load {
                railsteer::outln!("load beside the run: {load}");
            }
            print_host(&l.host);
            for (end, c) in &l.links {
                railsteer::outln!(
                    "link {end}: {} received, {} accepted, {} lost; dropped: crc {}, length {}, \
                     magic {}, version {}, kind {}, sender {}, order {}, age {}",
                    c.received,
                    c.accepted,
                    c.lost,
                    c.bad_crc,
                    c.bad_length,
                    c.bad_magic,
                    c.bad_version,
                    c.bad_kind,
                    c.bad_sender,
                    c.out_of_order,
                    c.too_old
                );
            }
            if let Some(r) = &l.replay {
                railsteer::outln!(
                    "replay of {}: {} of {} frames played; {} commands compared, {} identical; \
                     largest difference: reference {:.4} mm, force {:.0} N",
                    r.recording,
                    r.frames_played,
                    r.frames_recorded,
                    r.commands_compared,
                    r.identical,
                    r.max_reference_diff_m.iter().fold(0.0f64, |a, &b| a.max(b)) * 1e3,
                    r.max_force_diff_n.iter().fold(0.0f64, |a, &b| a.max(b))
                );
            }
            railsteer::outln!("stop: {}", l.stop);
        }
    }
    if let Some(e) = s.diverged(&out.dir) {
        return Err(e);
    }
    Ok(exit_code(out.clean, s.faults.len()))
}

/// The host's stalls (the ten longest) and what each latched fault
/// follows.
fn print_host(h: &railsteer::host::HostReport) {
    railsteer::outln!(
        "host: {} stall(s) (every node, or every node of one CPU, stopped at once for \
         {:.0} ms or more), the worst {:.1} ms; the longest gap of one node {:.1} ms; \
         steal time {}",
        h.stalls.len(),
        h.stall_min_ms,
        h.worst_stall_ms,
        h.worst_gap_ms,
        h.steal_ms
            .map_or("unknown".to_string(), |m| format!("{m:.0} ms"))
    );
    let mut longest: Vec<&railsteer::host::HostStall> = h.stalls.iter().collect();
    longest.sort_by(|a, b| b.longest_gap_ms.total_cmp(&a.longest_gap_ms));
    for s in longest.iter().take(10) {
        railsteer::outln!(
            "  stall at {:.3} s: {} stopped {:.1} ms; {}{}{}",
            s.from_s,
            s.scope,
            s.all_stopped_ms,
            s.gaps_ms
                .iter()
                .map(|(n, ms)| format!("{n} {ms:.1}"))
                .collect::<Vec<_>>()
                .join(", "),
            s.steal_ms
                .map(|m| format!("; steal {m:.0} ms"))
                .unwrap_or_default(),
            if s.outage {
                "; an outage of the loop"
            } else {
                ""
            }
        );
    }
    if h.stalls.len() > 10 {
        railsteer::outln!("  and {} shorter ones (summary.json)", h.stalls.len() - 10);
    }
    if h.gaps_dropped > 0 {
        railsteer::outln!(
            "  {} gaps were not kept: stalls may be missing",
            h.gaps_dropped
        );
    }
    for f in &h.faults {
        railsteer::outln!("fault {} at {:.3} s {}", f.code, f.detected_s, f.verdict);
    }
}

/// The launch's exit code: a node that ended abnormally outranks a latched
/// fault (it latches one itself, `node-dead`).
fn exit_code(clean: bool, faults_latched: usize) -> u8 {
    match (clean, faults_latched) {
        (false, _) => EXIT_NODE_FAILED,
        (true, 0) => 0,
        (true, _) => EXIT_FAULT_LATCHED,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_latched_fault_is_an_exit_code_of_its_own_below_a_failed_node() {
        assert_eq!(exit_code(true, 0), 0);
        assert_eq!(exit_code(true, 1), EXIT_FAULT_LATCHED);
        assert_eq!(exit_code(false, 0), EXIT_NODE_FAILED);
        assert_eq!(exit_code(false, 2), EXIT_NODE_FAILED);
    }
}
