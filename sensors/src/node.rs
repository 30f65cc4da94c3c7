//! The sensors as a node: `plant/truth` in, `sensors/frame` out.

use crate::sim::SimSensors;
use rt_core::msg::{PlantTruth, SensorFrame};
use rt_core::node::Node;
use rt_core::port::{Publisher, Subscriber};

/// Samples the plant's truth every tick and publishes a frame.
pub struct SensorsNode<S, P> {
    sensors: SimSensors,
    truth: S,
    frame: P,
    last_truth: Option<PlantTruth>,
    send_failures: u64,
}

impl<S: Subscriber<PlantTruth>, P: Publisher<SensorFrame>> SensorsNode<S, P> {
    /// A node reading `truth` and publishing on `frame`.
    pub fn new(sensors: SimSensors, truth: S, frame: P) -> Self {
        Self {
            sensors,
            truth,
            frame,
            last_truth: None,
            send_failures: 0,
        }
    }

    /// Frames that could not be published.
    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }
}

impl<S: Subscriber<PlantTruth>, P: Publisher<SensorFrame>> Node for SensorsNode<S, P> {
    fn name(&self) -> &'static str {
        "sensors"
    }

    /// Without any truth yet there is nothing to measure, and nothing is
    /// published: the supervisor sees the silence.
    fn step(&mut self, now_ns: u64) {
        if let Some(t) = self.truth.latest() {
            self.last_truth = Some(t);
        }
        if let Some(t) = self.last_truth {
            let f = self.sensors.measure(&t, now_ns);
            if self.frame.send(&f).is_err() {
                self.send_failures += 1;
            }
        }
    }
}
