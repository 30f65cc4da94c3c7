//! Time integration of the vehicle model along a track.
//!
//! A fixed-step explicit Runge-Kutta method ([`Integrator`]: Heun's by
//! default, the classical fourth-order one on request): a tick (1 ms) split
//! into `substeps`. The vehicle runs at constant speed, so the track position
//! of every body is known in advance and the geometry is evaluated once per
//! stage time, not once per derivative. Inputs (yaw torques) are held over
//! the tick, as a zero-order hold from the actuators would hold them.

use crate::model::{bogie_body, bogie_dof, wheelset_body};
use crate::model::{Geometry, State, TrackLoads, Vehicle, WheelsetContact, NQ};
use crate::track::Track;
use num_complex::Complex64;
use rt_core::msg::{BogieTruth, Header, PlantTruth, WheelsetTruth, BOGIES, WHEELSETS};

/// The fixed-step method of a tick's substeps. Where a stiff spring acts
/// on a wheelset's yaw (an end stop, a locked mechanism) or is near, the
/// plant steps with RK4 whichever is chosen (see [`Plant::step`]).
///
/// At the default step (1 ms) both follow a 40 times finer RK4 step on the
/// baseline run to a fraction of a micrometre: the track's kinks (the
/// curvature's slope jumping at segment ends) and the flange spring's
/// corner limit the error there, not the method's order, so Heun's method,
/// at half the derivatives and geometries per step, is the default.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Integrator {
    /// Heun's method (the explicit trapezoidal rule), second order: two
    /// derivatives per step, on the geometry at its start (kept from the
    /// step before) and at its end.
    #[default]
    Heun,
    /// The classical fourth-order Runge-Kutta method: four derivatives per
    /// step, on the geometries at its start, middle and end.
    Rk4,
}

impl Integrator {
    /// Both methods.
    pub const ALL: [Integrator; 2] = [Integrator::Heun, Integrator::Rk4];

    /// The name in the configuration (`run.integrator`).
    pub fn name(self) -> &'static str {
        match self {
            Integrator::Heun => "heun",
            Integrator::Rk4 => "rk4",
        }
    }

    /// The method's amplification factor |R(z)|: a mode e^(λt) becomes
    /// R(λh)^n after n steps of h. Heun's R(z) = 1 + z + z²/2, RK4's
    /// 1 + z + z²/2 + z³/6 + z⁴/24.
    pub fn amplification(self, z: Complex64) -> f64 {
        match self {
            Integrator::Heun => (1.0 + z * (1.0 + z * 0.5)).norm(),
            Integrator::Rk4 => (1.0 + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z / 24.0)))).norm(),
        }
    }
}

/// The vehicle running along a track, integrated in fixed steps.
#[derive(Debug, Clone)]
pub struct Plant {
    vehicle: Vehicle,
    track: Track,
    x: State,
    start_position_m: f64,
    tick_ns: u64,
    substeps: u32,
    integrator: Integrator,
    ticks: u64,
    geometry: Geometry,
    /// The geometry's share of the derivative, kept with it.
    loads: TrackLoads,
}

impl Plant {
    /// A plant with the car body centre at `start_position_m` at time zero,
    /// in state `x0`, advancing `tick_ns` per [`Plant::step`] in `substeps`
    /// steps of `integrator`.
    pub fn new(
        vehicle: Vehicle,
        track: Track,
        start_position_m: f64,
        x0: State,
        tick_ns: u64,
        substeps: u32,
        integrator: Integrator,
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
            integrator,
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
        // A stiff spring on a wheelset's yaw (an end stop, a jam's lock)
        // may act with nothing to damp it where the creep saturates, and
        // Heun's method lets an undamped mode grow however short its step:
        // such ticks take RK4, which the config check sizes the step for.
        let method = if self.vehicle.stiff_yaw_spring_near(&self.x, &self.geometry) {
            Integrator::Rk4
        } else {
            self.integrator
        };
        for k in 0..self.substeps {
            let t = t0 + k as f64 * h;
            let v = &self.vehicle;
            let g1 = v.geometry(&self.track, self.position_at(t + h));
            let l1 = v.track_loads(&g1);
            // The step's start is the geometry now, kept from the last one's
            // end.
            let k1 = v.derivatives_on(&self.x, &self.loads, torque_n_m);
            match method {
                Integrator::Heun => {
                    let k2 = v.derivatives_on(&(self.x + k1 * h), &l1, torque_n_m);
                    self.x += (k1 + k2) * (h / 2.0);
                }
                Integrator::Rk4 => {
                    let gm = v.geometry(&self.track, self.position_at(t + h / 2.0));
                    let lm = v.track_loads(&gm);
                    let k2 = v.derivatives_on(&(self.x + k1 * (h / 2.0)), &lm, torque_n_m);
                    let k3 = v.derivatives_on(&(self.x + k2 * (h / 2.0)), &lm, torque_n_m);
                    let k4 = v.derivatives_on(&(self.x + k3 * h), &l1, torque_n_m);
                    self.x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
                }
            }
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

    fn plant_on(
        variant: Variant,
        segments: &[SegmentSpec],
        x0: State,
        substeps: u32,
        integrator: Integrator,
    ) -> Plant {
        let v = Vehicle::new(
            &VehicleParams::default(),
            &ContactParams::default(),
            variant,
            75.0 / 3.6,
        );
        let track = Track::new(segments).unwrap();
        Plant::new(v, track, 0.0, x0, 1_000_000, substeps, integrator)
    }

    fn plant(variant: Variant, substeps: u32, integrator: Integrator) -> Plant {
        plant_on(
            variant,
            &baseline_segments(),
            State::zeros(),
            substeps,
            integrator,
        )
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
    fn both_integrators_stay_within_a_micrometre_of_a_forty_times_finer_rk4_step() {
        // The default step (1 ms, one step per tick) against RK4 at 0.025 ms
        // (40 steps per tick), through the entry transition into the
        // curve: 12 s for the active variant, and 20 s with flange contact
        // for the conventional one. The kinks of the track (curvature
        // slope jumping at segment ends) and the flange spring's corner
        // limit the order there, not the method: RK4 stays below a tenth of
        // a micrometre, Heun's method below a third of one.
        for (integrator, bound) in [(Integrator::Rk4, 1e-7), (Integrator::Heun, 3e-7)] {
            for (variant, ticks) in [(Variant::Active, 12_000), (Variant::Conventional, 20_000)] {
                let fine = plant(variant, 40, Integrator::Rk4);
                let err = max_error(plant(variant, 1, integrator), fine, ticks);
                assert!(
                    err < bound,
                    "{integrator:?}, {variant:?}: max position error {err} m"
                );
            }
        }
    }

    #[test]
    fn each_integrator_converges_at_its_order_on_smooth_motion() {
        // A disturbed wheelset settling on straight track: smooth forcing,
        // so halving the step cuts the error by about 2^p, p the order.
        let straight = [SegmentSpec::Straight { length_m: 1000.0 }];
        let mut x0 = State::zeros();
        x0[wheelset_dof(0)] = 3e-3;
        for (integrator, expected) in [(Integrator::Heun, 2.0), (Integrator::Rk4, 4.0)] {
            let run = |n| plant_on(Variant::Active, &straight, x0, n, integrator);
            let e1 = max_error(run(1), run(32), 2_000);
            let e2 = max_error(run(2), run(32), 2_000);
            let order = (e1 / e2).log2();
            assert!(
                (order - expected).abs() < 0.5,
                "{integrator:?}: observed order {order} ({e1} vs {e2})"
            );
        }
    }

    #[test]
    fn the_amplification_factors_are_the_methods_stability_polynomials() {
        // On the real axis Heun's method is stable to |z| = 2, RK4 to 2.785;
        // on the imaginary axis RK4 to 2√2, while Heun's grows everywhere
        // (|R(iy)|² = 1 + y⁴/4).
        let re = |x: f64| Complex64::new(x, 0.0);
        assert!((Integrator::Heun.amplification(re(-2.0)) - 1.0).abs() < 1e-12);
        assert!(Integrator::Rk4.amplification(re(-2.78)) < 1.0);
        assert!(Integrator::Rk4.amplification(re(-2.79)) > 1.0);
        let y = 0.5;
        let heun = Integrator::Heun.amplification(Complex64::new(0.0, y));
        assert!((heun * heun - (1.0 + y.powi(4) / 4.0)).abs() < 1e-12);
        assert!(Integrator::Rk4.amplification(Complex64::new(0.0, 2.8)) < 1.0);
        assert!(Integrator::Rk4.amplification(Complex64::new(0.0, 2.9)) > 1.0);
    }

    #[test]
    fn a_locked_mechanism_is_stepped_with_rk4_whatever_the_integrator() {
        // Jammed at the wheelsets' yaw now, with a torque on the mechanism:
        // the lock's 1e9 N m/rad (ωh = 1.0 at 1 ms) grows in Heun's steps
        // once the creep saturates, so the plant takes RK4's there, and the
        // two runs are one.
        let run = |integrator| {
            let mut p = plant(Variant::Active, 1, integrator);
            for _ in 0..25_000 {
                p.step(&[0.0; 4]);
            }
            let g = *p.geometry();
            let x = *p.state();
            for i in 0..WHEELSETS {
                let at = p.vehicle().yaw_rel_bogie(i, &x, &g);
                p.vehicle_mut().jammed[i] = Some((at, 1e9));
            }
            let mut states = Vec::new();
            for _ in 0..2_000 {
                p.step(&[5e3; 4]);
                states.push(*p.state());
            }
            states
        };
        let (heun, rk4) = (run(Integrator::Heun), run(Integrator::Rk4));
        assert!(heun
            .last()
            .unwrap()
            .iter()
            .all(|v| v.is_finite() && v.abs() < 1.0));
        // Before the jam the two differ (by far less than a micrometre).
        assert_ne!(heun[0], rk4[0]);
        // After it the steps are the same, so the difference does not grow.
        let gap = |k: usize| (heun[k] - rk4[k]).amax();
        assert!(
            gap(1_999) <= 2.0 * gap(0) + 1e-12,
            "{} vs {}",
            gap(1_999),
            gap(0)
        );
    }

    #[test]
    fn truth_reports_the_state_and_the_track() {
        let mut p = plant(Variant::Conventional, 2, Integrator::default());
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
