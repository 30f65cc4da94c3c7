//! One node of the process set as its own OS process (`railsteer node
//! <kind>`, as the launcher starts it).
//!
//! Start-up (allocation allowed): parent-death signal, signal flags, the
//! executor (`rt_core::exec`) with its timing thread, the node's iceoryx2
//! ports and backend, the real-time set-up and its attestation. Then the
//! executor runs the node's 1 kHz loop, which allocates nothing, takes no
//! lock and makes no system call besides iceoryx2's, the clock's and a UDP
//! backend's socket: plant, sensors and supervisor on an absolute period
//! with their phases, controller and actuators woken by their input's
//! event with a deadline. At the end (allocation allowed again) the node
//! writes its report, its histograms and, for the plant and the
//! supervisor, what the run folder needs.

pub mod io;
mod plan;
pub mod report;

use crate::config::Config;
use crate::faults::Injector;
use crate::graph::{self, Faults, Hooks, IpcTransport, Pub, Sub, Transport};
use crate::record::{ActiveRow, TimeSeries};
use actuators::ActuatorsNode;
use anyhow::{bail, Context};
use plan::{fault_gate, truth_timed};
use plant::node::PlantNode;
use report::{NodeReport, PlantReport, SupervisorReport};
use rt_core::exec::rt::Attestation;
use rt_core::exec::timing::{self, Metric};
use rt_core::exec::{Executor, RunClock, Schedule, Wake};
use rt_core::ipc::IpcNode;
use rt_core::msg::{
    topic, ActuatorState, ControlCommand, Mode, Permit, Phase, PlantTruth, SensorFrame,
};
use rt_core::port::Subscriber;
use rt_core::{Node, NodeKind};
use sensors::SensorsNode;
use serde::Serialize;
use std::cell::{Cell, RefCell};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// Exit code of a node whose real-time set-up was refused while the config
/// says `launch.require-rt = true`.
pub const EXIT_RT_REFUSED: i32 = 4;

/// How the launcher starts a node.
#[derive(Debug, Clone)]
pub struct NodeArgs {
    /// Which node.
    pub kind: NodeKind,
    /// The run's effective config (the stack's part of the file the
    /// launcher wrote).
    pub cfg: Config,
    /// The run's iceoryx2 prefix.
    pub prefix: String,
    /// The run's zero, in `CLOCK_MONOTONIC` nanoseconds.
    pub epoch_ns: u64,
    /// The run folder.
    pub dir: PathBuf,
    /// The launcher's pid: the node exits when its parent is another one.
    pub launcher_pid: u32,
    /// A fault plan to apply (only when the launch was started with one).
    pub faults: Option<PathBuf>,
}

/// How a node's process ended its loop.
enum Outcome {
    /// The real-time set-up was refused and the config requires it: the
    /// node did not run (exit [`EXIT_RT_REFUSED`]).
    RtRefused,
    /// The loop ran until the launcher said exit.
    Ran {
        /// What the real-time set-up got.
        attestation: Attestation,
        /// Input samples lost (sequence gaps).
        lost_samples: u64,
        /// The hop this node measures, e.g. `sensors -> controller`.
        hop: Option<&'static str>,
    },
}

/// One node's process: its config, its ports, the executor of its loop
/// and, when the launch injects faults, the plan.
struct Proc {
    kind: NodeKind,
    cfg: Config,
    ipc: IpcNode,
    exec: Executor,
    /// The run's fault plan, when injection is on.
    faults: Option<Rc<RefCell<Injector>>>,
    /// The plant tick as this node knows it (from truth, or from the
    /// launcher's control samples), for the plan's onsets.
    plant_tick: Rc<Cell<u64>>,
    /// Where the node writes its reports.
    nodes: PathBuf,
    /// The I/O link's counters at the end (UDP backends).
    link: Option<iolink::Counters>,
}

impl Proc {
    /// The node's iceoryx2 ports, measured against the executor's step
    /// time, with the fault plan's tap on what it publishes.
    fn transport(&self) -> IpcTransport<'_> {
        let faults = self.faults.as_ref().map(|inj| {
            let hooks: Rc<RefCell<dyn Hooks>> = inj.clone();
            Faults::new(hooks, Rc::clone(&self.plant_tick))
        });
        let timing = (self.exec.now_cell(), self.exec.probe().clone());
        IpcTransport::new(&self.ipc, self.kind, timing, faults)
    }

    /// The real-time set-up, after the ports exist, with its attestation
    /// written out; `Err(Outcome::RtRefused)` when it was refused and the
    /// config requires it (the node then exits without running).
    fn set_up_rt(&self) -> anyhow::Result<Result<Attestation, Outcome>> {
        let l = &self.cfg.launch;
        let name = self.kind.name();
        let a = self.exec.set_up_rt(name, l.rt(self.kind), l.dma_latency);
        write_json(&self.nodes.join(format!("{name}.attestation.json")), &a)?;
        if !a.complete() {
            tracing::warn!(node = name, refused = ?a.refused, "real-time set-up refused");
            if l.require_rt {
                return Ok(Err(Outcome::RtRefused));
            }
        }
        Ok(Ok(a))
    }

    /// The node's periodic schedule, at `phase_ns` into each tick.
    fn periodic(&self, phase_ns: u64) -> Schedule<'static> {
        Schedule::Periodic {
            period_ns: self.cfg.run.tick_us * 1000,
            phase_ns,
        }
    }
}

/// Runs one node until the launcher tells it to exit or a signal asks it to
/// stop; returns the process exit code.
pub fn run(args: &NodeArgs) -> anyhow::Result<i32> {
    // Die with the launcher, whatever kills it; and if it is already gone
    // (the signal would never come), do not start at all.
    nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM)
        .context("setting the parent-death signal")?;
    if nix::unistd::getppid().as_raw() as u32 != args.launcher_pid {
        bail!("the launcher (pid {}) is gone", args.launcher_pid);
    }
    let stop = rt_core::exec::stop_flag()?;
    let lease =
        rt_core::exec::domain::DomainLease::join(&args.dir, &args.prefix, Some(args.launcher_pid))?;
    let result = run_inner(args, stop);
    // Every port and the node are dropped by now.
    lease.leave();
    result
}

fn run_inner(args: &NodeArgs, stop: Arc<AtomicBool>) -> anyhow::Result<i32> {
    let cfg = args.cfg.clone();
    let kind = args.kind;
    let ipc = IpcNode::new(kind.name(), &args.prefix)?;
    let faults = match &args.faults {
        Some(path) if !cfg.launch.forbid_fault_injection => {
            let plan = crate::faults::FaultPlan::load(path)?;
            Some(Rc::new(RefCell::new(Injector::new(
                &plan,
                cfg.run.tick_us as f64 * 1e-6,
                cfg.run.seed,
                &cfg.actuators,
            ))))
        }
        Some(_) => {
            bail!("fault injection is forbidden by this config (launch.forbid-fault-injection)")
        }
        None => None,
    };
    let plant_tick = Rc::new(Cell::new(0));
    let mut exec = Executor::new(kind, &ipc, RunClock::new(args.epoch_ns), stop)?;
    if let Some(inj) = &faults {
        let time_source = match kind {
            NodeKind::Sensors | NodeKind::Actuators | NodeKind::Controller
                if truth_timed(kind, &cfg) =>
            {
                Some(ipc.subscriber(topic::TRUTH)?)
            }
            _ => None,
        };
        let gate = fault_gate(
            kind,
            &cfg,
            Rc::clone(inj),
            Rc::clone(&plant_tick),
            time_source,
        );
        exec = exec.with_gate(gate);
    }
    let nodes = args.dir.join("nodes");
    let timing_dir = args.dir.join("timing");
    std::fs::create_dir_all(&nodes).with_context(|| format!("creating {}", nodes.display()))?;
    std::fs::create_dir_all(&timing_dir)
        .with_context(|| format!("creating {}", timing_dir.display()))?;
    let mut proc = Proc {
        kind,
        cfg,
        ipc,
        exec,
        faults,
        plant_tick,
        nodes: nodes.clone(),
        link: None,
    };
    let outcome = match kind {
        NodeKind::Plant => run_plant(&mut proc)?,
        NodeKind::Sensors => run_sensors(&mut proc)?,
        NodeKind::Supervisor => run_supervisor(&mut proc)?,
        NodeKind::Actuators => run_actuators(&mut proc)?,
        NodeKind::Controller => run_controller(&mut proc)?,
    };
    let Outcome::Ran {
        attestation,
        lost_samples,
        hop,
    } = outcome
    else {
        return Ok(EXIT_RT_REFUSED);
    };
    let link = proc.link;
    let done = proc.exec.finish();
    let mut timing_pc = BTreeMap::new();
    for (name, h) in &done.histograms {
        timing::write_both(&timing_dir, &format!("{}.{name}", kind.name()), h)?;
        timing_pc.insert(name.to_string(), timing::percentiles(h));
    }
    for (name, log) in &done.interval_logs {
        timing::write_hlog(&timing_dir, &format!("{}.{name}", kind.name()), log)?;
    }
    let report = NodeReport {
        node: kind.name().into(),
        attestation,
        steps: done.steps,
        deadline_misses: done.deadline_misses,
        lost_samples,
        timing_dropped: done.timing_dropped,
        gaps: done.gaps,
        gaps_dropped: done.gaps_dropped,
        hop: hop.map(String::from),
        timing: timing_pc,
        loop_allocations: done.loop_allocations,
        loop_loans: done.loop_loans,
        cpu_s: done.cpu_s,
        rss_mib: done.rss_mib,
        link,
    };
    write_json(&nodes.join(format!("{}.json", kind.name())), &report)?;
    Ok(0)
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> anyhow::Result<()> {
    let text = serde_json::to_string(v).context("serialising a node report")?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

fn run_plant(proc: &mut Proc) -> anyhow::Result<Outcome> {
    let cfg = proc.cfg.clone();
    let tick_ns = cfg.run.tick_us * 1000;
    let ticks = (cfg.run.duration_s * 1e9 / tick_ns as f64).round() as u64;
    let every = cfg.run.record_interval_ms * 1_000_000 / tick_ns;
    let mut x = proc.transport();
    let mut node = graph::plant(&cfg, &mut x, plant::Variant::Active)?;
    let lost = x.input_lost();
    let outer_is_left = node.plant().track().dominant_curvature_1pm() >= 0.0;
    let mut permits = x.subscriber::<Permit>()?;
    let mut commands = x.subscriber::<ControlCommand>()?;
    // A second view of the actuators' state, for the record only.
    let mut seen_state = x.subscriber::<ActuatorState>()?;
    let mut recorder = TimeSeries::new(outer_is_left, (ticks / every + 2) as usize);
    let attestation = match proc.set_up_rt()? {
        Ok(a) => a,
        Err(refused) => return Ok(refused),
    };
    let mut tick = 0u64;
    let mut run_start_ns = None;
    let (mut permit, mut command) = (Permit::default(), ControlCommand::default());
    let mut actuation = ActuatorState::default();
    let observe = |recorder: &mut TimeSeries,
                   node: &PlantNode<Pub<'_, PlantTruth>, Sub<'_, ActuatorState>>,
                   actuation: &ActuatorState,
                   permit: &Permit,
                   command: &ControlCommand| {
        let row = ActiveRow::of(permit.mode, Some(command), Some(actuation));
        recorder.record(node.plant(), Some(row))
    };
    observe(&mut recorder, &node, &actuation, &permit, &command);
    let (faults, plant_tick) = (proc.faults.clone(), Rc::clone(&proc.plant_tick));
    proc.exec.run(proc.periodic(0), |w: &Wake| {
        let now = w.now_ns;
        if let Some(p) = permits.latest() {
            permit = p;
        }
        if let Some(c) = commands.latest() {
            command = c;
        }
        if let Some(a) = seen_state.latest() {
            actuation = a;
        }
        if w.phase == Phase::Hold {
            node.hold(now - now % tick_ns);
        } else {
            // The world does not wait: a late wake-up catches up the
            // periods it missed (bounded, so a long stall cannot make the
            // next period late as well), all with the forces last received.
            // Each caught-up tick's truth carries that tick's own instant
            // (its release on the period grid), so the sensors stamp each
            // sample with the instant the state it read belongs to.
            let steps = w.behind.min(20) + 1;
            let last_release = now - now % tick_ns;
            // Plant time zero is the first tick's own instant, not the
            // wake-up that stepped it: a first wake-up 2 ms late steps
            // three ticks, the first of them 2 ms before the wake-up.
            run_start_ns.get_or_insert(last_release - (steps - 1) * tick_ns);
            if let Some(inj) = &faults {
                // A jammed mechanism lives in the plant's equations.
                inj.borrow_mut().before_tick(tick, node.plant_mut());
            }
            for k in 0..steps {
                node.step(last_release - (steps - 1 - k) * tick_ns);
                tick += 1;
                plant_tick.set(tick);
                if tick <= ticks && tick.is_multiple_of(every) {
                    observe(&mut recorder, &node, &actuation, &permit, &command);
                }
            }
        }
        lost()
    });
    // The time series ends with the state at the stop, whatever the
    // recording interval: after an orderly stop, nothing pushes.
    if let Some(a) = seen_state.latest() {
        actuation = a;
    }
    if let Some(p) = permits.latest() {
        permit = p;
    }
    if !tick.is_multiple_of(every) || tick > ticks {
        observe(&mut recorder, &node, &actuation, &permit, &command);
    }
    write_json(
        &proc.nodes.join("plant-rows.json"),
        &PlantReport {
            rows: recorder.into_rows(),
            outer_is_left,
            ticks: tick.min(ticks),
            run_start_ns: run_start_ns.unwrap_or(0),
        },
    )?;
    Ok(Outcome::Ran {
        attestation,
        lost_samples: lost(),
        hop: Some("actuators -> plant"),
    })
}

fn run_sensors(proc: &mut Proc) -> anyhow::Result<Outcome> {
    use crate::config::IoBackend;
    let cfg = proc.cfg.clone();
    let mut x = proc.transport();
    match cfg.io.backend {
        IoBackend::Sim => {
            let backend = graph::sim_sensors(&cfg, &mut x)?
                .with_truth_timeout((cfg.launch.sensors_truth_timeout_ms * 1e6) as u64);
            let node = graph::sensors(&mut x, backend)?;
            let lost = x.input_lost();
            drive_sensors(proc, node, lost, Some("plant -> sensors"), |_| {})
        }
        IoBackend::Udp => {
            let io = &cfg.io;
            let link = io::bind(
                "io.sensors-addr",
                io.sensors_addr,
                io.box_sensors_addr,
                io.max_age_ns(),
            )?;
            let clock = io::link_clock(io, proc.exec.clock().epoch_ns());
            let node = graph::sensors(&mut x, sensors::udp::UdpBackend::new(link, clock))?;
            drive_sensors(proc, node, || 0, None, |_| {})
        }
        IoBackend::Replay => {
            let tape = crate::recording::read(&cfg.io.replay)
                .with_context(|| format!("`io.replay` = {}", cfg.io.replay.display()))?;
            if tape.frames.is_empty() {
                bail!(
                    "`io.replay` = {}: the recording has no sensor frames",
                    cfg.io.replay.display()
                );
            }
            let node = graph::sensors(&mut x, sensors::replay::ReplayBackend::new(tape.frames))?;
            drive_sensors(
                proc,
                node,
                || 0,
                None,
                |b| {
                    tracing::info!("replayed {} recorded frames", b.played());
                },
            )
        }
    }
}

/// The sensors' loop, whatever the backend: on an absolute period, at the
/// sensors' phase. The input samples lost are those `truth_lost` counts
/// (simulated sensors) or the link's (a backend behind one); `at_end` sees
/// the backend once the loop is over.
fn drive_sensors<B: sensors::Backend>(
    proc: &mut Proc,
    mut node: SensorsNode<B, Pub<'static, SensorFrame>>,
    truth_lost: impl Fn() -> u64,
    hop: Option<&'static str>,
    at_end: impl FnOnce(&B),
) -> anyhow::Result<Outcome> {
    let attestation = match proc.set_up_rt()? {
        Ok(a) => a,
        Err(refused) => return Ok(refused),
    };
    let lost = |b: &B| b.link_counters().map_or_else(&truth_lost, |c| c.lost);
    let schedule = proc.periodic(proc.cfg.launch.sensors_phase_us * 1000);
    proc.exec.run(schedule, |w: &Wake| {
        node.step(w.now_ns);
        lost(node.backend())
    });
    proc.link = node.backend().link_counters();
    at_end(node.backend());
    Ok(Outcome::Ran {
        attestation,
        lost_samples: lost(node.backend()),
        hop,
    })
}

fn run_supervisor(proc: &mut Proc) -> anyhow::Result<Outcome> {
    let cfg = proc.cfg.clone();
    let mut x = proc.transport();
    let mut node = graph::supervisor(&cfg, &mut x)?;
    let lost = x.input_lost();
    let attestation = match proc.set_up_rt()? {
        Ok(a) => a,
        Err(refused) => return Ok(refused),
    };
    let mut resets = 0u64;
    let mut mode_before_stop = Mode::Passive;
    let schedule = proc.periodic(cfg.launch.supervisor_phase_us * 1000);
    proc.exec.run(schedule, |w: &Wake| {
        let c = w.control;
        if c.reset_count > resets {
            // `railsteer reset`, through the launcher: latched faults
            // clear, and the permit comes back only after a healthy
            // interval.
            resets = c.reset_count;
            node.reset();
        }
        let withdraw = w.phase >= Phase::Withdraw;
        if !withdraw {
            mode_before_stop = node.supervisor().mode();
        }
        node.set_launch_state(c.ended, withdraw);
        if w.phase == Phase::Hold {
            node.idle(w.now_ns);
        } else {
            node.step(w.now_ns);
        }
        lost()
    });
    // Leaving, for whatever reason: a last permit that withdraws everything
    // (the actuators' own timeout would do it too, later).
    node.set_launch_state(proc.exec.control().ended, true);
    node.step(proc.exec.clock().now());
    write_json(
        &proc.nodes.join("supervisor-faults.json"),
        &SupervisorReport {
            mode_before_stop: mode_before_stop.name().into(),
            faults: node.supervisor().faults().copied().collect(),
            commands_unchecked: node.commands_unchecked(),
        },
    )?;
    Ok(Outcome::Ran {
        attestation,
        lost_samples: lost(),
        hop: Some("sensors -> supervisor"),
    })
}

fn run_controller(proc: &mut Proc) -> anyhow::Result<Outcome> {
    let cfg = proc.cfg.clone();
    let mut x = proc.transport();
    let mut node = graph::controller(&cfg, &mut x)?;
    let lost = x.input_lost();
    let listener = proc.ipc.listener(topic::FRAME)?;
    let attestation = match proc.set_up_rt()? {
        Ok(a) => a,
        Err(refused) => return Ok(refused),
    };
    let schedule = Schedule::OnEvent {
        listener: &listener,
        deadline_ns: (cfg.launch.controller_deadline_ms * 1e6) as u64,
        period_ns: cfg.run.tick_us * 1000,
    };
    proc.exec.run(schedule, |w: &Wake| {
        node.step(w.now_ns);
        lost()
    });
    Ok(Outcome::Ran {
        attestation,
        lost_samples: lost(),
        hop: Some("sensors -> controller"),
    })
}

fn run_actuators(proc: &mut Proc) -> anyhow::Result<Outcome> {
    let cfg = proc.cfg.clone();
    let mut x = proc.transport();
    if cfg.io.backend == crate::config::IoBackend::Udp {
        let io = &cfg.io;
        let link = io::bind(
            "io.actuators-addr",
            io.actuators_addr,
            io.box_actuators_addr,
            io.max_age_ns(),
        )?;
        let clock = io::link_clock(io, proc.exec.clock().epoch_ns());
        let backend = actuators::udp::UdpBackend::new(link, clock, cfg.actuators.force_limit_n);
        let node = graph::actuators(&cfg, &mut x, backend)?;
        let lost = x.input_lost();
        return drive_actuators(proc, node, lost);
    }
    let backend = graph::sim_actuators(&cfg, &mut x)?;
    let node = graph::actuators(&cfg, &mut x, backend)?;
    let lost = x.input_lost();
    drive_actuators(proc, node, lost)
}

/// The actuators node on its process's ports, over backend `B`.
type ProcessActuators<B> = ActuatorsNode<
    Sub<'static, ControlCommand>,
    Sub<'static, Permit>,
    B,
    Pub<'static, ActuatorState>,
>;

/// The actuators' loop, whatever the backend: woken by each command, and
/// stepping at least every `launch.actuators-deadline-ms` without one, so
/// their ramp to zero and their permit watchdog run on time. End to end
/// is measured when the force derived from the sample has been applied
/// (or, over UDP, demanded): after the drive, before the state is
/// published.
fn drive_actuators<B: actuators::Backend>(
    proc: &mut Proc,
    mut node: ProcessActuators<B>,
    lost: impl Fn() -> u64,
) -> anyhow::Result<Outcome> {
    let listener = proc.ipc.listener(topic::COMMAND)?;
    let attestation = match proc.set_up_rt()? {
        Ok(a) => a,
        Err(refused) => return Ok(refused),
    };
    let schedule = Schedule::OnEvent {
        listener: &listener,
        deadline_ns: (proc.cfg.launch.actuators_deadline_ms * 1e6) as u64,
        period_ns: proc.cfg.run.tick_us * 1000,
    };
    let (clock, probe) = (proc.exec.clock(), proc.exec.probe().clone());
    let mut last_origin = 0;
    proc.exec.run(schedule, |w: &Wake| {
        node.backend_mut().set_running(w.phase != Phase::Hold);
        let measured = node.drive(w.now_ns);
        // Once per command (each carries its own sensor origin).
        let origin = node.command_origin_ns();
        if origin != 0 && origin != last_origin {
            last_origin = origin;
            probe.record(Metric::EndToEnd, clock.now().saturating_sub(origin));
        }
        node.publish(w.now_ns, measured);
        lost()
    });
    proc.link = node.backend().link_counters();
    Ok(Outcome::Ran {
        attestation,
        lost_samples: lost(),
        hop: Some("controller -> actuators"),
    })
}
