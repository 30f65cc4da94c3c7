//! The actuators as a node: command and permit in, actuator state out.
//! What it drives is its [`Backend`]: simulated servos or an I/O box.

use crate::backend::{Backend, Measured};
use rt_core::msg::{ActuatorState, ControlCommand, Header, Permit};
use rt_core::node::Node;
use rt_core::port::{Publisher, Subscriber};

/// What actuator drivers listen to: the newest command, and the newest
/// permit under their own watchdog (a permit not heard again within its
/// timeout is no permit). Shared by the simulated drivers and by the
/// drivers behind an I/O link.
pub struct DriverInputs<C, P> {
    commands: C,
    permits: P,
    timeout_ns: u64,
    command: ControlCommand,
    permit: Option<(Permit, u64)>,
}

impl<C: Subscriber<ControlCommand>, P: Subscriber<Permit>> DriverInputs<C, P> {
    /// Reads `commands` and `permits`; a permit expires after
    /// `permit_timeout_ms`.
    pub fn new(commands: C, permits: P, permit_timeout_ms: f64) -> Self {
        Self {
            commands,
            permits,
            timeout_ns: (permit_timeout_ms * 1e6) as u64,
            command: ControlCommand::default(),
            permit: None,
        }
    }

    /// Takes what arrived; returns the permit still fresh at `now_ns`: one
    /// heard less than the timeout ago (at the timeout it has expired).
    pub fn update(&mut self, now_ns: u64) -> Option<Permit> {
        if let Some(c) = self.commands.latest() {
            self.command = c;
        }
        if let Some(p) = self.permits.latest() {
            self.permit = Some((p, now_ns));
        }
        self.permit
            .filter(|(_, at)| now_ns.saturating_sub(*at) < self.timeout_ns)
            .map(|(p, _)| p)
    }

    /// The newest command (all zero before the first).
    pub fn command(&self) -> &ControlCommand {
        &self.command
    }
}

/// The four actuator drivers of the car, over a [`Backend`]: the same
/// node whether the servos are simulated or in an I/O box.
pub struct ActuatorsNode<C, P, B, O> {
    inputs: DriverInputs<C, P>,
    backend: B,
    state: O,
    seq: u64,
    send_failures: u64,
}

impl<C, P, B, O> ActuatorsNode<C, P, B, O>
where
    C: Subscriber<ControlCommand>,
    P: Subscriber<Permit>,
    B: Backend,
    O: Publisher<ActuatorState>,
{
    /// Drivers reading `commands` and `permits` (a permit not heard again
    /// within `permit_timeout_ms` is no permit), driving `backend` and
    /// publishing what it measures on `state`.
    pub fn new(backend: B, commands: C, permits: P, permit_timeout_ms: f64, state: O) -> Self {
        Self {
            inputs: DriverInputs::new(commands, permits, permit_timeout_ms),
            backend,
            state,
            seq: 0,
            send_failures: 0,
        }
    }

    /// The sensor origin of the command the drivers apply (0: none yet).
    pub fn command_origin_ns(&self) -> u64 {
        self.inputs.command().header.origin_ns
    }

    /// The backend (its counters).
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// The backend, to tell it the run's phase.
    pub fn backend_mut(&mut self) -> &mut B {
        &mut self.backend
    }

    /// States that could not be published.
    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }

    /// The first half of a step: takes the newest command and permit and
    /// drives the backend with them. When it returns the force is applied
    /// (or, over an I/O link, demanded): the end of the loop's end-to-end
    /// latency. What the drives measure goes to [`ActuatorsNode::publish`].
    pub fn drive(&mut self, now_ns: u64) -> Option<Measured> {
        let fresh = self.inputs.update(now_ns);
        let permitted = std::array::from_fn(|w| fresh.is_some_and(|p| p.permit[w] != 0));
        self.backend
            .drive(now_ns, self.inputs.command(), &permitted)
    }

    /// The second half: publishes what the drives measured (nothing when
    /// they measured nothing new).
    pub fn publish(&mut self, now_ns: u64, measured: Option<Measured>) {
        let Some(m) = measured else {
            return;
        };
        self.seq += 1;
        let command = self.inputs.command();
        let out = ActuatorState {
            header: Header {
                seq: self.seq,
                stamp_ns: now_ns,
                origin_ns: command.header.origin_ns,
            },
            command_seq: command.header.seq,
            stroke_m: m.stroke_m,
            force_n: m.force_n,
            enabled: m.enabled,
            reserved: 0,
        };
        if self.state.send(&out).is_err() {
            self.send_failures += 1;
        }
    }
}

impl<C, P, B, O> Node for ActuatorsNode<C, P, B, O>
where
    C: Subscriber<ControlCommand>,
    P: Subscriber<Permit>,
    B: Backend,
    O: Publisher<ActuatorState>,
{
    fn name(&self) -> &'static str {
        "actuators"
    }

    fn step(&mut self, now_ns: u64) {
        let measured = self.drive(now_ns);
        self.publish(now_ns, measured);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rt_core::port::{local_topic, Publisher};

    const MS: u64 = 1_000_000;

    fn permit(mode: u8) -> Permit {
        Permit {
            mode,
            permit: [1; rt_core::msg::WHEELSETS],
            ..Permit::default()
        }
    }

    /// The watchdog of the default 15 ms: a permit heard at 100 ms is still
    /// good at 114 ms (and 1 ns before 115) and gone at 115 ms; a new one
    /// restores it, and a repeat of the same permit restarts the timeout.
    #[test]
    fn a_permit_expires_at_its_timeout_unless_heard_again() {
        let (_commands_tx, commands) = local_topic::<ControlCommand>();
        let (mut permits_tx, permits) = local_topic::<Permit>();
        let mut d = DriverInputs::new(commands, permits, 15.0);
        assert_eq!(d.update(0), None, "no permit before the first");
        permits_tx.send(&permit(2)).unwrap();
        assert_eq!(d.update(100 * MS).map(|p| p.mode), Some(2));
        assert!(d.update(114 * MS).is_some(), "14 ms old: still good");
        assert!(d.update(115 * MS - 1).is_some());
        assert_eq!(d.update(115 * MS), None, "15 ms old: withdrawn");
        assert_eq!(d.update(200 * MS), None);
        permits_tx.send(&permit(2)).unwrap();
        assert!(d.update(201 * MS).is_some(), "heard again");
        permits_tx.send(&permit(2)).unwrap();
        assert!(d.update(210 * MS).is_some());
        assert!(d.update(224 * MS).is_some(), "the repeat restarted it");
        assert_eq!(d.update(225 * MS), None);
    }

    /// A command stays the newest one while no other comes, whatever the
    /// permit does; before the first it is all zero.
    #[test]
    fn the_newest_command_is_held_and_starts_at_zero() {
        let (mut commands_tx, commands) = local_topic::<ControlCommand>();
        let (_permits_tx, permits) = local_topic::<Permit>();
        let mut d = DriverInputs::new(commands, permits, 15.0);
        d.update(0);
        assert_eq!(*d.command(), ControlCommand::default());
        let mut c = ControlCommand::default();
        c.force_n[2] = 123.0;
        commands_tx.send(&c).unwrap();
        d.update(MS);
        d.update(50 * MS);
        assert_eq!(d.command().force_n[2], 123.0);
    }
}
