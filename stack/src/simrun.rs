//! A run in simulation mode: every node in one thread on the simulated
//! clock, recorded, summarised.
//!
//! The nodes are [`crate::graph`]'s, on in-process topics with the hooks'
//! fault tap on what they publish. Stepping order each tick: plant
//! (publishes the state at the tick, then integrates with the forces it
//! last received), sensors, supervisor, controller, actuators. A force
//! computed from the sample of tick k is
//! applied from tick k+1: one sample of computation delay, as on the
//! vehicle.

use crate::config::Config;
use crate::graph::{self, Faults, LocalTransport};
use crate::record::{ActiveRow, Row, TimeSeries};
use controller::ControllerKind;
use plant::model::State;
use plant::{Plant, Variant, Vehicle};
use rt_core::msg::{
    ActuatorState, ControlCommand, Mode, Permit, PlantTruth, SensorFrame, WHEELSETS,
};
use rt_core::SimRuntime;
use std::cell::{Cell, RefCell};
use std::rc::Rc;
use supervisor::Fault;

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

pub use crate::graph::{Hooks, NoHooks, Samples};

/// Runs the scenario of `cfg` with the given bogie variant. The config must
/// have been validated.
pub fn run(cfg: &Config, variant: Variant) -> SimOutcome {
    run_with(cfg, variant, &mut NoHooks)
}

/// Runs the scenario with hooks (fault injection, observation); the caller
/// keeps the hooks and what they recorded.
pub fn run_with<H: Hooks>(cfg: &Config, variant: Variant, hooks: &mut H) -> SimOutcome {
    let tick_ns = cfg.run.tick_us * 1000;
    let ticks = (cfg.run.duration_s * 1e9 / tick_ns as f64).round() as u64;
    let every = cfg.run.record_interval_ms * 1_000_000 / tick_ns;
    let hooks = Rc::new(RefCell::new(hooks));
    let tick = Rc::new(Cell::new(0u64));
    let tap: Rc<RefCell<dyn Hooks + '_>> = hooks.clone();
    let mut x = LocalTransport::new(Some(Faults::new(tap, Rc::clone(&tick))));
    let truth_seen = x.observer::<PlantTruth>();
    let wired = "the simulation's graph has one publisher per topic";
    let plant_node = graph::plant(cfg, &mut x, variant).expect(wired);
    let mut plant_node = if cfg.run.same_tick_actuation {
        plant_node.with_same_tick_actuation()
    } else {
        plant_node
    };
    let outer_is_left = plant_node.plant().track().dominant_curvature_1pm() >= 0.0;
    let vehicle = plant_node.plant().vehicle().clone();
    let mut recorder = TimeSeries::new(outer_is_left, (ticks / every + 2) as usize);
    let mut rt = SimRuntime::new(tick_ns);

    if variant != Variant::Active {
        recorder.record(plant_node.plant(), None);
        while rt.tick() < ticks {
            let t = rt.tick();
            tick.set(t);
            rt.step(&mut [&mut plant_node]);
            plant_node.finish_tick();
            hooks.borrow_mut().observe(
                t,
                &Samples {
                    truth: truth_seen.peek(),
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

    let backend = graph::sim_sensors(cfg, &mut x).expect(wired);
    let mut sensors_node = graph::sensors(&mut x, backend).expect(wired);
    let mut supervisor_node = graph::supervisor(cfg, &mut x).expect(wired);
    let mut controller_node = graph::controller(cfg, &mut x).expect(wired);
    let kind = controller_node.law().kind();
    let backend = graph::sim_actuators(cfg, &mut x).expect(wired);
    let mut actuators_node = graph::actuators(cfg, &mut x, backend).expect(wired);
    let frames_seen = x.observer::<SensorFrame>();
    let permit_rx = x.observer::<Permit>();
    let command_rx = x.observer::<ControlCommand>();
    let state_rx = x.observer::<ActuatorState>();
    let observe = |recorder: &mut TimeSeries, plant: &Plant| {
        let mode = permit_rx.peek().map_or(Mode::Passive as u8, |p| p.mode);
        let row = ActiveRow::of(mode, command_rx.peek().as_ref(), state_rx.peek().as_ref());
        recorder.record(plant, Some(row));
    };
    observe(&mut recorder, plant_node.plant());
    while rt.tick() < ticks {
        let t = rt.tick();
        tick.set(t);
        hooks.borrow_mut().before_tick(t, plant_node.plant_mut());
        // The order of the nodes below.
        use rt_core::NodeKind as K;
        const KINDS: [K; 5] = [
            K::Plant,
            K::Sensors,
            K::Supervisor,
            K::Controller,
            K::Actuators,
        ];
        let runs: [bool; 5] = {
            let h = hooks.borrow();
            KINDS.map(|k| h.runs(t, k))
        };
        rt.step_some(
            &mut [
                &mut plant_node,
                &mut sensors_node,
                &mut supervisor_node,
                &mut controller_node,
                &mut actuators_node,
            ],
            |i| runs[i],
        );
        plant_node.finish_tick();
        let mut h = hooks.borrow_mut();
        h.applied(t, &plant_node.forces_n());
        h.after_tick(t, permit_rx.peek().as_ref(), state_rx.peek().as_ref());
        h.observe(
            t,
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
