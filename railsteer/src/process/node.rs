//! `railsteer node <kind>`: one node of the process set, as the launcher
//! starts it.
//!
//! Start-up (allocation allowed): parent-death signal, signal flags, the
//! timing thread, iceoryx2 ports, the real-time set-up and its
//! attestation. Then the 1 kHz loop, which allocates nothing, takes no
//! lock and makes no system call besides iceoryx2's and the clock's:
//! plant, sensors and supervisor on an absolute period
//! (`clock_nanosleep(TIMER_ABSTIME)`), controller and actuators woken by
//! their input's event with a deadline. At the end (allocation allowed
//! again) the node writes its report, its histograms and, for the plant
//! and the supervisor, what the run folder needs.

use super::clock::RunClock;
use super::rt::{self, Attestation};
use super::timing::{self, Metric, Percentiles, Probe};
use crate::config::Config;
use crate::faults::{FaultKind, SimInjector};
use crate::record::{ActiveRow, ActuationRow, Recorder, Row};
use crate::simrun::build_plant;
use crate::simrun::Hooks;
use actuators::{ActuatorsNode, Linkage};
use anyhow::{bail, Context};
use controller::ControllerNode;
use plant::node::PlantNode;
use rt_core::ipc::{IpcNode, IpcPublisher, IpcSubscriber};
use rt_core::msg::{
    ActuatorState, ControlCommand, LaunchControl, Mode, NodeHealth, Permit, Phase, PlantTruth,
    SensorFrame, Stamped,
};
use rt_core::port::{Publisher, Subscriber};
use rt_core::{Node, NodeKind};
use sensors::{SensorsNode, SimBackend, SimSensors};
use serde::{Deserialize, Serialize};
use std::cell::Cell;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use supervisor::{Fault, Supervisor, SupervisorNode};

/// The topics of the process set.
pub mod topic {
    /// `plant/truth`.
    pub const TRUTH: &str = "plant/truth";
    /// `sensors/frame`.
    pub const FRAME: &str = "sensors/frame";
    /// `controller/command`.
    pub const COMMAND: &str = "controller/command";
    /// `supervisor/permit`.
    pub const PERMIT: &str = "supervisor/permit";
    /// `actuators/state`.
    pub const STATE: &str = "actuators/state";
    /// `launch/control`.
    pub const CONTROL: &str = "launch/control";
    /// `launch/reset`.
    pub const RESET: &str = "launch/reset";
    /// `health/<node>`.
    pub fn health(kind: rt_core::NodeKind) -> String {
        format!("health/{}", kind.name())
    }
}

/// Exit code of a node whose real-time set-up was refused while the config
/// says `launch.require-rt = true`.
pub const EXIT_RT_REFUSED: i32 = 4;

/// How the launcher starts a node.
#[derive(Debug, Clone)]
pub struct NodeArgs {
    /// Which node.
    pub kind: NodeKind,
    /// The run's effective config.
    pub config: PathBuf,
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

/// What every node reports at its end (`nodes/<kind>.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct NodeReport {
    /// The node kind.
    pub node: String,
    /// What the real-time set-up got.
    pub attestation: Attestation,
    /// Steps run.
    pub steps: u64,
    /// Deadlines missed (see [`NodeHealth::deadline_misses`]).
    pub deadline_misses: u64,
    /// Input samples lost (sequence gaps).
    pub lost_samples: u64,
    /// Timing samples the background thread could not take (0 normally).
    pub timing_dropped: u64,
    /// The hop this node measures, e.g. `sensors -> controller`.
    pub hop: Option<String>,
    /// Percentiles per metric (`lateness`, `step`, `hop`, `end-to-end`).
    pub timing: BTreeMap<String, Percentiles>,
    /// Allocations the 1 kHz loop made.
    pub loop_allocations: u64,
    /// iceoryx2 sample loans the loop made: iceoryx2 0.10 allocates once
    /// per loan, so `loop_allocations - loop_loans` is what railsteer's own
    /// code allocated (the rule: zero).
    pub loop_loans: u64,
    /// CPU time used (user + system).
    pub cpu_s: f64,
    /// Peak resident set size.
    pub rss_mib: f64,
    /// The UDP I/O link's counters (`io.backend = "udp"`, sensors and
    /// actuators only): what was received, accepted, dropped and why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<iolink::Counters>,
}

/// What the plant hands the run folder (`nodes/plant-rows.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlantReport {
    /// The recorded time series.
    pub rows: Vec<Row>,
    /// Whether the outer wheel is the left one.
    pub outer_is_left: bool,
    /// Ticks simulated.
    pub ticks: u64,
    /// Run-clock time of the first simulated tick: plant time zero (the
    /// plant holds while the set comes up). Other nodes' times minus this
    /// are plant times, the time axis of the rows.
    pub run_start_ns: u64,
}

/// What the supervisor hands the run folder (`nodes/supervisor-faults.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SupervisorReport {
    /// The mode before the orderly stop withdrew the permits.
    pub mode_before_stop: String,
    /// Every fault latched.
    pub faults: Vec<Fault>,
}

/// A subscriber that measures, at each new sample, its hop (now minus the
/// publisher's stamp) and its end-to-end age (now minus the sensor origin).
struct Timed<T: std::fmt::Debug + rt_core::ipc::ZeroCopySend + 'static> {
    inner: IpcSubscriber<T>,
    now: Rc<Cell<u64>>,
    probe: Probe,
    hop: bool,
    end_to_end: bool,
}

impl<T> Subscriber<T> for Timed<T>
where
    T: std::fmt::Debug + rt_core::ipc::ZeroCopySend + Copy + Stamped + 'static,
{
    fn latest(&mut self) -> Option<T> {
        self.drain(&mut |_| {})
    }

    fn drain(&mut self, older: &mut dyn FnMut(T)) -> Option<T> {
        let v = self.inner.drain(older)?;
        let now = self.now.get();
        if self.hop {
            self.probe
                .record(Metric::Hop, now.saturating_sub(v.header().stamp_ns));
        }
        if self.end_to_end && v.header().origin_ns != 0 {
            self.probe
                .record(Metric::EndToEnd, now.saturating_sub(v.header().origin_ns));
        }
        Some(v)
    }
}

/// The sensors' publisher with the plan's data faults applied to every
/// frame on its way out (a dropout sends nothing).
struct FaultyFrames<P> {
    inner: P,
    faults: Option<Rc<std::cell::RefCell<SimInjector>>>,
    plant_tick: Rc<Cell<u64>>,
}

impl<P: Publisher<SensorFrame>> Publisher<SensorFrame> for FaultyFrames<P> {
    fn send(&mut self, sample: &SensorFrame) -> Result<(), rt_core::port::SendError> {
        let Some(inj) = &self.faults else {
            return self.inner.send(sample);
        };
        let tick = self.plant_tick.get();
        let mut inj = inj.borrow_mut();
        if !inj.keep_frame(tick) {
            return Ok(());
        }
        let mut f = *sample;
        inj.on_frame(tick, &mut f);
        self.inner.send(&f)
    }
}

/// The actuators' publisher with a lost force applied (the load cell reads
/// what the lost force leaves: nothing).
struct FaultyStates<P> {
    inner: P,
    faults: Option<Rc<std::cell::RefCell<SimInjector>>>,
    plant_tick: Rc<Cell<u64>>,
}

impl<P: Publisher<ActuatorState>> Publisher<ActuatorState> for FaultyStates<P> {
    fn send(&mut self, sample: &ActuatorState) -> Result<(), rt_core::port::SendError> {
        let Some(inj) = &self.faults else {
            return self.inner.send(sample);
        };
        let mut a = *sample;
        inj.borrow_mut()
            .on_actuator_state(self.plant_tick.get(), &mut a);
        self.inner.send(&a)
    }
}

/// A subscriber shared by the loop and the node it drives (both read it,
/// one at a time, on the one thread).
struct Shared<S>(Rc<std::cell::RefCell<S>>);

impl<T: std::fmt::Debug + rt_core::ipc::ZeroCopySend + 'static> Shared<Timed<T>> {
    /// Samples the subscriber never received.
    fn lost_samples(&self) -> u64 {
        self.0.borrow().inner.lost_samples()
    }
}

impl<S> Clone for Shared<S> {
    fn clone(&self) -> Self {
        Self(Rc::clone(&self.0))
    }
}

impl<T: Copy, S: Subscriber<T>> Subscriber<T> for Shared<S> {
    fn latest(&mut self) -> Option<T> {
        self.0.borrow_mut().latest()
    }

    fn drain(&mut self, older: &mut dyn FnMut(T)) -> Option<T> {
        self.0.borrow_mut().drain(older)
    }
}

/// Everything a node's loop shares, whatever the kind.
struct Ctx {
    kind: NodeKind,
    cfg: Config,
    clock: RunClock,
    now: Rc<Cell<u64>>,
    probe: Probe,
    stop: Arc<AtomicBool>,
    ipc: IpcNode,
    control: IpcSubscriber<LaunchControl>,
    last_control: LaunchControl,
    health: IpcPublisher<NodeHealth>,
    steps: u64,
    misses: u64,
    /// The run's fault plan, when injection is on.
    faults: Option<Rc<std::cell::RefCell<SimInjector>>>,
    /// The plant tick as this node knows it (from truth, or from the
    /// launcher's control samples), for the plan's onsets.
    plant_tick: Rc<Cell<u64>>,
    /// Where sensors and actuators read plant time (their truth).
    time_source: Option<IpcSubscriber<PlantTruth>>,
    /// The I/O link's counters at the end (UDP backends).
    link: Option<iolink::Counters>,
}

/// A node's faults, as the 1 kHz loop applies them.
enum NodeFault {
    /// Run normally.
    None,
    /// Run, but publish nothing: skip the step.
    Silent,
    /// Take this long more per step.
    Late(Duration),
}

impl Ctx {
    /// What the fault plan does to this node now. Killing and freezing
    /// are the launcher's (signals); silence and lateness the node's own.
    fn node_fault(&self) -> NodeFault {
        let Some(inj) = &self.faults else {
            return NodeFault::None;
        };
        let mut inj = inj.borrow_mut();
        let tick = self.plant_tick.get();
        let pos = self.last_control.position_m;
        inj.advance(tick, pos);
        let mut out = NodeFault::None;
        for f in inj.acting_now(tick) {
            if f.target != crate::faults::Target::Node(self.kind) {
                continue;
            }
            match f.kind {
                FaultKind::StopsPublishing => return NodeFault::Silent,
                FaultKind::Late => out = NodeFault::Late(Duration::from_secs_f64(f.value * 1e-3)),
                _ => {}
            }
        }
        out
    }

    /// The launcher's newest word; `Exit` also when a signal asked to stop.
    fn phase(&mut self) -> Phase {
        if let Some(c) = self.control.latest() {
            self.last_control = c;
            if !self.truth_timed() {
                let tick_ns = self.cfg.run.tick_us * 1000;
                self.plant_tick.set(c.plant_time_ns / tick_ns);
            }
        }
        if let Some(t) = self.time_source.as_mut().and_then(|s| s.latest()) {
            let tick_ns = self.cfg.run.tick_us * 1000;
            self.plant_tick.set(t.sim_time_ns / tick_ns);
        }
        if self.stop.load(Ordering::Relaxed) {
            return Phase::Exit;
        }
        Phase::from_u8(self.last_control.phase)
    }

    /// Whether this node knows plant time from the truth it reads.
    fn truth_timed(&self) -> bool {
        truth_timed(self.kind, &self.cfg)
    }

    /// Runs `step` unless the plan silences the node; sleeps after it when
    /// the plan makes it late. Returns whether it ran.
    fn faulty_step(&mut self, step: impl FnOnce(&mut Ctx)) -> bool {
        match self.node_fault() {
            NodeFault::Silent => false,
            NodeFault::None => {
                step(self);
                true
            }
            NodeFault::Late(d) => {
                step(self);
                // An injected compute delay: the one sleep the loop makes.
                let until = self.clock.now() + d.as_nanos() as u64;
                self.clock.sleep_until(until);
                true
            }
        }
    }

    /// A subscriber of `t` that measures its hop and end-to-end times,
    /// shared by the loop (for its lost-sample count) and the node.
    fn timed<T>(&self, t: &str, hop: bool, end_to_end: bool) -> anyhow::Result<Shared<Timed<T>>>
    where
        T: std::fmt::Debug + rt_core::ipc::ZeroCopySend + Copy + 'static,
    {
        Ok(Shared(Rc::new(std::cell::RefCell::new(Timed {
            inner: self.ipc.subscriber(t)?,
            now: Rc::clone(&self.now),
            probe: self.probe.clone(),
            hop,
            end_to_end,
        }))))
    }

    /// Counts a step and, ten times a second, publishes the counters.
    fn count_step(&mut self, lost: u64) {
        self.steps += 1;
        if self.steps.is_multiple_of(100) {
            let h = NodeHealth {
                header: rt_core::msg::Header {
                    seq: self.steps / 100,
                    stamp_ns: self.now.get(),
                    origin_ns: 0,
                },
                steps: self.steps,
                deadline_misses: self.misses,
                lost_samples: lost,
            };
            let _ = self.health.send(&h);
        }
    }

    /// Runs `body` on an absolute period of one tick, offset by `phase_ns`,
    /// until the launcher says exit. `body` gets the wake-up time and how
    /// many whole periods late it is (a late wake-up skips the missed
    /// releases, counted as deadline misses, rather than bunching steps).
    fn periodic(&mut self, phase_ns: u64, mut body: impl FnMut(&mut Ctx, Phase, u64, u64) -> u64) {
        let period = self.cfg.run.tick_us * 1000;
        let now = self.clock.now();
        let mut k = now.saturating_sub(phase_ns) / period + 1;
        let mut counted = None;
        loop {
            let release = k * period + phase_ns;
            self.clock.sleep_until(release);
            let woke = self.clock.now();
            let phase = self.phase();
            if phase == Phase::Exit {
                return;
            }
            count_allocations(&mut counted, phase);
            let late = woke.saturating_sub(release);
            self.probe.record(Metric::Lateness, late);
            let behind = late / period;
            self.misses += behind;
            self.now.set(woke);
            let mut lost = 0;
            self.faulty_step(|c| lost = body(c, phase, woke, behind));
            let done = self.clock.now();
            self.probe.record(Metric::Step, done.saturating_sub(woke));
            k += behind + 1;
            if done > k * period + phase_ns {
                // The step ran past the next release.
                self.misses += 1;
            }
            self.count_step(lost);
        }
    }

    /// Runs `body` whenever `listener` is woken, or when `deadline` has
    /// passed without a wake-up (`body` is told which), until the launcher
    /// says exit.
    fn on_event(
        &mut self,
        listener: &rt_core::ipc::IpcListener,
        deadline: Duration,
        mut body: impl FnMut(&mut Ctx, Phase, u64, bool) -> u64,
    ) {
        let mut counted = None;
        loop {
            let woken = listener.wait(deadline);
            let woke = self.clock.now();
            let phase = self.phase();
            if phase == Phase::Exit {
                return;
            }
            count_allocations(&mut counted, phase);
            self.now.set(woke);
            let mut lost = 0;
            self.faulty_step(|c| lost = body(c, phase, woke, woken));
            let done = self.clock.now();
            self.probe.record(Metric::Step, done.saturating_sub(woke));
            self.count_step(lost);
        }
    }
}

/// Whether node `kind` reads the plant's truth, and so knows plant time
/// from it: the plant, and the simulated sensors and actuators. Behind an
/// I/O link (or replaying) they learn it from the launcher.
fn truth_timed(kind: NodeKind, cfg: &Config) -> bool {
    use crate::config::IoBackend;
    match kind {
        NodeKind::Plant => true,
        NodeKind::Sensors => cfg.io.backend == IoBackend::Sim,
        NodeKind::Actuators => cfg.io.backend != IoBackend::Udp,
        _ => false,
    }
}

/// Counts the loop's allocations from the end of the start-up on: while
/// the set comes up (the hold), iceoryx2 connects each publisher to the
/// subscribers of every node that starts, which allocates.
fn count_allocations(guard: &mut Option<super::alloc::LoopGuard>, phase: Phase) {
    if phase == Phase::Hold {
        *guard = None;
    } else if guard.is_none() {
        *guard = Some(super::alloc::LoopGuard::enter());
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
    let stop = super::stop_flag()?;
    let lease = super::domain::DomainLease::join(&args.dir, &args.prefix)?;
    let result = run_inner(args, stop);
    // Every port and the node are dropped by now.
    lease.leave();
    result
}

fn run_inner(args: &NodeArgs, stop: Arc<AtomicBool>) -> anyhow::Result<i32> {
    let cfg = Config::load(&args.config)?;
    let kind = args.kind;
    let recorder = timing::Recorder::start().context("starting the timing thread")?;
    let ipc = IpcNode::new(kind.name(), &args.prefix)?;
    let faults = match &args.faults {
        Some(path) if !cfg.launch.forbid_fault_injection => {
            let plan = crate::faults::FaultPlan::load(path)?;
            Some(Rc::new(std::cell::RefCell::new(SimInjector::new(
                &plan,
                cfg.run.tick_us as f64 * 1e-6,
                cfg.run.seed,
                cfg.actuators.linkage.locked_yaw_stiffness_n_m_per_rad,
            ))))
        }
        Some(_) => {
            bail!("fault injection is forbidden by this config (launch.forbid-fault-injection)")
        }
        None => None,
    };
    let mut ctx = Ctx {
        time_source: match (kind, &faults) {
            (NodeKind::Sensors | NodeKind::Actuators, Some(_)) if truth_timed(kind, &cfg) => {
                Some(ipc.subscriber(topic::TRUTH)?)
            }
            _ => None,
        },
        link: None,
        faults,
        plant_tick: Rc::new(Cell::new(0)),
        kind,
        clock: RunClock::new(args.epoch_ns),
        now: Rc::new(Cell::new(0)),
        probe: recorder.probe(),
        stop,
        control: ipc.subscriber(topic::CONTROL)?,
        last_control: LaunchControl::default(),
        health: ipc.publisher(&topic::health(kind))?,
        ipc,
        steps: 0,
        misses: 0,
        cfg,
    };
    let nodes = args.dir.join("nodes");
    let timing_dir = args.dir.join("timing");
    std::fs::create_dir_all(&nodes).with_context(|| format!("creating {}", nodes.display()))?;
    std::fs::create_dir_all(&timing_dir)
        .with_context(|| format!("creating {}", timing_dir.display()))?;
    let (lost, hop, attestation) = match kind {
        NodeKind::Plant => run_plant(&mut ctx, &nodes)?,
        NodeKind::Sensors => run_sensors(&mut ctx, &nodes)?,
        NodeKind::Supervisor => run_supervisor(&mut ctx, &nodes)?,
        NodeKind::Actuators => run_actuators(&mut ctx, &nodes)?,
        NodeKind::Controller => run_controller(&mut ctx, &nodes)?,
    };
    let Some(attestation) = attestation else {
        return Ok(EXIT_RT_REFUSED);
    };
    let (hist, dropped) = recorder.finish();
    let mut timing_pc = BTreeMap::new();
    for (name, h) in &hist {
        timing::write_both(&timing_dir, &format!("{}.{name}", kind.name()), h)?;
        timing_pc.insert(name.to_string(), timing::percentiles(h));
    }
    let usage = nix::sys::resource::getrusage(nix::sys::resource::UsageWho::RUSAGE_SELF).ok();
    let secs = |t: nix::sys::time::TimeVal| t.tv_sec() as f64 + t.tv_usec() as f64 * 1e-6;
    let report = NodeReport {
        node: kind.name().into(),
        attestation,
        steps: ctx.steps,
        deadline_misses: ctx.misses,
        lost_samples: lost,
        timing_dropped: dropped,
        hop: hop.map(String::from),
        timing: timing_pc,
        loop_allocations: super::alloc::loop_allocations(),
        loop_loans: super::alloc::loop_loans(),
        cpu_s: usage.map_or(0.0, |u| secs(u.user_time()) + secs(u.system_time())),
        rss_mib: usage.map_or(0.0, |u| u.max_rss() as f64 / 1024.0),
        link: ctx.link,
    };
    write_json(&nodes.join(format!("{}.json", kind.name())), &report)?;
    Ok(0)
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> anyhow::Result<()> {
    let text = serde_json::to_string(v).context("serialising a node report")?;
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
}

/// The real-time set-up, after the ports exist; `None` when it was refused
/// and the config requires it (the node then exits without running).
fn setup_rt(ctx: &Ctx, nodes: &Path) -> anyhow::Result<Option<Attestation>> {
    let l = &ctx.cfg.launch;
    let (a, hold) = rt::apply(ctx.kind.name(), l.rt(ctx.kind), l.dma_latency);
    // The hold must outlive the loop: leak it into the process's lifetime.
    std::mem::forget(hold);
    write_json(
        &nodes.join(format!("{}.attestation.json", ctx.kind.name())),
        &a,
    )?;
    if !a.complete() {
        tracing::warn!(node = ctx.kind.name(), refused = ?a.refused, "real-time set-up refused");
        if l.require_rt {
            return Ok(None);
        }
    }
    Ok(Some(a))
}

type Ran = (u64, Option<&'static str>, Option<Attestation>);

fn run_plant(ctx: &mut Ctx, nodes: &Path) -> anyhow::Result<Ran> {
    let cfg = ctx.cfg.clone();
    let tick_ns = cfg.run.tick_us * 1000;
    let ticks = (cfg.run.duration_s * 1e9 / tick_ns as f64).round() as u64;
    let every = cfg.run.record_interval_ms * 1_000_000 / tick_ns;
    let plant = build_plant(&cfg, plant::Variant::Active);
    let outer_is_left = plant.track().dominant_curvature_1pm() >= 0.0;
    let linkage = Linkage::new(cfg.actuators.linkage.clone());
    let state = ctx.timed::<ActuatorState>(topic::STATE, true, false)?;
    let truth = ctx.ipc.publisher::<PlantTruth>(topic::TRUTH)?;
    let mut permits = ctx.ipc.subscriber::<Permit>(topic::PERMIT)?;
    let mut commands = ctx.ipc.subscriber::<ControlCommand>(topic::COMMAND)?;
    let mut node = PlantNode::new(plant, truth, Some((linkage, state.clone())))
        .with_actuator_timeout((cfg.actuators.permit_timeout_ms * 1e6) as u64);
    let mut recorder = Recorder::new(outer_is_left, (ticks / every + 2) as usize);
    let Some(att) = setup_rt(ctx, nodes)? else {
        return Ok((0, None, None));
    };
    let mut tick = 0u64;
    let mut run_start_ns = None;
    let (mut permit, mut command) = (Permit::default(), ControlCommand::default());
    let mut actuation = ActuatorState::default();
    let observe = |recorder: &mut Recorder,
                   node: &PlantNode<_, _>,
                   actuation: &ActuatorState,
                   permit: &Permit,
                   command: &ControlCommand| {
        recorder.record(
            node.plant(),
            Some(ActiveRow {
                mode: permit.mode,
                wheelsets: std::array::from_fn(|w| ActuationRow {
                    reference_m: command.reference_m[w],
                    stroke_m: actuation.stroke_m[w],
                    force_n: actuation.force_n[w],
                    enabled: actuation.enabled[w] != 0,
                }),
            }),
        )
    };
    observe(&mut recorder, &node, &actuation, &permit, &command);
    // A second view of the actuators' state, for the record only.
    let mut seen_state = ctx.ipc.subscriber::<ActuatorState>(topic::STATE)?;
    ctx.periodic(0, |ctx, phase, now, behind| {
        if let Some(p) = permits.latest() {
            permit = p;
        }
        if let Some(c) = commands.latest() {
            command = c;
        }
        if let Some(a) = seen_state.latest() {
            actuation = a;
        }
        if phase == Phase::Hold {
            node.hold(now - now % tick_ns);
        } else {
            run_start_ns.get_or_insert(now);
            if let Some(inj) = &ctx.faults {
                // A jammed mechanism lives in the plant's equations.

                inj.borrow_mut().before_tick(tick, node.plant_mut());
            }
            // The world does not wait: a late wake-up catches up the
            // periods it missed (bounded, so a long stall cannot make the
            // next period late as well), all with the forces last received.
            // Each caught-up tick's truth carries that tick's own instant
            // (its release on the period grid), so the sensors stamp each
            // sample with the instant the state it read belongs to.
            let steps = behind.min(20) + 1;
            let last_release = now - now % tick_ns;
            for k in 0..steps {
                node.step(last_release - (steps - 1 - k) * tick_ns);
                tick += 1;
                ctx.plant_tick.set(tick);
                if tick <= ticks && tick.is_multiple_of(every) {
                    observe(&mut recorder, &node, &actuation, &permit, &command);
                }
            }
        }
        let _ = ctx;
        state.lost_samples()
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
    let lost = state.lost_samples();
    write_json(
        &nodes.join("plant-rows.json"),
        &PlantReport {
            rows: recorder.into_rows(),
            outer_is_left,
            ticks: tick.min(ticks),
            run_start_ns: run_start_ns.unwrap_or(0),
        },
    )?;
    Ok((lost, Some("actuators -> plant"), Some(att)))
}

fn run_sensors(ctx: &mut Ctx, nodes: &Path) -> anyhow::Result<Ran> {
    use crate::config::IoBackend;
    let cfg = ctx.cfg.clone();
    let frames = FaultyFrames {
        inner: ctx.ipc.notifying_publisher::<SensorFrame>(topic::FRAME)?,
        faults: ctx.faults.clone(),
        plant_tick: Rc::clone(&ctx.plant_tick),
    };
    match cfg.io.backend {
        IoBackend::Sim => {
            let truth = ctx.timed::<PlantTruth>(topic::TRUTH, true, false)?;
            let backend = SimBackend::new(
                SimSensors::new(cfg.sensors.clone(), cfg.run.seed),
                truth.clone(),
            )
            .with_truth_timeout((cfg.launch.sensors_truth_timeout_ms * 1e6) as u64);
            let lost = move || truth.lost_samples();
            let hop = Some("plant -> sensors");
            drive_sensors(ctx, nodes, backend, frames, lost, hop, |_| {})
        }
        IoBackend::Udp => {
            let io = &cfg.io;
            let link = super::io::bind(
                "io.sensors-addr",
                io.sensors_addr,
                io.box_sensors_addr,
                io.max_age_ns(),
            )?;
            let clock = super::io::link_clock(io, ctx.clock.epoch_ns());
            let backend = sensors::udp::UdpBackend::new(link, clock);
            drive_sensors(ctx, nodes, backend, frames, || 0, None, |_| {})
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
            let backend = sensors::replay::ReplayBackend::new(tape.frames);
            drive_sensors(
                ctx,
                nodes,
                backend,
                frames,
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
    ctx: &mut Ctx,
    nodes: &Path,
    backend: B,
    frames: impl Publisher<SensorFrame>,
    truth_lost: impl Fn() -> u64,
    hop: Option<&'static str>,
    at_end: impl FnOnce(&B),
) -> anyhow::Result<Ran> {
    let mut node = SensorsNode::new(backend, frames);
    let Some(att) = setup_rt(ctx, nodes)? else {
        return Ok((0, None, None));
    };
    let lost = |b: &B| b.link_counters().map_or_else(&truth_lost, |c| c.lost);
    ctx.periodic(ctx.cfg.launch.sensors_phase_us * 1000, |_, _, now, _| {
        node.step(now);
        lost(node.backend())
    });
    ctx.link = node.backend().link_counters();
    at_end(node.backend());
    Ok((lost(node.backend()), hop, Some(att)))
}

fn run_supervisor(ctx: &mut Ctx, nodes: &Path) -> anyhow::Result<Ran> {
    let cfg = ctx.cfg.clone();
    let frames = ctx.timed::<SensorFrame>(topic::FRAME, true, false)?;
    let mut node = SupervisorNode::new(
        Supervisor::with_period(cfg.supervisor.clone(), cfg.run.tick_us * 1000),
        frames.clone(),
        ctx.ipc.subscriber::<ActuatorState>(topic::STATE)?,
        ctx.ipc.subscriber::<ControlCommand>(topic::COMMAND)?,
        ctx.ipc.publisher::<Permit>(topic::PERMIT)?,
    );
    let Some(att) = setup_rt(ctx, nodes)? else {
        return Ok((0, None, None));
    };
    let mut resets = 0u64;
    let mut reset_requests = ctx
        .ipc
        .subscriber::<rt_core::msg::ResetRequest>(topic::RESET)?;
    let mut mode_before_stop = Mode::Passive;
    ctx.periodic(
        cfg.launch.supervisor_phase_us * 1000,
        |ctx, phase, now, _| {
            let c = ctx.last_control;
            if c.reset_count > resets {
                resets = c.reset_count;
                node.reset();
            }
            if reset_requests.latest().is_some() {
                // `railsteer reset`: latched faults clear, and the permit
                // comes back only after a healthy interval.
                node.reset();
            }
            let withdraw = phase >= Phase::Withdraw;
            if !withdraw {
                mode_before_stop = node.supervisor().mode();
            }
            node.set_launch_state(c.ended, withdraw);
            if phase == Phase::Hold {
                node.idle(now);
            } else {
                node.step(now);
            }
            frames.lost_samples()
        },
    );
    // Leaving, for whatever reason: a last permit that withdraws everything
    // (the actuators' own timeout would do it too, later).
    node.set_launch_state(ctx.last_control.ended, true);
    node.step(ctx.clock.now());
    write_json(
        &nodes.join("supervisor-faults.json"),
        &SupervisorReport {
            mode_before_stop: mode_before_stop.name().into(),
            faults: node.supervisor().faults().copied().collect(),
        },
    )?;
    let lost = frames.lost_samples();
    Ok((lost, Some("sensors -> supervisor"), Some(att)))
}

fn run_controller(ctx: &mut Ctx, nodes: &Path) -> anyhow::Result<Ran> {
    let cfg = ctx.cfg.clone();
    let dt_s = cfg.run.tick_us as f64 * 1e-6;
    let frames = ctx.timed::<SensorFrame>(topic::FRAME, true, true)?;
    let listener = ctx.ipc.listener(topic::FRAME)?;
    let law = crate::simrun::steering_law(&cfg, dt_s);
    let mut node = ControllerNode::new(
        law,
        Linkage::new(cfg.actuators.linkage.clone()),
        frames.clone(),
        ctx.ipc.subscriber::<Permit>(topic::PERMIT)?,
        ctx.ipc.subscriber::<ActuatorState>(topic::STATE)?,
        ctx.ipc
            .notifying_publisher::<ControlCommand>(topic::COMMAND)?,
    );
    let Some(att) = setup_rt(ctx, nodes)? else {
        return Ok((0, None, None));
    };
    let deadline = Duration::from_secs_f64(cfg.launch.controller_deadline_ms * 1e-3);
    let mut started = false;
    ctx.on_event(&listener, deadline, |ctx, _, now, woken| {
        if woken {
            started = true;
        } else if started {
            // No frame within the deadline.
            ctx.misses += 1;
        }
        node.step(now);
        frames.lost_samples()
    });
    let lost = frames.lost_samples();
    Ok((lost, Some("sensors -> controller"), Some(att)))
}

fn run_actuators(ctx: &mut Ctx, nodes: &Path) -> anyhow::Result<Ran> {
    let cfg = ctx.cfg.clone();
    let dt_s = cfg.run.tick_us as f64 * 1e-6;
    // End to end is measured after the step, when the force derived from
    // the sample has been applied (or, over UDP, demanded).
    let commands = ctx.timed::<ControlCommand>(topic::COMMAND, true, false)?;
    let listener = ctx.ipc.listener(topic::COMMAND)?;
    let permits = ctx.ipc.subscriber::<Permit>(topic::PERMIT)?;
    let states = FaultyStates {
        inner: ctx.ipc.publisher::<ActuatorState>(topic::STATE)?,
        faults: ctx.faults.clone(),
        plant_tick: Rc::clone(&ctx.plant_tick),
    };
    let timeout_ms = cfg.actuators.permit_timeout_ms;
    if cfg.io.backend == crate::config::IoBackend::Udp {
        let io = &cfg.io;
        let link = super::io::bind(
            "io.actuators-addr",
            io.actuators_addr,
            io.box_actuators_addr,
            io.max_age_ns(),
        )?;
        let clock = super::io::link_clock(io, ctx.clock.epoch_ns());
        let backend = actuators::udp::UdpBackend::new(link, clock, cfg.actuators.force_limit_n);
        let node = ActuatorsNode::new(backend, commands.clone(), permits, timeout_ms, states);
        return drive_actuators(ctx, nodes, node, &listener, &commands);
    }
    let backend = actuators::SimBackend::new(
        &cfg.actuators,
        Linkage::new(cfg.actuators.linkage.clone()),
        dt_s,
        ctx.ipc.subscriber::<PlantTruth>(topic::TRUTH)?,
    );
    let node = ActuatorsNode::new(backend, commands.clone(), permits, timeout_ms, states);
    drive_actuators(ctx, nodes, node, &listener, &commands)
}

/// The actuators node on its process's ports, over backend `B`.
type ProcessActuators<B> = ActuatorsNode<
    Shared<Timed<ControlCommand>>,
    IpcSubscriber<Permit>,
    B,
    FaultyStates<IpcPublisher<ActuatorState>>,
>;

/// The actuators' loop: woken by each command, and stepping at least every
/// `launch.actuators-deadline-ms` without one.
fn drive_actuators<B: actuators::Backend>(
    ctx: &mut Ctx,
    nodes: &Path,
    mut node: ProcessActuators<B>,
    listener: &rt_core::ipc::IpcListener,
    commands: &Shared<Timed<ControlCommand>>,
) -> anyhow::Result<Ran> {
    let Some(att) = setup_rt(ctx, nodes)? else {
        return Ok((0, None, None));
    };
    let deadline_ns = (ctx.cfg.launch.actuators_deadline_ms * 1e6) as u64;
    let mut last_step = ctx.clock.now();
    let mut last_origin = 0;
    let mut started = false;
    let mut counted = None;
    loop {
        // Wait for a command, but no longer than the deadline after the
        // last step: without commands the drivers still step, so their
        // ramp to zero and their permit watchdog run on time.
        let left = (last_step + deadline_ns).saturating_sub(ctx.clock.now());
        let woken = listener.wait(Duration::from_nanos(left));
        let now = ctx.clock.now();
        let phase = ctx.phase();
        if phase == Phase::Exit {
            break;
        }
        count_allocations(&mut counted, phase);
        if !woken && now < last_step + deadline_ns {
            continue;
        }
        if woken {
            started = true;
        } else if started {
            ctx.misses += 1;
        }
        ctx.now.set(now);
        node.backend_mut().set_running(phase != Phase::Hold);
        ctx.faulty_step(|_| node.step(now));
        last_step = now;
        let done = ctx.clock.now();
        ctx.probe.record(Metric::Step, done.saturating_sub(now));
        // Once per command (each carries its own sensor origin).
        let origin = node.command_origin_ns();
        if origin != 0 && origin != last_origin {
            last_origin = origin;
            ctx.probe
                .record(Metric::EndToEnd, done.saturating_sub(origin));
        }
        let lost = commands.lost_samples();
        ctx.count_step(lost);
    }
    drop(counted);
    ctx.link = node.backend().link_counters();
    let lost = commands.lost_samples();
    Ok((lost, Some("controller -> actuators"), Some(att)))
}

/// Reads a node's report from a run folder.
pub fn read_report(dir: &Path, kind: NodeKind) -> anyhow::Result<NodeReport> {
    read_json(&dir.join("nodes").join(format!("{}.json", kind.name())))
}

/// Reads a JSON file a node wrote.
pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> anyhow::Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The supervisor must see every frame, so the wrappers around its
    /// subscriber pass the whole drain on, not only the newest sample.
    #[test]
    fn the_timing_and_sharing_wrappers_hand_over_every_sample() {
        let prefix = format!("rswrap{}_", std::process::id());
        {
            let ipc = IpcNode::new("wrap", &prefix).unwrap();
            let mut tx = ipc.publisher::<SensorFrame>(topic::FRAME).unwrap();
            let recorder = timing::Recorder::start().unwrap();
            let timed = Timed {
                inner: ipc.subscriber::<SensorFrame>(topic::FRAME).unwrap(),
                now: Rc::new(Cell::new(0)),
                probe: recorder.probe(),
                hop: true,
                end_to_end: false,
            };
            let mut rx = Shared(Rc::new(std::cell::RefCell::new(timed)));
            for seq in 1..=3 {
                let mut f = SensorFrame::default();
                f.header.seq = seq;
                tx.send(&f).unwrap();
            }
            let mut older = Vec::new();
            let newest = rx.drain(&mut |f| older.push(f.header.seq));
            assert_eq!((older, newest.map(|f| f.header.seq)), (vec![1, 2], Some(3)));
            let _ = recorder.finish();
        }
        rt_core::ipc::remove_domain_leftovers(&prefix).unwrap();
    }
}
