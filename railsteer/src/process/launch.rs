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

use super::node::{
    read_json, read_report, NodeReport, PlantReport, SupervisorReport, EXIT_RT_REFUSED,
};
use crate::config::{Config, IoBackend, IoPeer};
use crate::runfolder::{new_run_dir, write_launch_run};
use crate::simrun::SimOutcome;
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
use std::io::{IsTerminal, Write as _};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::Ordering;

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

/// The launcher's view of one child.
struct Child_ {
    kind: NodeKind,
    child: Child,
    exit: Option<NodeExit>,
}

fn describe_status(s: std::process::ExitStatus) -> (String, bool) {
    if let Some(code) = s.code() {
        let what = if code == EXIT_RT_REFUSED {
            format!("exit code {code} (real-time set-up refused and launch.require-rt = true)")
        } else {
            format!("exit code {code}")
        };
        (what, code == 0)
    } else if let Some(sig) = s.signal() {
        let name = nix::sys::signal::Signal::try_from(sig)
            .map(|s| s.as_str().to_string())
            .unwrap_or_else(|_| format!("signal {sig}"));
        (format!("killed by {name}"), false)
    } else {
        ("ended".into(), false)
    }
}

/// The launcher's ports: it publishes the control topic and observes every
/// other topic, like any subscriber (it never touches a node's loop).
struct Observer {
    control: IpcPublisher<LaunchControl>,
    control_seq: u64,
    truth: IpcSubscriber<PlantTruth>,
    frames: IpcSubscriber<SensorFrame>,
    commands: IpcSubscriber<ControlCommand>,
    permits: IpcSubscriber<Permit>,
    states: IpcSubscriber<ActuatorState>,
    health: Vec<(NodeKind, IpcSubscriber<NodeHealth>)>,
    last_truth: Option<PlantTruth>,
    last_frame: Option<SensorFrame>,
    last_command: Option<ControlCommand>,
    last_permit: Option<Permit>,
    last_state: Option<ActuatorState>,
    last_health: [NodeHealth; 5],
    ready: [bool; 5],
    /// Plant time when no plant node publishes it (behind a UDP link): the
    /// time since the run began.
    clock_time_ns: Option<u64>,
}

impl Observer {
    fn new(ipc: &IpcNode) -> anyhow::Result<Self> {
        Ok(Self {
            control: ipc.publisher(topic::CONTROL)?,
            control_seq: 0,
            truth: ipc.subscriber(topic::TRUTH)?,
            frames: ipc.subscriber(topic::FRAME)?,
            commands: ipc.subscriber(topic::COMMAND)?,
            permits: ipc.subscriber(topic::PERMIT)?,
            states: ipc.subscriber(topic::STATE)?,
            health: NodeKind::ALL
                .iter()
                .map(|&k| Ok((k, ipc.subscriber(&topic::health(k))?)))
                .collect::<anyhow::Result<_>>()?,
            last_truth: None,
            last_frame: None,
            last_command: None,
            last_permit: None,
            last_state: None,
            last_health: [NodeHealth::default(); 5],
            ready: [false; 5],
            clock_time_ns: None,
        })
    }

    fn publish(&mut self, phase: Phase, ended: u8, now_ns: u64) {
        self.control_seq += 1;
        let t = self.last_truth.unwrap_or_default();
        let _ = self.control.send(&LaunchControl {
            header: Header {
                seq: self.control_seq,
                stamp_ns: now_ns,
                origin_ns: 0,
            },
            phase: phase as u8,
            ended,
            plant_time_ns: self.clock_time_ns.unwrap_or(t.sim_time_ns),
            position_m: t.position_m,
            ..LaunchControl::default()
        });
    }

    /// Takes what arrived; returns the actuator state if a new one came.
    fn poll(&mut self) -> Option<ActuatorState> {
        if let Some(t) = self.truth.latest() {
            self.last_truth = Some(t);
            self.ready[NodeKind::Plant as usize] = true;
        }
        if let Some(f) = self.frames.latest() {
            self.last_frame = Some(f);
            self.ready[NodeKind::Sensors as usize] = true;
        }
        if let Some(p) = self.permits.latest() {
            self.last_permit = Some(p);
            self.ready[NodeKind::Supervisor as usize] = true;
        }
        if let Some(c) = self.commands.latest() {
            self.last_command = Some(c);
            self.ready[NodeKind::Controller as usize] = true;
        }
        let state = self.states.latest();
        if let Some(s) = state {
            self.last_state = Some(s);
            self.ready[NodeKind::Actuators as usize] = true;
        }
        for (k, h) in &mut self.health {
            if let Some(v) = h.latest() {
                self.last_health[*k as usize] = v;
            }
        }
        state
    }

    /// The one-line status: elapsed time, position, mode, offsets against
    /// their references, missed deadlines and lost samples of all nodes.
    fn status_line(&self, elapsed_s: f64) -> String {
        let mode = self
            .last_permit
            .map_or("-", |p| Mode::from_u8(p.mode).name());
        // The true offsets; behind a UDP link (no plant) the measured ones,
        // the mean of the two channels.
        let f = self.last_frame.unwrap_or_default();
        let y_mm = |w: usize| match self.last_truth {
            Some(t) => t.wheelsets[w].lateral_m * 1e3,
            None => 0.5 * (f.offset_a_m[w] + f.offset_b_m[w]) * 1e3,
        };
        let mut offsets = String::new();
        for w in 0..WHEELSETS {
            let r = self.last_command.map_or(0.0, |c| c.reference_m[w] * 1e3);
            offsets.push_str(&format!(" {:+5.2}/{r:+5.2}", y_mm(w)));
        }
        let misses: u64 = self.last_health.iter().map(|h| h.deadline_misses).sum();
        let lost: u64 = self.last_health.iter().map(|h| h.lost_samples).sum();
        let (place, what) = match self.last_truth {
            Some(t) => (
                format!(
                    "sim {:6.2} s  x {:7.1} m",
                    t.sim_time_ns as f64 * 1e-9,
                    t.position_m
                ),
                "y/yref",
            ),
            None => (
                format!(
                    "run {:6.2} s",
                    self.clock_time_ns.unwrap_or(0) as f64 * 1e-9
                ),
                "measured/ref",
            ),
        };
        format!(
            "t {elapsed_s:6.1} s  {place}  {mode:<7}  {what} mm{offsets}  missed {misses}  lost {lost}"
        )
    }
}

/// Sleeps `ms` milliseconds on the monotonic clock (the launcher is not on
/// the 1 kHz path).
fn nap(ms: u64) {
    sleep_until(monotonic_ns() + ms * 1_000_000);
}

/// The generated prefixes (`rs<pid>_<n>_`) that have files in /dev/shm and
/// whose launcher (the pid in the name) is no longer running.
fn generated_prefixes_in_shm() -> Vec<String> {
    let mut found: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter_map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    let rest = name.strip_prefix("rs")?;
                    let (pid, rest) = rest.split_once('_')?;
                    let (n, _) = rest.split_once('_')?;
                    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
                    let gone = !Path::new("/proc").join(pid).exists();
                    (digits(pid) && digits(n) && gone).then(|| format!("rs{pid}_{n}_"))
                })
                .collect()
        })
        .unwrap_or_default();
    found.sort();
    found.dedup();
    found
}

/// Removes what earlier launches left when every process of theirs died
/// without cleaning up (a power cut, the whole process group killed at
/// once): the resources of each generated prefix whose launcher is gone
/// and which has no live node.
fn remove_stale_runs() {
    for prefix in generated_prefixes_in_shm() {
        if rt_core::ipc::alive_nodes(&prefix) == Ok(0) {
            match rt_core::ipc::remove_domain_leftovers(&prefix) {
                Ok(true) => tracing::info!("removed stale iceoryx2 resources of `{prefix}`"),
                Ok(false) => {}
                Err(e) => tracing::warn!("cannot remove stale `{prefix}`: {e}"),
            }
        }
    }
}

/// The wall-clock time (Unix ns) at the monotonic instant `mono_ns`: what
/// a recording's `log_time` counts from, so viewers show real dates.
fn wall_ns_at(mono_ns: u64) -> u64 {
    crate::recording::wall_clock_ns().saturating_sub(monotonic_ns().saturating_sub(mono_ns))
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
        return Err(crate::config::ConfigError::Range {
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
        return Err(crate::config::ConfigError::Range {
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
            return Err(crate::config::ConfigError::Range {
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
            let plan = crate::faults::FaultPlan::load(p)?;
            behind_the_link(&cfg, &plan, p)?;
            Some((plan, std::fs::read_to_string(p)?))
        }
        None => None,
    };
    if cfg.io.backend == IoBackend::Replay {
        // Read it here, so a wrong file is refused before anything starts
        // (the sensors node reads it again).
        let problem = match crate::recording::read(&cfg.io.replay) {
            Err(e) => Some(format!("{e:#}")),
            Ok(t) if t.frames.is_empty() => Some("it has no sensor frames".into()),
            Ok(_) => None,
        };
        if let Some(problem) = problem {
            return Err(crate::config::ConfigError::Range {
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
    std::fs::write(dir.join("prefix"), &prefix)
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
    let lease = DomainLease::join(&dir, &prefix)?;
    let result = run_launch(
        &cfg,
        &opts,
        &dir,
        &config_path,
        &prefix,
        (&plan, plan_path.as_deref()),
    );
    lease.leave();
    let (clean, exits, stop_note, run_start_ns) = result?;
    let outcome = gather(&cfg, &dir, exits, stop_note, run_start_ns)?;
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
    plan: &[crate::faults::Fault],
    path: &Path,
) -> Result<(), crate::config::ConfigError> {
    use crate::faults::{FaultKind, Target};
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
        return Err(crate::config::ConfigError::Range {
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

/// Clean, the exits, how it stopped, and the run clock's time when the run
/// phase began.
type Ran = (bool, Vec<NodeExit>, String, u64);

/// The nodes a launch starts: all five, or, behind a UDP link, all but the
/// plant (the vehicle is at the link's other end).
fn started_kinds(cfg: &Config) -> Vec<NodeKind> {
    NodeKind::ALL
        .into_iter()
        .filter(|&k| !(k == NodeKind::Plant && cfg.io.backend == IoBackend::Udp))
        .collect()
}

/// Starts `railsteer hil-peer` for a launch: outside the iceoryx2 set, in
/// the run folder's `peer/`, on the run's clock.
fn spawn_peer(exe: &Path, config_path: &Path, dir: &Path, epoch: u64) -> anyhow::Result<Child> {
    Command::new(exe)
        .arg("hil-peer")
        .arg("--config")
        .arg(config_path)
        .arg("--dir")
        .arg(dir.join("peer"))
        .arg("--epoch-ns")
        .arg(epoch.to_string())
        .arg("--launcher-pid")
        .arg(std::process::id().to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .process_group(0)
        .spawn()
        .context("cannot start `railsteer hil-peer`")
}

/// Stops the peer once the nodes are gone: SIGTERM (it writes its run
/// folder), then SIGKILL after `launch.stop-timeout-s`.
fn stop_peer(peer: &mut Child, cfg: &Config) -> NodeExit {
    let pid = nix::unistd::Pid::from_raw(peer.id() as i32);
    let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
    let t0 = monotonic_ns();
    let limit = (cfg.launch.stop_timeout_s * 1e9) as u64;
    let status = loop {
        match peer.try_wait() {
            Ok(Some(s)) => break Some(s),
            Ok(None) if monotonic_ns() - t0 < limit => nap(5),
            _ => {
                tracing::warn!(
                    "hil-peer did not exit within {} s: killing it",
                    cfg.launch.stop_timeout_s
                );
                let _ = peer.kill();
                break peer.wait().ok();
            }
        }
    };
    let (how, clean) = status.map_or(("killed".into(), false), describe_status);
    NodeExit {
        node: "hil-peer".into(),
        how,
        clean,
        at_s: None,
    }
}

fn run_launch(
    cfg: &Config,
    opts: &LaunchOptions,
    dir: &Path,
    config_path: &Path,
    prefix: &str,
    (plan, plan_path): (&[crate::faults::Fault], Option<&Path>),
) -> anyhow::Result<Ran> {
    let stop = rt_core::exec::stop_flag()?;
    let ipc = IpcNode::new("launcher", prefix)?;
    let mut obs = Observer::new(&ipc)?;
    let epoch = monotonic_ns();
    let now = || monotonic_ns().saturating_sub(epoch);
    // The recorder subscribes before any node publishes.
    let recorder = if cfg.recording.enabled {
        Some(crate::recording::LaunchRecorder::start(
            &dir.join(crate::recording::FILE),
            &cfg.to_toml(),
            prefix,
            wall_ns_at(epoch),
        )?)
    } else {
        None
    };
    let exe = std::env::current_exe().context("finding the railsteer binary")?;
    let mut children: Vec<Child_> = Vec::new();
    let ready_timeout_ns = (cfg.launch.ready_timeout_s * 1e9) as u64;
    let hil = cfg.io.backend == IoBackend::Udp;
    let mut peer = if hil && cfg.io.peer == IoPeer::HilPeer {
        Some(spawn_peer(&exe, config_path, dir, epoch)?)
    } else {
        None
    };

    // Start in dependency order, each once the one before is up.
    let mut started_ok = Ok(());
    for kind in started_kinds(cfg) {
        let mut cmd = Command::new(&exe);
        cmd.arg("node").arg(kind.name());
        if let Some(p) = plan_path {
            cmd.arg("--faults").arg(p);
        }
        let spawned = cmd
            .arg("--config")
            .arg(config_path)
            .arg("--prefix")
            .arg(prefix)
            .arg("--epoch-ns")
            .arg(epoch.to_string())
            .arg("--dir")
            .arg(dir)
            .arg("--launcher-pid")
            .arg(std::process::id().to_string())
            .stdin(Stdio::null())
            .process_group(0)
            .spawn();
        let child = match spawned {
            Ok(c) => c,
            Err(e) => {
                started_ok = Err(anyhow::anyhow!("cannot start node `{}`: {e}", kind.name()));
                break;
            }
        };
        tracing::debug!(node = kind.name(), pid = child.id(), "started");
        children.push(Child_ {
            kind,
            child,
            exit: None,
        });
        let since = now();
        let up = loop {
            obs.publish(Phase::Hold, 0, now());
            obs.poll();
            if obs.ready[kind as usize] {
                break Ok(());
            }
            let c = children.last_mut().expect("just pushed");
            if let Ok(Some(status)) = c.child.try_wait() {
                let (what, _) = describe_status(status);
                break Err(anyhow::anyhow!(
                    "node `{}` ended while coming up: {what}",
                    kind.name()
                ));
            }
            if let Some(Ok(Some(status))) = peer.as_mut().map(|p| p.try_wait()) {
                let (what, _) = describe_status(status);
                break Err(anyhow::anyhow!(
                    "`railsteer hil-peer` ended while the set came up: {what} (see its log above)"
                ));
            }
            if now() - since > ready_timeout_ns {
                let hint = match (hil, kind) {
                    (true, NodeKind::Sensors) => format!(
                        "; is the I/O box sending measurements from {} to {}?",
                        cfg.io.box_sensors_addr, cfg.io.sensors_addr
                    ),
                    (true, NodeKind::Actuators) => format!(
                        "; is the I/O box sending feedback from {} to {}?",
                        cfg.io.box_actuators_addr, cfg.io.actuators_addr
                    ),
                    _ => String::new(),
                };
                break Err(anyhow::anyhow!(
                    "node `{}` did not come up within {} s (no sample on `{}`){hint}",
                    kind.name(),
                    cfg.launch.ready_timeout_s,
                    ready_topic(kind)
                ));
            }
            if stop.load(Ordering::Relaxed) {
                break Err(anyhow::anyhow!(
                    "interrupted while starting `{}`",
                    kind.name()
                ));
            }
            nap(2);
        };
        if let Err(e) = up {
            started_ok = Err(e);
            break;
        }
    }
    if let Err(e) = started_ok {
        shut_down(&mut obs, &mut children, cfg, &now, 0);
        if let Some(p) = &mut peer {
            stop_peer(p, cfg);
        }
        if let Some(r) = recorder {
            let _ = r.finish();
        }
        drop(obs);
        drop(ipc);
        return Err(e);
    }

    // Attestation: what each node really got.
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
    eprintln!("real-time set-up, as the kernel reports it:\n{table}");
    for a in attestations.iter().filter(|a| !a.complete()) {
        tracing::warn!(
            "node `{}` runs without part of its real-time set-up: {}",
            a.node,
            a.refused.join("; ")
        );
    }

    // Run.
    let duration_ns = (cfg.run.duration_s * 1e9) as u64;
    let run_start = now();
    let mut ended: u8 = 0;
    let mut exits = Vec::new();
    let show_status = opts.status && std::io::stderr().is_terminal();
    let mut last_status = 0u64;
    let mut next = monotonic_ns();
    let tick_ns = cfg.run.tick_us * 1000;
    let mut signals = SignalFaults::new(plan, cfg);
    let mut peer_exit = None;
    let reason = loop {
        if hil {
            obs.clock_time_ns = Some(now() - run_start);
        }
        obs.publish(Phase::Run, ended, now());
        obs.poll();
        if let Some(t) = obs.clock_time_ns {
            signals.apply(t / tick_ns, 0.0, &mut children);
        } else if let Some(t) = obs.last_truth {
            signals.apply(t.sim_time_ns / tick_ns, t.position_m, &mut children);
        }
        for c in children.iter_mut().filter(|c| c.exit.is_none()) {
            if let Ok(Some(status)) = c.child.try_wait() {
                let (what, ok) = describe_status(status);
                let e = NodeExit {
                    node: c.kind.name().into(),
                    how: what.clone(),
                    clean: ok,
                    // Run-clock seconds here; plant time once gathered.
                    at_s: Some(now() as f64 * 1e-9),
                };
                if show_status {
                    eprint!("\r\x1b[2K");
                }
                tracing::warn!("node `{}` ended during the run: {what}", c.kind.name());
                ended |= c.kind.bit();
                c.exit = Some(e.clone());
                exits.push(e);
            }
        }
        let sim_ns = obs
            .clock_time_ns
            .unwrap_or(obs.last_truth.map_or(0, |t| t.sim_time_ns));
        if sim_ns >= duration_ns {
            break "end of the scenario".to_string();
        }
        if let Some(Ok(Some(status))) = peer.as_mut().map(|p| p.try_wait()) {
            // Ending before the launch told it to is never clean.
            let (how, _) = describe_status(status);
            peer_exit = Some(NodeExit {
                node: "hil-peer".into(),
                how: how.clone(),
                clean: false,
                at_s: Some(now() as f64 * 1e-9),
            });
            break format!("the hil-peer ended: {how}");
        }
        if stop.load(Ordering::Relaxed) {
            break "stop requested (signal)".to_string();
        }
        if ended & NodeKind::Plant.bit() != 0 {
            break "the plant ended".to_string();
        }
        if now() - run_start > duration_ns + 10_000_000_000 {
            break "the scenario did not end within 10 s of its duration".to_string();
        }
        if show_status && now() - last_status >= 100_000_000 {
            last_status = now();
            let line = obs.status_line((now() - run_start) as f64 * 1e-9);
            eprint!("\r\x1b[2K{line}");
            let _ = std::io::stderr().flush();
        }
        next += 5_000_000;
        sleep_until(next);
    };
    if show_status {
        eprintln!();
    }
    tracing::info!("stopping: {reason}");
    signals.release(&mut children);
    if !plan.is_empty() {
        // When each signal went out, in plant time (a campaign measures
        // detection from there).
        let sent = serde_json::to_string(&signals.sent_s).unwrap_or_default();
        let _ = std::fs::write(dir.join("nodes").join("signals.json"), sent);
    }
    let note = shut_down(&mut obs, &mut children, cfg, &now, ended);
    for c in &children {
        if let Some(e) = &c.exit {
            if !exits.iter().any(|x: &NodeExit| x.node == e.node) {
                exits.push(e.clone());
            }
        }
    }
    if let Some(p) = &mut peer {
        // After the nodes: the box's watchdog has seen the demands stop.
        exits.push(peer_exit.unwrap_or_else(|| stop_peer(p, cfg)));
    }
    let clean = exits.iter().all(|e| e.clean);
    if let Some(r) = recorder {
        match r.finish() {
            Ok(stats) => {
                tracing::info!(
                    "recorded {} messages to {} ({} missed)",
                    stats.messages,
                    crate::recording::FILE,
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
    drop(obs);
    drop(ipc);
    Ok((clean, exits, format!("{reason}; {note}"), run_start))
}

/// The faults of a plan that the launcher applies by signal: a node killed
/// (SIGKILL), frozen (SIGSTOP, then SIGCONT after its duration), the
/// supervisor killed.
struct SignalFaults {
    injector: crate::faults::SimInjector,
    injector_tick_s: f64,
    faults: Vec<crate::faults::Fault>,
    done: Vec<bool>,
    /// Frozen nodes and the monotonic time to thaw them.
    frozen: Vec<(NodeKind, u64)>,
    /// Plant time (s) at which each fault's signal went out.
    pub sent_s: Vec<Option<f64>>,
}

impl SignalFaults {
    fn new(plan: &[crate::faults::Fault], cfg: &Config) -> Self {
        Self {
            injector: crate::faults::SimInjector::new(plan, cfg.run.tick_us as f64 * 1e-6, 0, 0.0),
            injector_tick_s: cfg.run.tick_us as f64 * 1e-6,
            faults: plan.to_vec(),
            done: vec![false; plan.len()],
            frozen: Vec::new(),
            sent_s: vec![None; plan.len()],
        }
    }

    fn signal(children: &[Child_], kind: NodeKind, sig: nix::sys::signal::Signal) {
        if let Some(c) = children.iter().find(|c| c.kind == kind && c.exit.is_none()) {
            let pid = nix::unistd::Pid::from_raw(c.child.id() as i32);
            if let Err(e) = nix::sys::signal::kill(pid, sig) {
                tracing::warn!("fault plan: {sig} to `{}`: {e}", kind.name());
            } else {
                tracing::info!("fault plan: {sig} to `{}`", kind.name());
            }
        }
    }

    fn apply(&mut self, tick: u64, position_m: f64, children: &mut [Child_]) {
        let tick_s = self.injector_tick_s;
        use crate::faults::{FaultKind, Target};
        use nix::sys::signal::Signal;
        self.injector.advance(tick, position_m);
        for (i, f) in self.faults.iter().enumerate() {
            if self.done[i] || self.injector.started[i].is_none() {
                continue;
            }
            let Target::Node(kind) = f.target else {
                self.done[i] = true;
                continue;
            };
            match f.kind {
                FaultKind::Killed | FaultKind::SupervisorKilled => {
                    Self::signal(children, kind, Signal::SIGKILL);
                    self.sent_s[i] = Some(tick as f64 * tick_s);
                }
                FaultKind::Frozen => {
                    Self::signal(children, kind, Signal::SIGSTOP);
                    self.sent_s[i] = Some(tick as f64 * tick_s);
                    let d = f.duration_s.unwrap_or(0.0);
                    self.frozen.push((kind, monotonic_ns() + (d * 1e9) as u64));
                }
                _ => {}
            }
            self.done[i] = true;
        }
        let now = monotonic_ns();
        self.frozen.retain(|&(kind, until)| {
            if now >= until {
                Self::signal(children, kind, Signal::SIGCONT);
                false
            } else {
                true
            }
        });
    }

    /// Thaws every node still frozen, so the orderly stop reaches it.
    fn release(&mut self, children: &mut [Child_]) {
        for (kind, _) in self.frozen.drain(..) {
            Self::signal(children, kind, nix::sys::signal::Signal::SIGCONT);
        }
    }
}

fn ready_topic(kind: NodeKind) -> &'static str {
    match kind {
        NodeKind::Plant => topic::TRUTH,
        NodeKind::Sensors => topic::FRAME,
        NodeKind::Supervisor => topic::PERMIT,
        NodeKind::Actuators => topic::STATE,
        NodeKind::Controller => topic::COMMAND,
    }
}

/// The orderly stop: withdraw, confirm zero force, exit, reap; kill what
/// does not exit in time. Returns a note of how it went.
fn shut_down(
    obs: &mut Observer,
    children: &mut [Child_],
    cfg: &Config,
    now: &dyn Fn() -> u64,
    ended: u8,
) -> String {
    let alive = |children: &mut [Child_], kind: NodeKind| {
        children
            .iter_mut()
            .find(|c| c.kind == kind)
            .is_some_and(|c| matches!(c.child.try_wait(), Ok(None)))
    };
    let mut note = String::new();
    // 1. Withdraw: the supervisor goes passive; the actuators ramp down.
    let t0 = now();
    let mut confirmed = !alive(children, NodeKind::Actuators);
    let withdraw_limit = 1_000_000_000u64;
    while !confirmed && now() - t0 < withdraw_limit {
        obs.publish(Phase::Withdraw, ended, now());
        if let Some(s) = obs.poll() {
            // A state stamped after the withdrawal began, with no permit
            // and no force, is the confirmation.
            confirmed = s.enabled.iter().all(|&e| e == 0) && s.force_n.iter().all(|&f| f == 0.0);
        }
        if !alive(children, NodeKind::Actuators) {
            break;
        }
        nap(2);
    }
    if confirmed {
        note.push_str(&format!(
            "actuators confirmed zero force {:.0} ms after the withdrawal",
            (now() - t0) as f64 * 1e-6
        ));
    } else if !alive(children, NodeKind::Actuators) {
        note.push_str("actuators had ended (their drives de-energised)");
    } else {
        note.push_str("actuators did not confirm zero force within 1 s");
    }
    // 2. Exit: every node leaves its loop and writes its report.
    let t1 = now();
    let limit = (cfg.launch.stop_timeout_s * 1e9) as u64;
    loop {
        obs.publish(Phase::Exit, ended, now());
        let mut all = true;
        for c in children.iter_mut() {
            if c.exit.is_none() {
                match c.child.try_wait() {
                    Ok(Some(status)) => {
                        let (how, clean) = describe_status(status);
                        c.exit = Some(NodeExit {
                            node: c.kind.name().into(),
                            how,
                            clean,
                            at_s: None,
                        });
                    }
                    _ => all = false,
                }
            }
        }
        if all {
            break;
        }
        if now() - t1 > limit {
            for c in children.iter_mut().filter(|c| c.exit.is_none()) {
                tracing::warn!(
                    "node `{}` did not exit within {} s: killing it",
                    c.kind.name(),
                    cfg.launch.stop_timeout_s
                );
                let _ = c.child.kill();
                let status = c.child.wait();
                c.exit = Some(NodeExit {
                    node: c.kind.name().into(),
                    how: status.map_or("killed".into(), |s| {
                        format!("{} at the stop timeout", describe_status(s).0)
                    }),
                    clean: false,
                    at_s: None,
                });
            }
            break;
        }
        nap(2);
    }
    note
}

/// Builds the run folder's contents from what the nodes wrote.
fn gather(
    cfg: &Config,
    dir: &Path,
    mut exits: Vec<NodeExit>,
    stop: String,
    run_start_ns: u64,
) -> anyhow::Result<Summary> {
    let plant: PlantReport = match (cfg.io.backend, cfg.io.peer) {
        (IoBackend::Udp, IoPeer::External) => PlantReport {
            // The vehicle is behind the link: its time series is the box's.
            rows: Vec::new(),
            outer_is_left: crate::simrun::build_plant(cfg, plant::Variant::Active)
                .track()
                .dominant_curvature_1pm()
                >= 0.0,
            ticks: 0,
            run_start_ns,
        },
        (IoBackend::Udp, IoPeer::HilPeer) => {
            let mut p: PlantReport = read_json(&dir.join("peer").join("plant-rows.json"))
                .context("the hil-peer's recording (did the hil-peer end abnormally?)")?;
            fill_in_from_recording(dir, &mut p);
            p
        }
        _ => read_json(&dir.join("nodes").join("plant-rows.json"))
            .context("the plant's recording (did the plant node end abnormally?)")?,
    };
    // Every time in the summary is plant time, the rows' time axis.
    let zero_ns = plant.run_start_ns;
    for e in &mut exits {
        e.at_s = e.at_s.map(|t| t - zero_ns as f64 * 1e-9);
    }
    let sup: Option<SupervisorReport> =
        read_json(&dir.join("nodes").join("supervisor-faults.json")).ok();
    let reports: Vec<NodeReport> = NodeKind::ALL
        .iter()
        .filter_map(|&k| read_report(dir, k).ok())
        .collect();
    let mut links: std::collections::BTreeMap<String, iolink::Counters> = reports
        .iter()
        .filter_map(|r| Some((r.node.clone(), r.link?)))
        .collect();
    if let Ok(p) = read_json::<crate::hil_peer::PeerReport>(&dir.join("peer").join("peer.json")) {
        links.insert("hil-peer".into(), p.demands);
    }
    let vehicle = crate::simrun::build_plant(cfg, plant::Variant::Active)
        .vehicle()
        .clone();
    let final_mode = sup.as_ref().map(|s| match s.mode_before_stop.as_str() {
        "active" => Mode::Active,
        "arming" => Mode::Arming,
        "latched" => Mode::Latched,
        _ => Mode::Passive,
    });
    let outcome = SimOutcome {
        variant: plant::Variant::Active,
        rows: plant.rows,
        outer_is_left: plant.outer_is_left,
        ticks: plant.ticks,
        vehicle,
        controller: Some(cfg.controller.kind),
        final_mode,
        faults: sup
            .map(|s| s.faults)
            .unwrap_or_default()
            .into_iter()
            .map(|mut f| {
                f.detected_ns = f.detected_ns.saturating_sub(zero_ns);
                f.evidence_ns = f.evidence_ns.saturating_sub(zero_ns);
                f
            })
            .collect(),
        final_point: None,
        final_stroke_held: [false; rt_core::msg::WHEELSETS],
    };
    let launch = LaunchSummary {
        deadline_misses: reports
            .iter()
            .map(|r| (r.node.clone(), r.deadline_misses))
            .collect(),
        lost_samples: reports
            .iter()
            .map(|r| (r.node.clone(), r.lost_samples))
            .collect(),
        attestation: reports.iter().map(|r| r.attestation.clone()).collect(),
        timing: reports
            .iter()
            .map(|r| (r.node.clone(), r.timing.clone()))
            .collect(),
        hops: reports
            .iter()
            .filter_map(|r| Some((r.node.clone(), r.hop.clone()?)))
            .collect(),
        loop_allocations_own: reports
            .iter()
            .map(|r| {
                let own = r.loop_allocations.saturating_sub(r.loop_loans);
                (r.node.clone(), own)
            })
            .collect(),
        loop_loans: reports
            .iter()
            .map(|r| (r.node.clone(), r.loop_loans))
            .collect(),
        cpu_s: reports.iter().map(|r| (r.node.clone(), r.cpu_s)).collect(),
        rss_mib: reports
            .iter()
            .map(|r| (r.node.clone(), r.rss_mib))
            .collect(),
        node_exits: exits,
        stop,
        io: cfg.io.backend.name().into(),
        links,
        replay: replay_comparison(cfg, dir),
    };
    Ok(write_launch_run(dir, cfg, &outcome, launch)?)
}

/// The box knows forces and permits, not the controller's references nor
/// the supervisor's mode: a launch behind the link fills both into the
/// peer's rows from its recording (the newest command and permit at each
/// row's time). Without a recording the references stay unknown and the
/// summary gives no tracking error.
fn fill_in_from_recording(dir: &Path, p: &mut PlantReport) {
    let Ok(tape) = crate::recording::read(&dir.join(crate::recording::FILE)) else {
        for r in &mut p.rows {
            if let Some(a) = &mut r.active {
                for w in &mut a.wheelsets {
                    w.reference_m = f64::NAN;
                }
            }
        }
        return;
    };
    let (mut c, mut q) = (0, 0);
    for r in &mut p.rows {
        let at = p.run_start_ns + (r.t_s * 1e9).round() as u64;
        while c + 1 < tape.commands.len() && tape.commands[c + 1].header.stamp_ns <= at {
            c += 1;
        }
        while q + 1 < tape.permits.len() && tape.permits[q + 1].header.stamp_ns <= at {
            q += 1;
        }
        let Some(a) = &mut r.active else { continue };
        if let Some(cmd) = tape.commands.get(c).filter(|x| x.header.stamp_ns <= at) {
            for (w, row) in a.wheelsets.iter_mut().enumerate() {
                row.reference_m = cmd.reference_m[w];
            }
        }
        if let Some(perm) = tape.permits.get(q).filter(|x| x.header.stamp_ns <= at) {
            a.mode = perm.mode;
        }
    }
}

/// With `io.backend = "replay"`: this run's commands against the played
/// recording's (none when either recording cannot be read).
fn replay_comparison(cfg: &Config, dir: &Path) -> Option<crate::summary::ReplayComparison> {
    if cfg.io.backend != IoBackend::Replay {
        return None;
    }
    let read = |p: &Path| {
        crate::recording::read(p)
            .map_err(|e| tracing::warn!("no replay comparison: {e:#}"))
            .ok()
    };
    let recorded = read(&cfg.io.replay)?;
    let run = read(&dir.join(crate::recording::FILE))?;
    Some(crate::summary::ReplayComparison::new(
        &cfg.io.replay,
        &recorded,
        &run,
    ))
}
