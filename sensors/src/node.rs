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
    truth_timeout_ns: u64,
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
            truth_timeout_ns: u64::MAX,
            send_failures: 0,
        }
    }

    /// Stops measuring when the newest truth is older than `timeout_ns`:
    /// the simulated lasers look at a simulated world, and a plant that
    /// stopped publishing is no world (the supervisor then sees the frames
    /// go stale). In simulation mode truth arrives every tick.
    pub fn with_truth_timeout(mut self, timeout_ns: u64) -> Self {
        self.truth_timeout_ns = timeout_ns;
        self
    }

    /// Where the frames go.
    pub fn publisher(&self) -> &P {
        &self.frame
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
        if let Some(t) = self
            .last_truth
            .filter(|t| now_ns.saturating_sub(t.header.stamp_ns) <= self.truth_timeout_ns)
        {
            let f = self.sensors.measure(&t, now_ns);
            if self.frame.send(&f).is_err() {
                self.send_failures += 1;
            }
        }
    }
}
