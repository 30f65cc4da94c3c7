//! `railsteer launch`: the five nodes as child processes, started in
//! dependency order and each gated on readiness, run on the real clock,
//! watched, stopped in order, and their results gathered into a run
//! folder like a simulation run's.
//!
//! Stop sequence (end of the scenario, Ctrl-C, SIGTERM): the launcher
//! tells the supervisor to withdraw every permit, waits until the
//! actuators report zero force and no permit, then tells every node to
//! exit, and kills what has not exited after `launch.stop-timeout-s`.
//! Children run in their own process group (a Ctrl-C at the terminal
//! reaches only the launcher, which then stops them in order) and carry a
//! parent-death signal, so none survives a launcher killed with SIGKILL.

use crate::runfolder::{new_run_dir, write_launch_run};
use crate::summary::{LaunchSummary, NodeExit, Summary};
use anyhow::{bail, Context};
use rt_core::exec::clock::{monotonic_ns, sleep_until};
use rt_core::exec::domain::DomainLease;
use rt_core::exec::rt::{self, Attestation};
use rt_core::ipc::{IpcNode, IpcPublisher, IpcSubscriber};
use rt_core::msg::{
    topic, ActuatorState, ControlCommand, Header, LaunchControl, Mode, NodeHealth, Permit, Phase,
    PlantTruth, SensorFrame, WHEELSETS,
};
use rt_core::port::{Publisher, Subscriber};
use rt_core::NodeKind;
use stack::config::{Config, IoBackend, IoPeer};
use stack::node::report::{read_json, read_report, NodeReport, PlantReport, SupervisorReport};
use stack::node::EXIT_RT_REFUSED;
use stack::simrun::SimOutcome;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

mod bridge;
mod check;
mod children;
mod folder;
mod load;
mod notify;
mod observer;
mod set;
mod signals;
mod stale;
mod stuck;

pub use check::{check, CheckItem};
use children::{spawn_peer, NodeChild};
use folder::gather;
use observer::Observer;
use set::{NodeCommand, ProcessSet};
use signals::SignalFaults;
use stale::remove_stale_runs;

/// The file in a run folder that holds the live view's `ws://` address
/// (with `launch --live`).
pub const LIVE_URL: &str = "live-view.url";

/// What the user asked for.
#[derive(Debug, Clone)]
pub struct LaunchOptions {
    /// The config (already loaded and validated).
    pub cfg: Config,
    /// Overrides `run.duration-s`.
    pub duration_s: Option<f64>,
    /// Parent folder of the run folder.
    pub out: PathBuf,
    /// Show the live status line (on a terminal).
    pub status: bool,
    /// A fault plan to apply (signals by the launcher, data faults by the
    /// nodes).
    pub faults: Option<PathBuf>,
    /// Run stress-ng's ordinary-priority load beside the set (the
    /// launcher's private `load` module starts and stops it).
    pub load: bool,
}

/// What a launch produced.
#[derive(Debug)]
pub struct LaunchOutcome {
    /// The run folder.
    pub dir: PathBuf,
    /// Its summary.
    pub summary: Summary,
    /// Whether every node ran to the end and exited cleanly.
    pub clean: bool,
}

/// Sleeps `ms` milliseconds on the monotonic clock (the launcher is not on
/// the 1 kHz path).
fn nap(ms: u64) {
    sleep_until(monotonic_ns() + ms * 1_000_000);
}

/// The wall-clock time (Unix ns) at the monotonic instant `mono_ns`: what
/// a recording's `log_time` counts from, so viewers show real dates.
fn wall_ns_at(mono_ns: u64) -> u64 {
    stack::recording::wall_clock_ns().saturating_sub(monotonic_ns().saturating_sub(mono_ns))
}

/// A prefix of the generated form, unique to this process and moment.
pub(crate) fn generated_prefix() -> String {
    format!(
        "rs{}_{}_",
        std::process::id(),
        (monotonic_ns() / 1_000_000) % 1_000_000
    )
}

/// Runs a launch to its end and writes its run folder.
pub fn launch(opts: LaunchOptions) -> anyhow::Result<LaunchOutcome> {
    let mut cfg = opts.cfg.clone();
    if cfg.run.vehicle != plant::Variant::Active {
        return Err(stack::config::ConfigError::Range {
            path: "<launch>".into(),
            error: rt_core::param::ParamError {
                key: "run.vehicle".into(),
                value: cfg.run.vehicle.name().into(),
                expected: "`active`: a launch runs the active bogie's process set \
                           (`railsteer sim --vehicle conventional` runs the passive one)"
                    .into(),
            },
        }
        .into());
    }
    if cfg.run.same_tick_actuation {
        return Err(stack::config::ConfigError::Range {
            path: "<launch>".into(),
            error: rt_core::param::ParamError {
                key: "run.same-tick-actuation".into(),
                value: "true".into(),
                expected: "false in process mode (a real loop has its sample of delay; \
                           the idealised one is for `sim` and `compare`)"
                    .into(),
            },
        }
        .into());
    }
    if let Some(d) = opts.duration_s {
        cfg.run.duration_s = d;
        // A shorter run keeps as much of the analysis window as fits.
        let w = &mut cfg.run.window_s;
        if w[1] > d {
            w[1] = d;
            if w[0] >= w[1] {
                w[0] = 0.5 * d;
            }
            tracing::info!("analysis window shortened to [{}, {}] s", w[0], w[1]);
        }
        cfg.validate(Path::new("--duration"))?;
    }
    let prefix = if cfg.launch.prefix.is_empty() {
        generated_prefix()
    } else {
        cfg.launch.prefix.clone()
    };
    // A configured prefix may be in use by another launch: never clean
    // under a live run; otherwise remove what a dead one left.
    let alive = rt_core::ipc::alive_nodes(&prefix)?;
    if alive > 0 {
        bail!(
            "iceoryx2 prefix `{prefix}` is in use by {alive} running node(s) of another launch; \
             choose another `launch.prefix` or leave it empty"
        );
    }
    if rt_core::ipc::remove_domain_leftovers(&prefix)? {
        tracing::info!("removed stale iceoryx2 resources of prefix `{prefix}`");
    }
    remove_stale_runs();
    let plan = match &opts.faults {
        Some(_) if cfg.launch.forbid_fault_injection => {
            return Err(stack::config::ConfigError::Range {
                path: "--faults".into(),
                error: rt_core::param::ParamError {
                    key: "launch.forbid-fault-injection".into(),
                    value: "true".into(),
                    expected: "false for a run with --faults (this config is a production one)"
                        .into(),
                },
            }
            .into());
        }
        Some(p) => {
            let plan = stack::faults::FaultPlan::load(p)?;
            behind_the_link(&cfg, &plan, p)?;
            Some((plan, std::fs::read_to_string(p)?))
        }
        None => None,
    };
    if cfg.io.backend == IoBackend::Replay {
        // Read it here, so a wrong file is refused before anything starts
        // (the sensors node reads it again).
        let problem = match stack::recording::read(&cfg.io.replay) {
            Err(e) => Some(format!("{e:#}")),
            Ok(t) if t.frames.is_empty() => Some("it has no sensor frames".into()),
            Ok(_) => None,
        };
        if let Some(problem) = problem {
            return Err(stack::config::ConfigError::Range {
                path: "<launch>".into(),
                error: rt_core::param::ParamError {
                    key: "io.replay".into(),
                    value: cfg.io.replay.display().to_string(),
                    expected: format!(
                        "a recording with sensor frames (a run folder's recording.mcap): {problem}"
                    ),
                },
            }
            .into());
        }
    }
    if cfg.live.enabled {
        // Refuse an address the view cannot listen on before anything is
        // made (the view binds it again once the run folder exists).
        std::net::TcpListener::bind(cfg.live.address)
            .with_context(|| tape::live::cannot_listen(cfg.live.address))?;
    }
    if cfg.bridge.enabled {
        // The bridge's binary, users and grants, and its address, before
        // anything is made.
        crate::remote::binary()?;
        bridge::check_users(&cfg).map_err(|e| stack::config::ConfigError::Syntax {
            path: "<launch>".into(),
            message: format!("{e:#}"),
        })?;
        if let Some(addr) = cfg.bridge.listen_addr() {
            std::net::TcpListener::bind(addr).with_context(|| {
                format!(
                    "the bridge cannot listen on {} (is the port taken, or the address not \
                     this machine's?)",
                    cfg.bridge.listen
                )
            })?;
        }
    }
    let stem = match cfg.io.backend {
        IoBackend::Sim => "launch-active",
        IoBackend::Udp => "launch-udp",
        IoBackend::Replay => "launch-replay",
    };
    let dir = new_run_dir(&opts.out, stem)?;
    let config_path = dir.join("config.toml");
    std::fs::write(&config_path, cfg.to_toml())
        .with_context(|| format!("writing {}", config_path.display()))?;
    // `railsteer reset --run DIR` finds the run's services by this.
    std::fs::write(dir.join(crate::runfolder::LAUNCH_PREFIX_FILE), &prefix)
        .with_context(|| format!("writing {}", dir.display()))?;
    let plan_path = match &plan {
        Some((_, text)) => {
            let p = dir.join("faults.toml");
            std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))?;
            Some(p)
        }
        None => None,
    };
    let plan = plan.map(|(faults, _)| faults).unwrap_or_default();
    let lease = DomainLease::join(&dir, &prefix, None)?;
    let result = run_launch(
        &cfg,
        &opts,
        &dir,
        &config_path,
        &prefix,
        (&plan, plan_path.as_deref()),
    );
    lease.leave();
    let Ended {
        clean,
        exits,
        stop_note,
        run_start_ns,
        steal,
        load,
    } = result?;
    let outcome = gather(&cfg, &dir, exits, stop_note, (run_start_ns, &steal, load))?;
    Ok(LaunchOutcome {
        dir,
        summary: outcome,
        clean,
    })
}

/// Refuses, behind a UDP link, the faults that act where the launch cannot
/// reach: in the vehicle's mechanism (a jam) or on the plant node (there
/// is none; the box is another process, or another machine).
fn behind_the_link(
    cfg: &Config,
    plan: &[stack::faults::Fault],
    path: &Path,
) -> Result<(), stack::config::ConfigError> {
    use stack::faults::{FaultKind, Target};
    if cfg.io.backend != IoBackend::Udp {
        return Ok(());
    }
    for (i, f) in plan.iter().enumerate() {
        let (key, value) = if f.kind == FaultKind::ActuatorJammed {
            ("kind", f.kind.name().to_string())
        } else if f.target == Target::Node(NodeKind::Plant) {
            ("target", f.target.name())
        } else {
            continue;
        };
        return Err(stack::config::ConfigError::Range {
            path: path.to_path_buf(),
            error: rt_core::param::ParamError {
                key: format!("fault[{i}].{key}"),
                value,
                expected: "a fault of the vehicle side: with `io.backend = \"udp\"` the \
                           mechanism and the plant are behind the I/O link"
                    .into(),
            },
        });
    }
    Ok(())
}

/// How the process set's run ended.
struct Ended {
    /// Whether every node ran to the end and exited cleanly.
    clean: bool,
    /// How each node ended.
    exits: Vec<NodeExit>,
    /// Why and how it stopped.
    stop_note: String,
    /// The run clock's time when the run phase began.
    run_start_ns: u64,
    /// The kernel's steal time over the run.
    steal: crate::host::Steal,
    /// The load's command line, when one ran.
    load: Option<String>,
}

/// The nodes a launch starts: all five, or, behind a UDP link, all but the
/// plant (the vehicle is at the link's other end).
fn started_kinds(cfg: &Config) -> Vec<NodeKind> {
    NodeKind::ALL
        .into_iter()
        .filter(|&k| !(k == NodeKind::Plant && cfg.io.backend == IoBackend::Udp))
        .collect()
}

/// Starts the process set, runs it and stops it in order; the recording,
/// if any, runs beside it.
fn run_launch(
    cfg: &Config,
    opts: &LaunchOptions,
    dir: &Path,
    config_path: &Path,
    prefix: &str,
    (plan, plan_path): (&[stack::faults::Fault], Option<&Path>),
) -> anyhow::Result<Ended> {
    let stop = rt_core::exec::stop_flag()?;
    let ipc = IpcNode::new("launcher", prefix)?;
    let obs = Observer::new(&ipc)?;
    let epoch = monotonic_ns();
    // The live view, fed by the recorder (never by the nodes).
    let view = if cfg.live.enabled {
        let name = format!(
            "railsteer {}",
            dir.file_name().unwrap_or_default().to_string_lossy()
        );
        let v = crate::live::start_view(cfg, name, wall_ns_at(epoch), "")?;
        // For tools that attach to the run: where its view listens.
        let url = dir.join(LIVE_URL);
        std::fs::write(&url, v.url()).with_context(|| format!("writing {}", url.display()))?;
        Some(v)
    } else {
        None
    };
    // The bridge to other computers, fed by the recorder too.
    let bridge = if cfg.bridge.enabled {
        match bridge::Bridge::start(cfg, dir, epoch) {
            Ok(b) => Some(b),
            Err(e) => {
                if let Some(v) = view {
                    v.finish();
                }
                return Err(e);
            }
        }
    } else {
        None
    };
    // The recorder subscribes before any node publishes.
    let recorder = if cfg.recording.enabled || view.is_some() || bridge.is_some() {
        Some(stack::recording::LaunchRecorder::start(
            stack::recording::RecorderOutputs {
                file: cfg
                    .recording
                    .enabled
                    .then(|| (dir.join(stack::recording::FILE), cfg.to_toml())),
                feeds: view
                    .iter()
                    .map(tape::live::LiveView::feed)
                    .chain(bridge.iter().map(bridge::Bridge::feed))
                    .collect(),
            },
            prefix,
            wall_ns_at(epoch),
        )?)
    } else {
        None
    };
    let exe = std::env::current_exe().context("finding the railsteer binary")?;
    let peer = if cfg.io.backend == IoBackend::Udp && cfg.io.peer == IoPeer::HilPeer {
        Some(spawn_peer(&exe, config_path, dir, epoch)?)
    } else {
        None
    };
    let mut set = ProcessSet {
        cfg,
        command: NodeCommand {
            exe,
            config_path,
            prefix,
            dir,
            plan_path,
        },
        epoch,
        stop,
        obs,
        children: Vec::new(),
        peer,
    };

    // Start in dependency order, each once the one before is up; then the
    // load, if asked for.
    let started = started_kinds(cfg)
        .into_iter()
        .try_for_each(|k| set.start(k))
        .and_then(|()| {
            report_attestations(cfg, dir);
            opts.load
                .then(|| load::Load::start(dir, cfg.run.duration_s))
                .transpose()
        });
    let load = match started {
        Ok(load) => load,
        Err(e) => {
            set.abort();
            if let Some(r) = recorder {
                let _ = r.finish();
            }
            if let Some(v) = view {
                v.finish();
            }
            if let Some(b) = bridge {
                b.finish(cfg, dir);
            }
            drop(set);
            drop(ipc);
            return Err(e);
        }
    };

    let mut notifier = notify::Notifier::from_env();
    notifier.ready(&format!(
        "every node up, the run begins: {} s in {}",
        cfg.run.duration_s,
        dir.display()
    ));
    // The live status for `railsteer monitor`; a launch runs without it
    // when the socket cannot be made.
    let mut live = crate::live::LiveServer::bind(dir)
        .map_err(|e| tracing::warn!("no live status for `railsteer monitor`: {e}"))
        .ok();
    // `railsteer reset` (and the bridge's remote reset) ask here.
    let mut control = crate::reset::ControlServer::bind(dir)
        .map_err(|e| tracing::warn!("no control socket for `railsteer reset`: {e}"))
        .ok();
    let mut signals = SignalFaults::new(plan, cfg);
    let mut run = set.watch(
        &mut signals,
        opts.status,
        &mut notifier,
        &mut live,
        &mut control,
    );
    drop(control);
    drop(live);
    tracing::info!("stopping: {}", run.reason);
    notifier.stopping(&run.reason);
    signals.release(&mut set.children);
    if !plan.is_empty() {
        // When each signal went out, in plant time (a campaign measures
        // detection from there).
        let sent = serde_json::to_string(&signals.sent_s).unwrap_or_default();
        let _ = std::fs::write(dir.join("nodes").join("signals.json"), sent);
    }
    let note = set.stop(&mut run);
    let load = load.map(|l| {
        let command = l.command.clone();
        l.stop(dir);
        command
    });
    let clean = run.exits.iter().all(|e| e.clean);
    if let Some(r) = recorder {
        finish_recording(r, dir, cfg.recording.enabled);
    }
    if let Some(v) = view {
        let stats = v.finish();
        tracing::info!(
            "live view: {} messages served, {} dropped behind, at most {} client(s)",
            stats.messages,
            stats.dropped,
            stats.clients_max
        );
        let _ = std::fs::write(
            dir.join("nodes").join("live.json"),
            serde_json::to_string_pretty(&stats).unwrap_or_default(),
        );
    }
    if let Some(b) = bridge {
        let stats = b.finish(cfg, dir);
        tracing::info!(
            "bridge: {} samples and {} log entries published, {} dropped behind; {}",
            stats.samples,
            stats.log_entries,
            stats.dropped,
            stats.exit
        );
    }
    drop(set);
    drop(ipc);
    Ok(Ended {
        clean,
        exits: run.exits,
        stop_note: format!("{}; {note}", run.reason),
        run_start_ns: run.run_start_ns,
        steal: std::mem::take(&mut run.steal),
        load,
    })
}

/// Reads back what each node's real-time set-up got, writes the table to
/// `attestation.txt` and shows it; warns of every part refused.
fn report_attestations(cfg: &Config, dir: &Path) {
    let attestations: Vec<Attestation> = started_kinds(cfg)
        .iter()
        .filter_map(|k| {
            read_json(
                &dir.join("nodes")
                    .join(format!("{}.attestation.json", k.name())),
            )
            .ok()
        })
        .collect();
    let table = rt::table(&attestations);
    let _ = std::fs::write(dir.join("attestation.txt"), &table);
    crate::errln!("real-time set-up, as the kernel reports it:\n{table}");
    for a in attestations.iter().filter(|a| !a.complete()) {
        tracing::warn!(
            "node `{}` runs without part of its real-time set-up: {}",
            a.node,
            a.refused.join("; ")
        );
    }
}

/// Ends the recording and writes its counts to `nodes/recorder.json`.
fn finish_recording(recorder: stack::recording::LaunchRecorder, dir: &Path, to_file: bool) {
    match recorder.finish() {
        Ok(stats) => {
            tracing::info!(
                "recorded {} messages to {} ({} missed)",
                stats.messages,
                if to_file {
                    stack::recording::FILE
                } else {
                    "the live view only"
                },
                stats.lost
            );
            let _ = std::fs::write(
                dir.join("nodes").join("recorder.json"),
                serde_json::to_string_pretty(&stats).unwrap_or_default(),
            );
        }
        Err(e) => tracing::warn!("the recording is incomplete: {e:#}"),
    }
}
