//! The supervisor as a node: `sensors/frame` in, `supervisor/permit` out.

use crate::state::{Inputs, Supervisor};
use rt_core::msg::{Permit, SensorFrame};
use rt_core::node::Node;
use rt_core::port::{Publisher, Subscriber};

/// Runs the supervisor every tick.
pub struct SupervisorNode<S, P> {
    supervisor: Supervisor,
    frames: S,
    permit: P,
    send_failures: u64,
}

impl<S: Subscriber<SensorFrame>, P: Publisher<Permit>> SupervisorNode<S, P> {
    /// A node watching `frames` and publishing on `permit`.
    pub fn new(supervisor: Supervisor, frames: S, permit: P) -> Self {
        Self {
            supervisor,
            frames,
            permit,
            send_failures: 0,
        }
    }

    /// The state machine inside.
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// Permits that could not be published.
    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }
}

impl<S: Subscriber<SensorFrame>, P: Publisher<Permit>> Node for SupervisorNode<S, P> {
    fn name(&self) -> &'static str {
        "supervisor"
    }

    fn step(&mut self, now_ns: u64) {
        let inputs = Inputs {
            frame: self.frames.latest(),
        };
        let permit = self.supervisor.step(now_ns, &inputs);
        if self.permit.send(&permit).is_err() {
            self.send_failures += 1;
        }
    }
}
