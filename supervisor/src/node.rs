//! The supervisor as a node: `sensors/frame` in, `supervisor/permit` out.

use crate::state::{Inputs, Supervisor};
use rt_core::msg::{ActuatorState, ControlCommand, Permit, SensorFrame};
use rt_core::node::Node;
use rt_core::port::{Publisher, Subscriber};

/// Runs the supervisor every tick.
pub struct SupervisorNode<S, A, C, P> {
    supervisor: Supervisor,
    frames: S,
    actuators: A,
    commands: C,
    permit: P,
    send_failures: u64,
}

impl<S, A, C, P> SupervisorNode<S, A, C, P>
where
    S: Subscriber<SensorFrame>,
    A: Subscriber<ActuatorState>,
    C: Subscriber<ControlCommand>,
    P: Publisher<Permit>,
{
    /// A node watching `frames`, the actuators' states and the controller's
    /// commands, and publishing on `permit`.
    pub fn new(supervisor: Supervisor, frames: S, actuators: A, commands: C, permit: P) -> Self {
        Self {
            supervisor,
            frames,
            actuators,
            commands,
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

impl<S, A, C, P> Node for SupervisorNode<S, A, C, P>
where
    S: Subscriber<SensorFrame>,
    A: Subscriber<ActuatorState>,
    C: Subscriber<ControlCommand>,
    P: Publisher<Permit>,
{
    fn name(&self) -> &'static str {
        "supervisor"
    }

    fn step(&mut self, now_ns: u64) {
        let inputs = Inputs {
            frame: self.frames.latest(),
            actuators: self.actuators.latest(),
            command: self.commands.latest(),
        };
        let permit = self.supervisor.step(now_ns, &inputs);
        if self.permit.send(&permit).is_err() {
            self.send_failures += 1;
        }
    }
}
