//! Time integration of the vehicle model along a track.
//!
//! Classical fourth-order Runge-Kutta with a fixed step: a tick (1 ms) split
//! into `substeps`. The vehicle runs at constant speed, so the track position
//! of every body is known in advance and the geometry is evaluated once per
//! RK4 stage time, not once per derivative. Inputs (yaw torques) are held
//! over the tick, as a zero-order hold from the actuators would hold them.

use crate::model::{bogie_body, bogie_dof, wheelset_body};
use crate::model::{Geometry, State, TrackLoads, Vehicle, WheelsetContact, NQ};
use crate::track::Track;
use rt_core::msg::{BogieTruth, Header, PlantTruth, WheelsetTruth, BOGIES, WHEELSETS};

/// The vehicle running along a track, integrated in fixed steps.
#[derive(Debug, Clone)]
pub struct Plant {
    vehicle: Vehicle,
    track: Track,
    x: State,
    start_position_m: f64,
    tick_ns: u64,
    substeps: u32,
    ticks: u64,
    geometry: Geometry,
    /// The geometry's share of the derivative, kept with it.
    loads: TrackLoads,
}

impl Plant {
    /// A plant with the car body centre at `start_position_m` at time zero,
    /// in state `x0`, advancing `tick_ns` per [`Plant::step`] in `substeps`
    /// RK4 steps.
    pub fn new(
        vehicle: Vehicle,
        track: Track,
        start_position_m: f64,
        x0: State,
        tick_ns: u64,
        substeps: u32,
    ) -> Self {
        assert!(tick_ns > 0 && substeps > 0);
        let geometry = vehicle.geometry(&track, start_position_m);
        let loads = vehicle.track_loads(&geometry);
        Self {
            vehicle,
            track,
            x: x0,
            start_position_m,
            tick_ns,
            substeps,
            ticks: 0,
            geometry,
            loads,
        }
    }

    /// The model, to change (fault injection: a jammed mechanism). A
    /// change to what the track loads are made of (the speed, the masses,
    /// the wheel loads) shows from the next tick's second stage on: its
    /// first uses the loads kept from this tick's end. The jam and the end
    /// stops act at once.
    pub fn vehicle_mut(&mut self) -> &mut Vehicle {
        &mut self.vehicle
    }

    /// The model constants.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The track.
    pub fn track(&self) -> &Track {
        &self.track
    }

    /// The current state.
    pub fn state(&self) -> &State {
        &self.x
    }

    /// The geometry under every body now.
    pub fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// Simulated time since the start.
    pub fn time_ns(&self) -> u64 {
        self.ticks * self.tick_ns
    }

    /// Track position of the car body centre.
    pub fn position_m(&self) -> f64 {
        self.position_at(self.time_ns() as f64 * 1e-9)
    }

    fn position_at(&self, t_s: f64) -> f64 {
        self.start_position_m + self.vehicle.speed_mps * t_s
    }

    /// Advances one tick with the yaw torques held constant.
    pub fn step(&mut self, torque_n_m: &[f64; WHEELSETS]) {
        let t0 = self.time_ns() as f64 * 1e-9;
        let tick_s = self.tick_ns as f64 * 1e-9;
        let h = tick_s / self.substeps as f64;
        for k in 0..self.substeps {
            let t = t0 + k as f64 * h;
            let gm = self
                .vehicle
                .geometry(&self.track, self.position_at(t + h / 2.0));
            let g1 = self.vehicle.geometry(&self.track, self.position_at(t + h));
            let v = &self.vehicle;
            let (lm, l1) = (v.track_loads(&gm), v.track_loads(&g1));
            // The stage's start is the geometry now, kept from the last one's
            // end.
            let k1 = v.derivatives_on(&self.x, &self.loads, torque_n_m);
            let k2 = v.derivatives_on(&(self.x + k1 * (h / 2.0)), &lm, torque_n_m);
            let k3 = v.derivatives_on(&(self.x + k2 * (h / 2.0)), &lm, torque_n_m);
            let k4 = v.derivatives_on(&(self.x + k3 * h), &l1, torque_n_m);
            self.x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
            self.geometry = g1;
            self.loads = l1;
        }
        self.ticks += 1;
    }

    /// Contact state of every wheelset now.
    pub fn contacts(&self) -> [WheelsetContact; WHEELSETS] {
        std::array::from_fn(|i| {
            let k = wheelset_body(i);
            self.vehicle.wheelset_contact(
                i,
                &self.x,
                &self.geometry.points[k],
                self.geometry.cant_sin_cos[k],
            )
        })
    }

    /// The truth sample of the current state, stamped `stamp_ns`.
    pub fn truth(&self, seq: u64, stamp_ns: u64) -> PlantTruth {
        let x = &self.x;
        let v = self.vehicle.speed_mps;
        let g = &self.geometry;
        let wheelsets: [WheelsetTruth; WHEELSETS] = std::array::from_fn(|i| {
            let p = &g.points[wheelset_body(i)];
            let (lateral_m, yaw_rad, lateral_rate_mps, yaw_rate_radps) =
                self.vehicle.in_rails(i, x, p);
            WheelsetTruth {
                lateral_m,
                yaw_rad,
                lateral_rate_mps,
                yaw_rate_radps,
                yaw_rel_bogie_rad: self.vehicle.yaw_rel_bogie(i, x, g),
                curvature_1pm: p.curvature_1pm,
                cant_rad: (p.cant_m / self.vehicle.cant_base_m).asin() + p.rail.cross_level_rad,
            }
        });
        let bogies: [BogieTruth; BOGIES] = std::array::from_fn(|j| {
            let k = bogie_dof(j);
            let p = &g.points[bogie_body(j)];
            BogieTruth {
                lateral_m: x[k],
                yaw_rad: x[k + 1],
                // Counter-clockwise positive: a right-hand curve turns the
                // frame clockwise at V κ.
                inertial_yaw_rate_radps: x[NQ + k + 1] - v * p.curvature_1pm,
            }
        });
        PlantTruth {
            header: Header {
                seq,
                stamp_ns,
                origin_ns: stamp_ns,
            },
            wheelsets,
            bogies,
            speed_mps: v,
            position_m: self.position_m(),
            sim_time_ns: self.time_ns(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::wheelset_dof;
    use crate::params::{ContactParams, Variant, VehicleParams};
    use crate::track::{baseline_segments, SegmentSpec};

    fn plant_on(variant: Variant, segments: &[SegmentSpec], x0: State, substeps: u32) -> Plant {
        let v = Vehicle::new(
            &VehicleParams::default(),
            &ContactParams::default(),
            variant,
            75.0 / 3.6,
        );
        let track = Track::new(segments).unwrap();
        Plant::new(v, track, 0.0, x0, 1_000_000, substeps)
    }

    fn plant(variant: Variant, substeps: u32) -> Plant {
        plant_on(variant, &baseline_segments(), State::zeros(), substeps)
    }

    /// Largest difference in the 14 positions between two runs over `ticks`.
    fn max_error(mut a: Plant, mut b: Plant, ticks: u64) -> f64 {
        let mut err: f64 = 0.0;
        for _ in 0..ticks {
            a.step(&[0.0; 4]);
            b.step(&[0.0; 4]);
            for k in 0..NQ {
                err = err.max((a.state()[k] - b.state()[k]).abs());
            }
        }
        err
    }

    #[test]
    fn integrator_error_against_a_forty_times_finer_step_is_tiny() {
        // The default step (1 ms, one RK4 step per tick) against 0.025 ms
        // (40 steps per tick), through the entry
        // transition into the curve: 12 s for the active variant, and 20 s
        // with flange contact for the conventional one. The kinks of the
        // track (curvature slope jumping at segment ends) and the flange
        // spring's corner limit the order there, not the size: the error
        // stays below a tenth of a micrometre.
        for (variant, ticks) in [(Variant::Active, 12_000), (Variant::Conventional, 20_000)] {
            let err = max_error(plant(variant, 1), plant(variant, 40), ticks);
            assert!(err < 1e-7, "{variant:?}: max position error {err} m");
        }
    }

    #[test]
    fn integrator_converges_at_fourth_order_on_smooth_motion() {
        // A disturbed wheelset settling on straight track: smooth forcing,
        // so halving the step cuts the error by about 2^4 = 16.
        let straight = [SegmentSpec::Straight { length_m: 1000.0 }];
        let mut x0 = State::zeros();
        x0[wheelset_dof(0)] = 3e-3;
        let run = |n| plant_on(Variant::Active, &straight, x0, n);
        let e1 = max_error(run(1), run(32), 2_000);
        let e2 = max_error(run(2), run(32), 2_000);
        let order = (e1 / e2).log2();
        assert!(
            order > 3.5 && order < 4.5,
            "observed order {order} ({e1} vs {e2})"
        );
    }

    #[test]
    fn truth_reports_the_state_and_the_track() {
        let mut p = plant(Variant::Conventional, 2);
        for _ in 0..20_000 {
            p.step(&[0.0; 4]);
        }
        let t = p.truth(7, 123);
        assert_eq!(t.header.seq, 7);
        assert_eq!(t.sim_time_ns, 20_000_000_000);
        assert!((t.position_m - 75.0 / 3.6 * 20.0).abs() < 1e-9);
        assert_eq!(t.wheelsets[0].lateral_m, p.state()[wheelset_dof(0)]);
        assert!((t.wheelsets[0].curvature_1pm - 1.0 / 300.0).abs() < 1e-15);
        // In steady curving the bogie turns with the track: ω ≈ -V/R.
        let w = t.bogies[0].inertial_yaw_rate_radps;
        assert!((w + 75.0 / 3.6 / 300.0).abs() < 1e-3, "{w}");
    }
}
