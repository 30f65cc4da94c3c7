//! Where a sensors node's frames come from, and the simulated backend.

use crate::sim::SimSensors;
use rt_core::msg::{PlantTruth, SensorFrame};
use rt_core::port::Subscriber;

/// A source of sensor frames, stepped by [`crate::SensorsNode`].
///
/// Contract: `acquire` returns promptly, allocates nothing and makes no
/// system call besides its own I/O (a non-blocking socket read).
pub trait Backend {
    /// Hands `emit` every frame acquired up to `now_ns`, oldest first
    /// (none, when nothing was acquired).
    fn acquire(&mut self, now_ns: u64, emit: &mut dyn FnMut(&SensorFrame));

    /// The I/O link's counters, for a backend behind one.
    fn link_counters(&self) -> Option<iolink::Counters> {
        None
    }
}

/// The simulated sensors looking at `plant/truth`: one frame per step,
/// measured from the newest truth.
pub struct SimBackend<S> {
    sensors: SimSensors,
    truth: S,
    last_truth: Option<PlantTruth>,
    truth_timeout_ns: u64,
}

impl<S: Subscriber<PlantTruth>> SimBackend<S> {
    /// `sensors` reading `truth`.
    pub fn new(sensors: SimSensors, truth: S) -> Self {
        Self {
            sensors,
            truth,
            last_truth: None,
            truth_timeout_ns: u64::MAX,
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
}

impl<S: Subscriber<PlantTruth>> Backend for SimBackend<S> {
    /// Without any truth yet there is nothing to measure.
    fn acquire(&mut self, now_ns: u64, emit: &mut dyn FnMut(&SensorFrame)) {
        if let Some(t) = self.truth.latest() {
            self.last_truth = Some(t);
        }
        if let Some(t) = self
            .last_truth
            .filter(|t| now_ns.saturating_sub(t.header.stamp_ns) <= self.truth_timeout_ns)
        {
            emit(&self.sensors.measure(&t, now_ns));
        }
    }
}
