//! The actuators as a node: command and permit in, actuator state out.

use crate::driver::{ActuatorParams, ForceServo};
use linkage::Linkage;
use rt_core::msg::{ActuatorState, ControlCommand, Header, Permit, PlantTruth, WHEELSETS};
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

    /// Takes what arrived; returns the permit still fresh at `now_ns`.
    pub fn update(&mut self, now_ns: u64) -> Option<Permit> {
        if let Some(c) = self.commands.latest() {
            self.command = c;
        }
        if let Some(p) = self.permits.latest() {
            self.permit = Some((p, now_ns));
        }
        self.permit
            .filter(|(_, at)| now_ns.saturating_sub(*at) <= self.timeout_ns)
            .map(|(p, _)| p)
    }

    /// The newest command (all zero before the first).
    pub fn command(&self) -> &ControlCommand {
        &self.command
    }
}

/// The four actuator drivers of the car.
pub struct ActuatorsNode<C, P, T, O> {
    servos: [ForceServo; WHEELSETS],
    linkage: Linkage,
    inputs: DriverInputs<C, P>,
    truth: T,
    state: O,
    stroke_m: [f64; WHEELSETS],
    dt_s: f64,
    last_step_ns: Option<u64>,
    seq: u64,
    send_failures: u64,
}

impl<C, P, T, O> ActuatorsNode<C, P, T, O>
where
    C: Subscriber<ControlCommand>,
    P: Subscriber<Permit>,
    T: Subscriber<PlantTruth>,
    O: Publisher<ActuatorState>,
{
    /// Drivers stepped every `dt_s`. `truth` stands for the actuators' own
    /// stroke sensors: in simulation the stroke follows from the wheelset's
    /// steering angle through the linkage.
    pub fn new(
        p: ActuatorParams,
        linkage: Linkage,
        dt_s: f64,
        commands: C,
        permits: P,
        truth: T,
        state: O,
    ) -> Self {
        let limit = linkage.params().stroke_limit_m;
        Self {
            servos: std::array::from_fn(|_| ForceServo::new(p.clone(), limit, dt_s)),
            linkage,
            inputs: DriverInputs::new(commands, permits, p.permit_timeout_ms),
            truth,
            state,
            stroke_m: [0.0; WHEELSETS],
            dt_s,
            last_step_ns: None,
            seq: 0,
            send_failures: 0,
        }
    }

    /// The sensor origin of the command the drivers apply (0: none yet).
    pub fn command_origin_ns(&self) -> u64 {
        self.inputs.command().header.origin_ns
    }

    /// States that could not be published.
    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }
}

impl<C, P, T, O> Node for ActuatorsNode<C, P, T, O>
where
    C: Subscriber<ControlCommand>,
    P: Subscriber<Permit>,
    T: Subscriber<PlantTruth>,
    O: Publisher<ActuatorState>,
{
    fn name(&self) -> &'static str {
        "actuators"
    }

    fn step(&mut self, now_ns: u64) {
        let fresh = self.inputs.update(now_ns);
        let command = *self.inputs.command();
        if let Some(t) = self.truth.latest() {
            for (s, w) in self.stroke_m.iter_mut().zip(t.wheelsets.iter()) {
                *s = self.linkage.stroke_for_steering(w.yaw_rel_bogie_rad);
            }
        }
        let mut out = ActuatorState {
            header: Header {
                seq: self.seq + 1,
                stamp_ns: now_ns,
                origin_ns: command.header.origin_ns,
            },
            command_seq: command.header.seq,
            stroke_m: self.stroke_m,
            ..ActuatorState::default()
        };
        // The real time since the last step (a late step ramps as far as
        // the time that passed), at most 50 ms (after a long freeze the
        // servo does not leap).
        let dt_s = self.last_step_ns.map_or(self.dt_s, |t| {
            (now_ns.saturating_sub(t) as f64 * 1e-9).clamp(1e-6, 0.05)
        });
        self.last_step_ns = Some(now_ns);
        for w in 0..WHEELSETS {
            let permitted = fresh.is_some_and(|p| p.permit[w] != 0);
            out.force_n[w] =
                self.servos[w].step_over(command.force_n[w], permitted, self.stroke_m[w], dt_s);
            out.enabled[w] = u8::from(permitted);
        }
        self.seq += 1;
        if self.state.send(&out).is_err() {
            self.send_failures += 1;
        }
    }
}
