//! The plant as a node: integrates one tick and publishes `plant/truth`.

use crate::sim::Plant;
use rt_core::msg::{PlantTruth, WHEELSETS};
use rt_core::node::Node;
use rt_core::port::Publisher;

/// Steps the vehicle model once per tick and publishes its truth.
pub struct PlantNode<P> {
    plant: Plant,
    truth: P,
    torque_n_m: [f64; WHEELSETS],
    seq: u64,
    send_failures: u64,
}

impl<P: Publisher<PlantTruth>> PlantNode<P> {
    /// A plant node publishing on `truth`.
    pub fn new(plant: Plant, truth: P) -> Self {
        Self {
            plant,
            truth,
            torque_n_m: [0.0; WHEELSETS],
            seq: 0,
            send_failures: 0,
        }
    }

    /// The model inside.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// Sets the yaw torques held over the following ticks.
    pub fn set_torque(&mut self, torque_n_m: [f64; WHEELSETS]) {
        self.torque_n_m = torque_n_m;
    }

    /// Samples that could not be published.
    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }
}

impl<P: Publisher<PlantTruth>> Node for PlantNode<P> {
    fn name(&self) -> &'static str {
        "plant"
    }

    /// Publishes the state at `now_ns`, then integrates to the next tick:
    /// the truth a sensor samples at a tick is the state at that tick.
    fn step(&mut self, now_ns: u64) {
        self.seq += 1;
        let truth = self.plant.truth(self.seq, now_ns);
        if self.truth.send(&truth).is_err() {
            self.send_failures += 1;
        }
        self.plant.step(&self.torque_n_m);
    }
}
