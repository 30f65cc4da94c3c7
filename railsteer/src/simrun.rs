//! A run in simulation mode: every node in one thread on the simulated
//! clock, recorded, summarised.

use crate::config::Config;
use crate::record::{Recorder, Row};
use plant::model::{wheelset_dof, State};
use plant::node::PlantNode;
use plant::{Plant, Variant, Vehicle};
use rt_core::msg::PlantTruth;
use rt_core::node::Node;
use rt_core::port::{local_topic, LocalSubscriber};
use rt_core::SimRuntime;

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
}

/// Builds the plant of a config for a variant.
pub fn build_plant(cfg: &Config, variant: Variant) -> Plant {
    let vehicle = Vehicle::new(&cfg.vehicle, &cfg.contact, variant, cfg.run.speed_kmh / 3.6);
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

/// Runs the scenario of `cfg` with the given bogie variant. The config must
/// have been validated.
pub fn run(cfg: &Config, variant: Variant) -> SimOutcome {
    let tick_ns = cfg.run.tick_us * 1000;
    let ticks = (cfg.run.duration_s * 1e9 / tick_ns as f64).round() as u64;
    let every = cfg.run.record_interval_ms * 1_000_000 / tick_ns;
    let plant = build_plant(cfg, variant);
    let outer_is_left = plant.track().dominant_curvature_1pm() >= 0.0;
    let vehicle = plant.vehicle().clone();

    // Nothing subscribes to the truth yet on the conventional vehicle; the
    // subscriber end is held so the topic has its reader from the start.
    let (truth_tx, _truth_rx): (_, LocalSubscriber<PlantTruth>) = local_topic();
    let mut plant_node = PlantNode::new(plant, truth_tx);
    let mut recorder = Recorder::new(outer_is_left, (ticks / every + 2) as usize);
    recorder.record(plant_node.plant());
    let mut rt = SimRuntime::new(tick_ns);
    while rt.tick() < ticks {
        let nodes: &mut [&mut dyn Node] = &mut [&mut plant_node];
        rt.step(nodes);
        if rt.tick().is_multiple_of(every) {
            recorder.record(plant_node.plant());
        }
    }
    SimOutcome {
        variant,
        rows: recorder.into_rows(),
        outer_is_left,
        ticks,
        vehicle,
    }
}
