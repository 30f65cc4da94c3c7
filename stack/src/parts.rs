//! The stack's parts built from its config: the plant of a vehicle
//! variant, the vehicle design the control laws are tuned on, the line's
//! track map, and the steering law. The graph and the linear analysis build
//! from the same functions, so a node and its linearisation agree.

use crate::config::Config;
use actuators::Linkage;
use controller::{SteeringLaw, VehicleDesign};
use plant::model::{wheelset_dof, State};
use plant::{Plant, Variant, Vehicle};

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
        cfg.plant_integrator(),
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
