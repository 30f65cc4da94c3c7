//! The supervisor as a node: `sensors/frame` in, `supervisor/permit` out.

use crate::state::{Inputs, Supervisor};
use rt_core::msg::{ActuatorState, ControlCommand, Permit, SensorFrame, WHEELSETS};
use rt_core::node::Node;
use rt_core::port::{Publisher, Subscriber};

/// A second source of the forces the controller's commands should carry
/// (a command monitor): it is shown every sample the supervisor receives
/// and every permit it sends, and asked about each command. The supervisor
/// only compares its answer with the command, as it compares any two
/// samples; what computes it lives outside this crate.
///
/// Contract: every call returns promptly, allocates nothing and makes no
/// system call.
pub trait CommandReference {
    /// A frame the supervisor received.
    fn frame(&mut self, f: &SensorFrame);
    /// An actuator state the supervisor received.
    fn state(&mut self, a: &ActuatorState);
    /// A permit the supervisor sent.
    fn permit(&mut self, p: &Permit);
    /// The forces command `c` should carry (`None`: it cannot tell).
    fn expected(&mut self, c: &ControlCommand) -> Option<[f64; WHEELSETS]>;
    /// The forces healthy drives would apply in state `a`, from the
    /// commands they applied (`None`: it cannot tell). Asked for the newest
    /// state of a step, after that step's states and commands.
    fn expected_force(&mut self, a: &ActuatorState) -> Option<[f64; WHEELSETS]>;
    /// Commands it could not tell about (their inputs were gone).
    fn unchecked(&self) -> u64;
}

/// Runs the supervisor every tick.
pub struct SupervisorNode<S, A, C, P> {
    supervisor: Supervisor,
    frames: S,
    actuators: A,
    commands: C,
    permit: P,
    ended: u8,
    withdraw: bool,
    send_failures: u64,
    reference: Option<Box<dyn CommandReference>>,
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
            ended: 0,
            withdraw: false,
            send_failures: 0,
            reference: None,
        }
    }

    /// The same node comparing every command with `reference`'s forces
    /// (the `command-disagreement` check).
    pub fn with_command_reference(mut self, reference: Box<dyn CommandReference>) -> Self {
        self.reference = Some(reference);
        self
    }

    /// What the launcher reports (process mode): the nodes that have
    /// ended, and whether the orderly stop has begun.
    pub fn set_launch_state(&mut self, ended: u8, withdraw: bool) {
        self.ended = ended;
        self.withdraw = withdraw;
    }

    /// Publishes a passive permit without running the checks: the process
    /// set is still coming up (a starting node makes the others' ports
    /// pause while iceoryx2 connects them), so silence means nothing yet.
    /// The checks, and the healthy interval before arming, start with the
    /// first [`Node::step`].
    pub fn idle(&mut self, now_ns: u64) {
        // Take what arrived, so the ports are connected and the first real
        // step sees only fresh samples; the checks ignore it, but the
        // command monitor steps on it, to stay in step with the controller
        // from its first command.
        let reference = &mut self.reference;
        let newest = self.frames.drain(&mut |f| {
            if let Some(r) = reference.as_mut() {
                r.frame(&f);
            }
        });
        let newest_state = self.actuators.drain(&mut |a| {
            if let Some(r) = reference.as_mut() {
                r.state(&a);
            }
        });
        if let Some(r) = reference.as_mut() {
            if let Some(f) = &newest {
                r.frame(f);
            }
            if let Some(a) = &newest_state {
                r.state(a);
            }
        }
        let newest_command = self.commands.drain(&mut |c| {
            if let Some(r) = reference.as_mut() {
                let _ = r.expected(&c);
            }
        });
        if let (Some(r), Some(c)) = (reference.as_mut(), &newest_command) {
            let _ = r.expected(c);
        }
        let p = Permit {
            header: rt_core::msg::Header {
                seq: 0,
                stamp_ns: now_ns,
                origin_ns: 0,
            },
            mode: rt_core::msg::Mode::Passive as u8,
            ..Permit::default()
        };
        if let Some(r) = self.reference.as_mut() {
            r.permit(&p);
        }
        if self.permit.send(&p).is_err() {
            self.send_failures += 1;
        }
    }

    /// An explicit reset of latched faults (see [`Supervisor::reset`]).
    pub fn reset(&mut self) {
        self.supervisor.reset();
    }

    /// The state machine inside.
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// Permits that could not be published.
    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }

    /// Commands the command monitor could not recompute (`None`: no
    /// monitor).
    pub fn commands_unchecked(&self) -> Option<u64> {
        self.reference.as_ref().map(|r| r.unchecked())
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
        // Every frame is checked, not only the newest: after a stall of the
        // supervisor the buffer holds several, and a bad one among them
        // must not go unseen.
        // The monitor sees every frame and state, and every command is
        // compared, for the same reason: states first (a command names the
        // state it used, which may have come in the same step), then the
        // commands, then the drives' model (a state applied a command of
        // the same step or before).
        let supervisor = &mut self.supervisor;
        let reference = &mut self.reference;
        let frame = self.frames.drain(&mut |f| {
            if let Some(r) = reference.as_mut() {
                r.frame(&f);
            }
            supervisor.observe_frame(now_ns, &f);
        });
        if let (Some(r), Some(f)) = (reference.as_mut(), &frame) {
            r.frame(f);
        }
        let actuators = self.actuators.drain(&mut |a| {
            if let Some(r) = reference.as_mut() {
                r.state(&a);
            }
        });
        if let (Some(r), Some(a)) = (reference.as_mut(), &actuators) {
            r.state(a);
        }
        let command = self.commands.drain(&mut |c| {
            let expected = reference.as_mut().and_then(|r| r.expected(&c));
            supervisor.observe_command(now_ns, &c, expected);
        });
        let expected_force_n = match (reference.as_mut(), &command) {
            (Some(r), Some(c)) => r.expected(c),
            _ => None,
        };
        // The drives' model last: each state applied a command of the same
        // step or before.
        let expected_state_force_n = match (reference.as_mut(), &actuators) {
            (Some(r), Some(a)) => r.expected_force(a),
            _ => None,
        };
        let inputs = Inputs {
            frame,
            actuators,
            command,
            expected_force_n,
            expected_state_force_n,
            ended: self.ended,
            withdraw: self.withdraw,
        };
        let permit = self.supervisor.step(now_ns, &inputs);
        if let Some(r) = self.reference.as_mut() {
            r.permit(&permit);
        }
        if self.permit.send(&permit).is_err() {
            self.send_failures += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rt_core::msg::{validity, Header};
    use rt_core::port::local_topic;

    /// Hands out a batch of frames at once, as an IPC buffer does after a
    /// stall of the reader.
    struct Batch(Vec<SensorFrame>);

    impl Subscriber<SensorFrame> for Batch {
        fn latest(&mut self) -> Option<SensorFrame> {
            self.drain(&mut |_| {})
        }
        fn drain(&mut self, older: &mut dyn FnMut(SensorFrame)) -> Option<SensorFrame> {
            let newest = self.0.pop();
            for f in self.0.drain(..) {
                older(f);
            }
            newest
        }
    }

    #[test]
    fn a_bad_frame_among_several_received_at_once_is_not_missed() {
        let frame = |seq: u64, y: f64| SensorFrame {
            header: Header {
                seq,
                stamp_ns: seq * 1_000_000,
                origin_ns: seq * 1_000_000,
            },
            offset_a_m: [y; 4],
            offset_b_m: [y; 4],
            speed_mps: 20.0,
            valid: validity::ALL,
            ..SensorFrame::default()
        };
        let (_a_tx, a_rx) = local_topic::<ActuatorState>();
        let (_c_tx, c_rx) = local_topic::<ControlCommand>();
        let (p_tx, p_rx) = local_topic::<Permit>();
        let frames = Batch(vec![frame(1, 0.001), frame(2, f64::NAN), frame(3, 0.001)]);
        let mut node = SupervisorNode::new(
            Supervisor::new(crate::state::SupervisorParams::default()),
            frames,
            a_rx,
            c_rx,
            p_tx,
        );
        node.step(3_000_000);
        let f = node.supervisor().faults().next().copied();
        assert_eq!(f.map(|f| f.code), Some(crate::fault::FaultCode::NonFinite));
        assert_eq!(
            p_rx.peek().map(|p| p.mode),
            Some(rt_core::msg::Mode::Latched as u8)
        );
    }
}
