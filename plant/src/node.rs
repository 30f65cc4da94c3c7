//! The plant as a node: reads the actuators' forces, publishes
//! `plant/truth`, integrates one tick.

use crate::sim::Plant;
use linkage::Linkage;
use rt_core::msg::{ActuatorState, PlantTruth, WHEELSETS};
use rt_core::node::Node;
use rt_core::port::{Publisher, Subscriber};

/// Steps the vehicle model once per tick and publishes its truth. With a
/// linkage and an actuator topic it is the active bogie: each actuator's
/// force becomes a wheelset yaw torque through the exact statics of the
/// linkage at the wheelset's present steering angle. (The mechanism's end
/// stops are part of the equations of motion: see
/// [`crate::model::Vehicle::with_steering_stops`].)
pub struct PlantNode<P, A> {
    plant: Plant,
    truth: P,
    actuation: Option<(Linkage, A)>,
    forces_n: [f64; WHEELSETS],
    torque_n_m: [f64; WHEELSETS],
    seq: u64,
    send_failures: u64,
    actuator_timeout_ns: u64,
    last_actuation_ns: u64,
    /// With same-tick actuation, the instant the truth of this tick was
    /// published at, until [`PlantNode::finish_tick`] integrates.
    same_tick: Option<u64>,
    same_tick_actuation: bool,
}

impl<P: Publisher<PlantTruth>, A: Subscriber<ActuatorState>> PlantNode<P, A> {
    /// A plant node publishing on `truth`; `actuation` is the linkage and
    /// the actuator topic of the active bogie, `None` for the passive one.
    pub fn new(plant: Plant, truth: P, actuation: Option<(Linkage, A)>) -> Self {
        Self {
            plant,
            truth,
            actuation,
            forces_n: [0.0; WHEELSETS],
            torque_n_m: [0.0; WHEELSETS],
            seq: 0,
            send_failures: 0,
            actuator_timeout_ns: u64::MAX,
            last_actuation_ns: 0,
            same_tick: None,
            same_tick_actuation: false,
        }
    }

    /// The idealised loop of the paper's simulation: the step only
    /// publishes the truth, and [`PlantNode::finish_tick`], called once the
    /// other nodes have run in the same tick, integrates with the forces
    /// they computed from it. No sample of delay: for reproducing the
    /// paper, not for a vehicle (simulation mode only).
    pub fn with_same_tick_actuation(mut self) -> Self {
        self.same_tick_actuation = true;
        self
    }

    /// With same-tick actuation: reads the forces the actuators applied
    /// this tick and integrates to the next one. Does nothing otherwise.
    pub fn finish_tick(&mut self) {
        if let Some(now_ns) = self.same_tick.take() {
            self.actuate_and_integrate(now_ns);
        }
    }

    /// Reads the newest actuator forces (or drops them after the timeout),
    /// turns them into yaw torques at the present steering angles, and
    /// integrates one tick.
    fn actuate_and_integrate(&mut self, now_ns: u64) {
        if let Some((linkage, actuators)) = &mut self.actuation {
            if let Some(a) = actuators.latest() {
                self.forces_n = a.force_n;
                self.last_actuation_ns = now_ns;
            } else if now_ns.saturating_sub(self.last_actuation_ns) > self.actuator_timeout_ns {
                self.forces_n = [0.0; WHEELSETS];
            }
            for w in 0..WHEELSETS {
                let psi = self.plant.vehicle().yaw_rel_bogie(
                    w,
                    self.plant.state(),
                    self.plant.geometry(),
                );
                self.torque_n_m[w] = linkage.yaw_torque(self.forces_n[w], psi);
            }
        }
        self.plant.step(&self.torque_n_m);
    }

    /// Actuator forces that have not been heard of for `timeout_ns` fall to
    /// zero: a dead actuator driver leaves its power stage de-energised and
    /// the mechanism free. In simulation mode the state arrives every tick,
    /// so the default (never) changes nothing.
    pub fn with_actuator_timeout(mut self, timeout_ns: u64) -> Self {
        self.actuator_timeout_ns = timeout_ns;
        self
    }

    /// Publishes the present state without advancing the simulation: the
    /// vehicle held at its start point while the other nodes come up.
    pub fn hold(&mut self, now_ns: u64) {
        self.seq += 1;
        let truth = self.plant.truth(self.seq, now_ns);
        if self.truth.send(&truth).is_err() {
            self.send_failures += 1;
        }
        if let Some((_, actuators)) = &mut self.actuation {
            // Drain, so the first step after the hold uses fresh forces.
            if actuators.latest().is_some() {
                self.last_actuation_ns = now_ns;
            }
        }
    }

    /// The model inside.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The plant, to change (fault injection).
    pub fn plant_mut(&mut self) -> &mut Plant {
        &mut self.plant
    }

    /// The actuator forces applied over the last tick.
    pub fn forces_n(&self) -> [f64; WHEELSETS] {
        self.forces_n
    }

    /// The yaw torques applied over the last tick.
    pub fn torque_n_m(&self) -> [f64; WHEELSETS] {
        self.torque_n_m
    }

    /// Samples that could not be published.
    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }
}

impl<P: Publisher<PlantTruth>, A: Subscriber<ActuatorState>> Node for PlantNode<P, A> {
    fn name(&self) -> &'static str {
        "plant"
    }

    /// Publishes the state at `now_ns`, then integrates to the next tick
    /// with the actuator forces last received held constant: the truth a
    /// sensor samples at a tick is the state at that tick.
    fn step(&mut self, now_ns: u64) {
        self.seq += 1;
        let truth = self.plant.truth(self.seq, now_ns);
        if self.truth.send(&truth).is_err() {
            self.send_failures += 1;
        }
        if self.same_tick_actuation {
            self.same_tick = Some(now_ns);
        } else {
            self.actuate_and_integrate(now_ns);
        }
    }
}
