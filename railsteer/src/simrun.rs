//! A run in simulation mode: every node in one thread on the simulated
//! clock, recorded, summarised.
//!
//! Stepping order each tick: plant (publishes the state at the tick, then
//! integrates with the forces it last received), sensors, the frame relay
//! (hooks: fault injection), supervisor, controller, actuators, the state
//! relay. A force computed from the sample of tick k is
//! applied from tick k+1: one sample of computation delay, as on the
//! vehicle.

use crate::config::Config;
use crate::record::{ActiveRow, ActuationRow, Recorder, Row};
use actuators::{ActuatorsNode, Linkage};
use controller::{ControllerKind, ControllerNode, SteeringLaw, VehicleDesign};
use plant::model::{wheelset_dof, State};
use plant::node::PlantNode;
use plant::{Plant, Variant, Vehicle};
use rt_core::msg::{
    ActuatorState, ControlCommand, Mode, Permit, PlantTruth, SensorFrame, WHEELSETS,
};
use rt_core::node::Node;
use rt_core::port::{local_topic, LocalPublisher, LocalSubscriber, Publisher, Subscriber};
use rt_core::SimRuntime;
use sensors::{SensorsNode, SimSensors};
use supervisor::{Fault, Supervisor, SupervisorNode};

/// What a simulation run produced.
#[derive(Debug)]
pub struct SimOutcome {
    /// The bogie variant that ran.
    pub variant: Variant,
    /// The recorded rows.
    pub rows: Vec<Row>,
    /// Whether the outer wheel is the left one.
    pub outer_is_left: bool,
    /// Ticks simulated.
    pub ticks: u64,
    /// The model constants the run used.
    pub vehicle: Vehicle,
    /// The control law that ran (active vehicle).
    pub controller: Option<ControllerKind>,
    /// The supervisor's mode at the end (active vehicle).
    pub final_mode: Option<Mode>,
    /// Every fault the supervisor latched.
    pub faults: Vec<Fault>,
    /// The plant's state, track geometry and yaw torques at the end: the
    /// operating point for a linearisation (simulation runs).
    pub final_point: Option<(State, plant::model::Geometry, [f64; WHEELSETS])>,
    /// The actuators the law's last command held short of their end stops.
    pub final_stroke_held: [bool; WHEELSETS],
}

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
    fn runs(&self, _tick: u64, _kind: rt_core::NodeKind) -> bool {
        true
    }
    /// Called with every actuator state before anyone sees it; may change
    /// it (a force lost between the drive and the linkage).
    fn on_actuator_state(&mut self, _tick: u64, _state: &mut ActuatorState) {}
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

/// Builds the plant of a config for a variant.
pub fn build_plant(cfg: &Config, variant: Variant) -> Plant {
    let mut vehicle = Vehicle::new(&cfg.vehicle, &cfg.contact, variant, cfg.run.speed_kmh / 3.6);
    if variant == Variant::Active {
        // The active bogie carries the steering mechanism, end stops and all,
        // whether its actuators push or not.
        let linkage = Linkage::new(cfg.actuators.linkage.clone());
        let (a, b) = linkage.steering_at_stroke_limits();
        vehicle = vehicle.with_steering_stops(
            a.min(b),
            a.max(b),
            cfg.actuators.linkage.end_stop_yaw_stiffness_n_m_per_rad,
        );
    }
    let mut x0 = State::zeros();
    for (i, y_mm) in cfg.run.initial_lateral_offset_mm.iter().enumerate() {
        x0[wheelset_dof(i)] = y_mm * 1e-3;
    }
    Plant::new(
        vehicle,
        cfg.build_track(),
        cfg.run.start_position_m,
        x0,
        cfg.run.tick_us * 1000,
        cfg.run.substeps,
    )
}

/// The design data the controller is given (not simulator state).
pub fn vehicle_design(cfg: &Config) -> VehicleDesign {
    let b1 = cfg.vehicle.primary.axle_box_half_spacing_m;
    VehicleDesign {
        half_gauge_m: cfg.vehicle.half_gauge_m,
        wheel_radius_m: cfg.vehicle.wheel_radius_m,
        conicity: cfg.vehicle.conicity_active,
        primary_yaw_n_m_per_rad: 2.0 * cfg.vehicle.primary.longitudinal_stiffness_n_per_m * b1 * b1,
        semi_wheelbase_m: cfg.vehicle.semi_wheelbase_m,
        bogie_half_distance_m: cfg.vehicle.bogie_half_distance_m,
        flange_clearance_m: cfg.contact.flange_clearance_m,
        actuator_force_limit_n: cfg.actuators.force_limit_n,
        stroke_limit_m: cfg.actuators.linkage.stroke_limit_m,
        steering: crate::design::steering_model(cfg),
    }
}

/// The line's track map, as the controller is given it: the curvature of
/// the configured track's segments.
pub fn track_map(cfg: &Config) -> controller::TrackMap {
    controller::TrackMap::new(
        cfg.build_track()
            .curvature_pieces()
            .map(|(start_m, length_m, k0, k1)| controller::MapPiece {
                start_m,
                length_m,
                curvature_start_1pm: k0,
                curvature_end_1pm: k1,
            })
            .collect(),
    )
}

/// The steering law of `cfg` sampled every `dt_s`, with its design data and
/// the line's track map: the one way every runtime builds it.
pub fn steering_law(cfg: &Config, dt_s: f64) -> SteeringLaw {
    SteeringLaw::new(cfg.controller.clone(), vehicle_design(cfg), dt_s).with_map(track_map(cfg))
}

/// Passes sensor frames on, through the hooks.
struct FrameRelay<'h, H> {
    input: LocalSubscriber<SensorFrame>,
    output: LocalPublisher<SensorFrame>,
    hooks: &'h std::cell::RefCell<&'h mut H>,
    tick: u64,
}

impl<H: Hooks> Node for FrameRelay<'_, H> {
    fn name(&self) -> &'static str {
        "frame-relay"
    }
    fn step(&mut self, _now_ns: u64) {
        if let Some(mut f) = self.input.latest() {
            let mut hooks = self.hooks.borrow_mut();
            if hooks.keep_frame(self.tick) {
                hooks.on_frame(self.tick, &mut f);
                let _ = self.output.send(&f);
            }
        }
        self.tick += 1;
    }
}

/// Passes actuator states on, through the hooks.
struct StateRelay<'h, H> {
    input: LocalSubscriber<ActuatorState>,
    output: LocalPublisher<ActuatorState>,
    hooks: &'h std::cell::RefCell<&'h mut H>,
    tick: u64,
}

impl<H: Hooks> Node for StateRelay<'_, H> {
    fn name(&self) -> &'static str {
        "state-relay"
    }
    fn step(&mut self, _now_ns: u64) {
        if let Some(mut a) = self.input.latest() {
            self.hooks.borrow_mut().on_actuator_state(self.tick, &mut a);
            let _ = self.output.send(&a);
        }
        self.tick += 1;
    }
}

/// Runs the scenario of `cfg` with the given bogie variant. The config must
/// have been validated.
pub fn run(cfg: &Config, variant: Variant) -> SimOutcome {
    run_with(cfg, variant, &mut NoHooks)
}

/// Runs the scenario with hooks (fault injection, observation); the caller
/// keeps the hooks and what they recorded.
pub fn run_with<H: Hooks>(cfg: &Config, variant: Variant, hooks: &mut H) -> SimOutcome {
    let tick_ns = cfg.run.tick_us * 1000;
    let dt_s = tick_ns as f64 * 1e-9;
    let ticks = (cfg.run.duration_s * 1e9 / tick_ns as f64).round() as u64;
    let every = cfg.run.record_interval_ms * 1_000_000 / tick_ns;
    let plant = build_plant(cfg, variant);
    let outer_is_left = plant.track().dominant_curvature_1pm() >= 0.0;
    let vehicle = plant.vehicle().clone();
    let linkage = Linkage::new(cfg.actuators.linkage.clone());
    let hooks = std::cell::RefCell::new(hooks);

    let (truth_tx, truth_rx) = local_topic::<PlantTruth>();
    let (state_tx, state_rx) = local_topic::<ActuatorState>();
    let active = variant == Variant::Active;
    // A driver that falls silent de-energises: its force is gone after the
    // same timeout after which it would drop its own permit.
    let plant_node = PlantNode::new(
        plant,
        truth_tx,
        active.then(|| (linkage.clone(), state_rx.clone())),
    )
    .with_actuator_timeout((cfg.actuators.permit_timeout_ms * 1e6) as u64);
    let mut plant_node = if cfg.run.same_tick_actuation {
        plant_node.with_same_tick_actuation()
    } else {
        plant_node
    };
    let mut recorder = Recorder::new(outer_is_left, (ticks / every + 2) as usize);
    let mut rt = SimRuntime::new(tick_ns);

    if !active {
        recorder.record(plant_node.plant(), None);
        while rt.tick() < ticks {
            let tick = rt.tick();
            rt.step(&mut [&mut plant_node]);
            plant_node.finish_tick();
            hooks.borrow_mut().observe(
                tick,
                &Samples {
                    truth: truth_rx.peek(),
                    ..Samples::default()
                },
            );
            if rt.tick().is_multiple_of(every) {
                recorder.record(plant_node.plant(), None);
            }
        }
        let p = plant_node.plant();
        let final_point = Some((*p.state(), *p.geometry(), plant_node.torque_n_m()));
        return SimOutcome {
            variant,
            rows: recorder.into_rows(),
            outer_is_left,
            ticks,
            vehicle,
            controller: None,
            final_mode: None,
            faults: Vec::new(),
            final_point,
            final_stroke_held: [false; WHEELSETS],
        };
    }

    let (raw_tx, raw_rx) = local_topic::<SensorFrame>();
    let (frame_tx, frame_rx) = local_topic::<SensorFrame>();
    let (permit_tx, permit_rx) = local_topic::<Permit>();
    let (command_tx, command_rx) = local_topic::<ControlCommand>();
    let truth_seen = truth_rx.clone();
    let frames_seen = frame_rx.clone();
    let mut sensors_node = SensorsNode::new(
        sensors::SimBackend::new(
            SimSensors::new(cfg.sensors.clone(), cfg.run.seed),
            truth_rx.clone(),
        ),
        raw_tx,
    );
    let mut relay = FrameRelay {
        input: raw_rx,
        output: frame_tx,
        hooks: &hooks,
        tick: 0,
    };
    let mut supervisor_node = SupervisorNode::new(
        Supervisor::with_period(cfg.supervisor.clone(), tick_ns),
        frame_rx.clone(),
        state_rx.clone(),
        command_rx.clone(),
        permit_tx,
    );
    let law = steering_law(cfg, dt_s);
    let kind = law.kind();
    let mut controller_node = ControllerNode::new(
        law,
        linkage.clone(),
        frame_rx,
        permit_rx.clone(),
        state_rx.clone(),
        command_tx,
    );
    let (raw_state_tx, raw_state_rx) = local_topic::<ActuatorState>();
    let mut actuators_node = ActuatorsNode::new(
        actuators::SimBackend::new(&cfg.actuators, linkage, dt_s, truth_rx),
        command_rx.clone(),
        permit_rx.clone(),
        cfg.actuators.permit_timeout_ms,
        raw_state_tx,
    );
    let mut state_relay = StateRelay {
        input: raw_state_rx,
        output: state_tx,
        hooks: &hooks,
        tick: 0,
    };
    let observe = |recorder: &mut Recorder, plant: &Plant| {
        let permit = permit_rx.peek();
        let state = state_rx.peek();
        let command = command_rx.peek();
        let active = ActiveRow {
            mode: permit.map_or(Mode::Passive as u8, |p| p.mode),
            wheelsets: std::array::from_fn(|w| ActuationRow {
                reference_m: command.map_or(0.0, |c| c.reference_m[w]),
                stroke_m: state.map_or(0.0, |s| s.stroke_m[w]),
                force_n: state.map_or(0.0, |s| s.force_n[w]),
                enabled: state.is_some_and(|s| s.enabled[w] != 0),
            }),
        };
        recorder.record(plant, Some(active));
    };
    observe(&mut recorder, plant_node.plant());
    while rt.tick() < ticks {
        let tick = rt.tick();
        hooks.borrow_mut().before_tick(tick, plant_node.plant_mut());
        // The order of the nodes below; the relays always run.
        use rt_core::NodeKind as K;
        const KINDS: [Option<K>; 7] = [
            Some(K::Plant),
            Some(K::Sensors),
            None,
            Some(K::Supervisor),
            Some(K::Controller),
            Some(K::Actuators),
            None,
        ];
        let runs: [bool; 7] = {
            let h = hooks.borrow();
            KINDS.map(|k| k.is_none_or(|k| h.runs(tick, k)))
        };
        rt.step_some(
            &mut [
                &mut plant_node,
                &mut sensors_node,
                &mut relay,
                &mut supervisor_node,
                &mut controller_node,
                &mut actuators_node,
                &mut state_relay,
            ],
            |i| runs[i],
        );
        plant_node.finish_tick();
        let mut h = hooks.borrow_mut();
        h.applied(tick, &plant_node.forces_n());
        h.after_tick(tick, permit_rx.peek().as_ref(), state_rx.peek().as_ref());
        h.observe(
            tick,
            &Samples {
                truth: truth_seen.peek(),
                frame: frames_seen.peek(),
                command: command_rx.peek(),
                permit: permit_rx.peek(),
                state: state_rx.peek(),
            },
        );
        drop(h);
        if rt.tick().is_multiple_of(every) {
            observe(&mut recorder, plant_node.plant());
        }
    }
    let sup = supervisor_node.supervisor();
    let p = plant_node.plant();
    let final_point = Some((*p.state(), *p.geometry(), plant_node.torque_n_m()));
    SimOutcome {
        variant,
        rows: recorder.into_rows(),
        outer_is_left,
        ticks,
        vehicle,
        controller: Some(kind),
        final_mode: Some(sup.mode()),
        faults: sup.faults().copied().collect(),
        final_point,
        final_stroke_held: command_rx.peek().map_or([false; WHEELSETS], |c| {
            std::array::from_fn(|w| c.stroke_held & (1 << w) != 0)
        }),
    }
}
