//! The node graph, wired once: which node reads and writes which topic,
//! built from the config for any [`Transport`] (the in-process topics of
//! simulation mode, [`LocalTransport`], or iceoryx2 in process mode,
//! [`IpcTransport`]) and any backend.
//!
//! A fault plan or a test acts on the run through one tap, [`Faults`], on
//! the samples a node publishes (a frame changed or dropped, an actuator's
//! force lost), in both modes; what it does to whole nodes (killed,
//! frozen, silent, late) is the runtime's: the simulation loop skips the
//! node's step, the process mode's executor gate or the launcher's
//! signals stop it.

use crate::config::Config;
use actuators::{ActuatorsNode, Linkage};
use anyhow::anyhow;
use controller::ControllerNode;
use plant::node::PlantNode;
use plant::{Plant, Variant};
use rt_core::exec::ports::{CallTimed, Measure, Shared, Timed};
use rt_core::exec::timing::Probe;
use rt_core::ipc::IpcNode;
use rt_core::msg::{
    ActuatorState, ControlCommand, Message, Permit, PlantTruth, SensorFrame, WHEELSETS,
};
use rt_core::port::{
    local_topic, LocalPublisher, LocalSubscriber, Publisher, SendError, Subscriber,
};
use rt_core::NodeKind;
use sensors::{SensorsNode, SimBackend, SimSensors};
use std::any::Any;
use std::cell::{Cell, RefCell};
use std::collections::HashMap;
use std::rc::Rc;
use supervisor::{Supervisor, SupervisorNode};

/// A publisher of the graph (dispatched once per sample).
pub type Pub<'a, T> = Box<dyn Publisher<T> + 'a>;
/// A subscriber of the graph.
pub type Sub<'a, T> = Box<dyn Subscriber<T> + 'a>;

/// Something a test or a fault plan does to the run as it goes.
pub trait Hooks {
    /// Called with every sensor frame before the supervisor and the
    /// controller see it, at tick `tick`; may change it.
    fn on_frame(&mut self, _tick: u64, _frame: &mut SensorFrame) {}
    /// Whether the frame of tick `tick` is delivered at all (a dropout).
    fn keep_frame(&mut self, _tick: u64) -> bool {
        true
    }
    /// Whether node `kind` runs in tick `tick` (killed, frozen, late or
    /// silent nodes do not).
    fn runs(&self, _tick: u64, _kind: NodeKind) -> bool {
        true
    }
    /// Called with every actuator state before anyone sees it; may change
    /// it (a force lost between the drive and the linkage).
    fn on_actuator_state(&mut self, _tick: u64, _state: &mut ActuatorState) {}
    /// Called with every controller command before anyone sees it; may
    /// change it (an inverted or oscillating output).
    fn on_command(&mut self, _tick: u64, _command: &mut ControlCommand) {}
    /// Called with every permit before anyone sees it; may change it (a
    /// run with the supervisor's reaction taken out).
    fn on_permit(&mut self, _tick: u64, _permit: &mut Permit) {}
    /// Called before each tick with the plant (a jammed mechanism).
    fn before_tick(&mut self, _tick: u64, _plant: &mut Plant) {}
    /// Called after each tick with the actuator forces the plant applied.
    fn applied(&mut self, _tick: u64, _forces_n: &[f64; WHEELSETS]) {}
    /// Called after each tick with the newest sample of every topic (a
    /// recording keeps the ones it has not seen).
    fn observe(&mut self, _tick: u64, _s: &Samples) {}
    /// Called after each tick with the supervisor's latest permit.
    fn after_tick(
        &mut self,
        _tick: u64,
        _permit: Option<&Permit>,
        _actuators: Option<&ActuatorState>,
    ) {
    }
}

impl<H: Hooks + ?Sized> Hooks for &mut H {
    fn on_frame(&mut self, tick: u64, frame: &mut SensorFrame) {
        (**self).on_frame(tick, frame)
    }
    fn keep_frame(&mut self, tick: u64) -> bool {
        (**self).keep_frame(tick)
    }
    fn runs(&self, tick: u64, kind: NodeKind) -> bool {
        (**self).runs(tick, kind)
    }
    fn on_actuator_state(&mut self, tick: u64, state: &mut ActuatorState) {
        (**self).on_actuator_state(tick, state)
    }
    fn on_command(&mut self, tick: u64, command: &mut ControlCommand) {
        (**self).on_command(tick, command)
    }
    fn on_permit(&mut self, tick: u64, permit: &mut Permit) {
        (**self).on_permit(tick, permit)
    }
    fn before_tick(&mut self, tick: u64, plant: &mut Plant) {
        (**self).before_tick(tick, plant)
    }
    fn applied(&mut self, tick: u64, forces_n: &[f64; WHEELSETS]) {
        (**self).applied(tick, forces_n)
    }
    fn observe(&mut self, tick: u64, s: &Samples) {
        (**self).observe(tick, s)
    }
    fn after_tick(&mut self, tick: u64, permit: Option<&Permit>, a: Option<&ActuatorState>) {
        (**self).after_tick(tick, permit, a)
    }
}

/// The newest sample of every topic after a tick (none yet: `None`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Samples {
    /// `plant/truth`.
    pub truth: Option<PlantTruth>,
    /// `sensors/frame`, as the supervisor and controller received it.
    pub frame: Option<SensorFrame>,
    /// `controller/command`.
    pub command: Option<ControlCommand>,
    /// `supervisor/permit`.
    pub permit: Option<Permit>,
    /// `actuators/state`, as the others received it.
    pub state: Option<ActuatorState>,
}

/// No hooks: the run as configured.
pub struct NoHooks;
impl Hooks for NoHooks {}

/// The tap through which hooks act on published samples: the hooks, and
/// the plant tick they are told.
#[derive(Clone)]
pub struct Faults<'a> {
    hooks: Rc<RefCell<dyn Hooks + 'a>>,
    tick: Rc<Cell<u64>>,
}

impl<'a> Faults<'a> {
    /// `hooks`, told the tick `tick` holds.
    pub fn new(hooks: Rc<RefCell<dyn Hooks + 'a>>, tick: Rc<Cell<u64>>) -> Self {
        Self { hooks, tick }
    }
}

/// What the fault tap does to a message type on its way out. The plant's
/// truth is never touched.
pub trait Tapped: Message {
    /// The sample as it goes out, or `None` when it is dropped.
    fn through(_faults: &Faults<'_>, sample: &Self) -> Option<Self> {
        Some(*sample)
    }
}

impl Tapped for SensorFrame {
    fn through(faults: &Faults<'_>, sample: &Self) -> Option<Self> {
        let tick = faults.tick.get();
        let mut hooks = faults.hooks.borrow_mut();
        if !hooks.keep_frame(tick) {
            return None;
        }
        let mut f = *sample;
        hooks.on_frame(tick, &mut f);
        Some(f)
    }
}

impl Tapped for ActuatorState {
    /// A lost force: the load cell reads what it leaves, nothing.
    fn through(faults: &Faults<'_>, sample: &Self) -> Option<Self> {
        let mut a = *sample;
        faults
            .hooks
            .borrow_mut()
            .on_actuator_state(faults.tick.get(), &mut a);
        Some(a)
    }
}

impl Tapped for ControlCommand {
    /// An inverted or oscillating output.
    fn through(faults: &Faults<'_>, sample: &Self) -> Option<Self> {
        let mut c = *sample;
        faults
            .hooks
            .borrow_mut()
            .on_command(faults.tick.get(), &mut c);
        Some(c)
    }
}

impl Tapped for Permit {
    /// A run without the supervisor's reaction.
    fn through(faults: &Faults<'_>, sample: &Self) -> Option<Self> {
        let mut p = *sample;
        faults
            .hooks
            .borrow_mut()
            .on_permit(faults.tick.get(), &mut p);
        Some(p)
    }
}

impl Tapped for PlantTruth {}

/// A publisher behind the fault tap.
struct TappedPublisher<'a, P> {
    inner: P,
    faults: Option<Faults<'a>>,
}

impl<T: Tapped, P: Publisher<T>> Publisher<T> for TappedPublisher<'_, P> {
    fn send(&mut self, sample: &T) -> Result<(), SendError> {
        let Some(faults) = &self.faults else {
            return self.inner.send(sample);
        };
        match T::through(faults, sample) {
            Some(s) => self.inner.send(&s),
            None => Ok(()),
        }
    }
}

/// Ports by message type: what a node's builder asks for.
pub trait Transport<'a> {
    /// A publisher of `T`'s topic.
    fn publisher<T: Tapped>(&mut self) -> anyhow::Result<Pub<'a, T>>;
    /// A publisher of `T`'s topic whose samples wake the nodes waiting on
    /// it (the controller on frames, the actuators on commands).
    fn waking_publisher<T: Tapped>(&mut self) -> anyhow::Result<Pub<'a, T>> {
        self.publisher()
    }
    /// The node's main input: the one it measures its hop on.
    fn input<T: Tapped>(&mut self) -> anyhow::Result<Sub<'a, T>> {
        self.subscriber()
    }
    /// Any other subscriber of `T`'s topic.
    fn subscriber<T: Tapped>(&mut self) -> anyhow::Result<Sub<'a, T>>;
}

struct LocalSlot<T> {
    publisher: Option<LocalPublisher<T>>,
    subscriber: LocalSubscriber<T>,
}

/// The in-process topics of simulation mode: one thread, each topic
/// holding its newest sample.
pub struct LocalTransport<'a> {
    topics: HashMap<&'static str, Box<dyn Any>>,
    faults: Option<Faults<'a>>,
}

impl<'a> LocalTransport<'a> {
    /// Topics with the fault tap `faults` on what is published.
    pub fn new(faults: Option<Faults<'a>>) -> Self {
        Self {
            topics: HashMap::new(),
            faults,
        }
    }

    fn slot<T: Message>(&mut self) -> &mut LocalSlot<T> {
        self.topics
            .entry(T::TOPIC)
            .or_insert_with(|| {
                let (publisher, subscriber) = local_topic::<T>();
                Box::new(LocalSlot {
                    publisher: Some(publisher),
                    subscriber,
                })
            })
            .downcast_mut()
            .expect("one message type per topic")
    }

    /// A subscriber for observers (recorders, the run's hooks), which
    /// [`LocalSubscriber::peek`] the newest sample without taking it.
    pub fn observer<T: Message>(&mut self) -> LocalSubscriber<T> {
        self.slot::<T>().subscriber.clone()
    }
}

impl<'a> Transport<'a> for LocalTransport<'a> {
    fn publisher<T: Tapped>(&mut self) -> anyhow::Result<Pub<'a, T>> {
        let faults = self.faults.clone();
        let inner = self
            .slot::<T>()
            .publisher
            .take()
            .ok_or_else(|| anyhow!("`{}` has a publisher already", T::TOPIC))?;
        Ok(Box::new(TappedPublisher { inner, faults }))
    }

    fn subscriber<T: Tapped>(&mut self) -> anyhow::Result<Sub<'a, T>> {
        Ok(Box::new(self.slot::<T>().subscriber.clone()))
    }
}

/// iceoryx2 ports of one node's process: its main input measured (hop,
/// and for the controller the end-to-end age) against the executor's step
/// time, the fault tap on what it publishes.
pub struct IpcTransport<'n> {
    ipc: &'n IpcNode,
    kind: NodeKind,
    now: Rc<Cell<u64>>,
    probe: Probe,
    faults: Option<Faults<'static>>,
    input_lost: Option<Rc<dyn Fn() -> u64>>,
}

impl<'n> IpcTransport<'n> {
    /// Ports of node `kind` on `ipc`, measured with `probe` against `now`.
    pub fn new(
        ipc: &'n IpcNode,
        kind: NodeKind,
        (now, probe): (Rc<Cell<u64>>, Probe),
        faults: Option<Faults<'static>>,
    ) -> Self {
        Self {
            ipc,
            kind,
            now,
            probe,
            faults,
            input_lost: None,
        }
    }

    /// The main input's count of samples never received (0 without a main
    /// input), as a counter the loop keeps.
    pub fn input_lost(&self) -> impl Fn() -> u64 + 'static {
        let f = self.input_lost.clone();
        move || f.as_ref().map_or(0, |f| f())
    }
}

impl Transport<'static> for IpcTransport<'_> {
    fn publisher<T: Tapped>(&mut self) -> anyhow::Result<Pub<'static, T>> {
        let inner = CallTimed::new(self.ipc.publisher::<T>(T::TOPIC)?, self.probe.clone());
        Ok(Box::new(TappedPublisher {
            inner,
            faults: self.faults.clone(),
        }))
    }

    fn waking_publisher<T: Tapped>(&mut self) -> anyhow::Result<Pub<'static, T>> {
        let inner = CallTimed::new(
            self.ipc.notifying_publisher::<T>(T::TOPIC)?,
            self.probe.clone(),
        );
        Ok(Box::new(TappedPublisher {
            inner,
            faults: self.faults.clone(),
        }))
    }

    fn input<T: Tapped>(&mut self) -> anyhow::Result<Sub<'static, T>> {
        let measure = Measure {
            hop: true,
            // From the sensor sample's origin to the controller's step
            // (the actuators measure theirs after applying the force).
            end_to_end: self.kind == NodeKind::Controller,
        };
        let timed = Shared::new(Timed::new(
            self.ipc.subscriber::<T>(T::TOPIC)?,
            Rc::clone(&self.now),
            self.probe.clone(),
            measure,
        ));
        let counter = timed.clone();
        self.input_lost = Some(Rc::new(move || counter.lost_samples()));
        Ok(Box::new(timed))
    }

    fn subscriber<T: Tapped>(&mut self) -> anyhow::Result<Sub<'static, T>> {
        Ok(Box::new(CallTimed::new(
            self.ipc.subscriber::<T>(T::TOPIC)?,
            self.probe.clone(),
        )))
    }
}

/// The tick of `cfg` in seconds, as every node is given it.
pub fn tick_s(cfg: &Config) -> f64 {
    (cfg.run.tick_us * 1000) as f64 * 1e-9
}

/// The plant of `cfg` for a variant: publishes `plant/truth`; the active
/// bogie reads `actuators/state` (its main input) through the linkage.
pub fn plant<'a>(
    cfg: &Config,
    x: &mut impl Transport<'a>,
    variant: Variant,
) -> anyhow::Result<PlantNode<Pub<'a, PlantTruth>, Sub<'a, ActuatorState>>> {
    let plant = crate::parts::build_plant(cfg, variant);
    let truth = x.publisher::<PlantTruth>()?;
    let actuation = match variant {
        Variant::Active => Some((Linkage::new(cfg.actuators.linkage.clone()), x.input()?)),
        Variant::Conventional => None,
    };
    // A driver that falls silent de-energises: its force is gone after the
    // same timeout after which it would drop its own permit.
    Ok(PlantNode::new(plant, truth, actuation)
        .with_actuator_timeout((cfg.actuators.permit_timeout_ms * 1e6) as u64))
}

/// The sensors over `backend`: `sensors/frame`, waking the controller.
pub fn sensors<'a, B: sensors::Backend>(
    x: &mut impl Transport<'a>,
    backend: B,
) -> anyhow::Result<SensorsNode<B, Pub<'a, SensorFrame>>> {
    Ok(SensorsNode::new(backend, x.waking_publisher()?))
}

/// The simulated sensors' backend: the sensors of `cfg` looking at
/// `plant/truth`, their main input.
pub fn sim_sensors<'a>(
    cfg: &Config,
    x: &mut impl Transport<'a>,
) -> anyhow::Result<SimBackend<Sub<'a, PlantTruth>>> {
    Ok(SimBackend::new(
        SimSensors::new(cfg.sensors.clone(), cfg.run.seed),
        x.input()?,
    ))
}

/// The supervisor of `cfg`: every frame (its main input), the actuators'
/// states and the commands in, `supervisor/permit` out.
#[allow(clippy::type_complexity)]
pub fn supervisor<'a>(
    cfg: &Config,
    x: &mut impl Transport<'a>,
) -> anyhow::Result<
    SupervisorNode<
        Sub<'a, SensorFrame>,
        Sub<'a, ActuatorState>,
        Sub<'a, ControlCommand>,
        Pub<'a, Permit>,
    >,
> {
    let node = SupervisorNode::new(
        Supervisor::with_period(cfg.supervisor.clone(), cfg.run.tick_us * 1000),
        x.input()?,
        x.subscriber()?,
        x.subscriber()?,
        x.publisher()?,
    );
    Ok(if cfg.supervisor.command_monitor {
        // The controller's computation again, built as the controller's.
        let commander = controller::Commander::new(
            crate::parts::steering_law(cfg, tick_s(cfg)),
            Linkage::new(cfg.actuators.linkage.clone()),
        );
        let mut monitor = crate::monitor::CommandMonitor::new(commander);
        if cfg.io.backend != crate::config::IoBackend::Udp {
            // The drives are the simulated ones: the model is theirs.
            monitor = monitor.with_drive_model(
                &cfg.actuators,
                cfg.actuators.linkage.stroke_limit_m,
                tick_s(cfg),
            );
        }
        node.with_command_reference(Box::new(monitor))
    } else {
        node
    })
}

/// The controller of `cfg`: frames (its main input), permits and the
/// actuators' states in, `controller/command` out, waking the actuators.
#[allow(clippy::type_complexity)]
pub fn controller<'a>(
    cfg: &Config,
    x: &mut impl Transport<'a>,
) -> anyhow::Result<
    ControllerNode<
        Sub<'a, SensorFrame>,
        Sub<'a, Permit>,
        Sub<'a, ActuatorState>,
        Pub<'a, ControlCommand>,
    >,
> {
    Ok(ControllerNode::new(
        crate::parts::steering_law(cfg, tick_s(cfg)),
        Linkage::new(cfg.actuators.linkage.clone()),
        x.input()?,
        x.subscriber()?,
        x.subscriber()?,
        x.waking_publisher()?,
    ))
}

/// The actuators of `cfg` over `backend`: commands (their main input) and
/// permits in, `actuators/state` out.
#[allow(clippy::type_complexity)]
pub fn actuators<'a, B: actuators::Backend>(
    cfg: &Config,
    x: &mut impl Transport<'a>,
    backend: B,
) -> anyhow::Result<
    ActuatorsNode<Sub<'a, ControlCommand>, Sub<'a, Permit>, B, Pub<'a, ActuatorState>>,
> {
    Ok(ActuatorsNode::new(
        backend,
        x.input()?,
        x.subscriber()?,
        cfg.actuators.permit_timeout_ms,
        x.publisher()?,
    ))
}

/// The simulated servos of `cfg`, their strokes read from `plant/truth`.
pub fn sim_actuators<'a>(
    cfg: &Config,
    x: &mut impl Transport<'a>,
) -> anyhow::Result<actuators::SimBackend<Sub<'a, PlantTruth>>> {
    Ok(actuators::SimBackend::new(
        &cfg.actuators,
        Linkage::new(cfg.actuators.linkage.clone()),
        tick_s(cfg),
        x.subscriber()?,
    ))
}
