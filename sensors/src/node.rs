//! The sensors as a node: frames from a [`Backend`] out on `sensors/frame`.
//!
//! The node is the same whatever the backend (simulated from plant truth,
//! a UDP I/O link, a recording), so a run over the I/O link executes the
//! node code a simulation runs.

use crate::backend::Backend;
use rt_core::msg::SensorFrame;
use rt_core::node::Node;
use rt_core::port::Publisher;

/// Publishes every frame its backend acquired, in order.
pub struct SensorsNode<B, P> {
    backend: B,
    frame: P,
    send_failures: u64,
}

impl<B: Backend, P: Publisher<SensorFrame>> SensorsNode<B, P> {
    /// A node taking frames from `backend` and publishing them on `frame`.
    pub fn new(backend: B, frame: P) -> Self {
        Self {
            backend,
            frame,
            send_failures: 0,
        }
    }

    /// The backend (its counters, what it played).
    pub fn backend(&self) -> &B {
        &self.backend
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

impl<B: Backend, P: Publisher<SensorFrame>> Node for SensorsNode<B, P> {
    fn name(&self) -> &'static str {
        "sensors"
    }

    /// A step with nothing acquired publishes nothing: the supervisor sees
    /// the silence.
    fn step(&mut self, now_ns: u64) {
        let (frame, failures) = (&mut self.frame, &mut self.send_failures);
        self.backend.acquire(now_ns, &mut |f| {
            if frame.send(f).is_err() {
                *failures += 1;
            }
        });
    }
}
