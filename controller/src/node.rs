//! The controller as a node: frame and permit in, command out.

use crate::law::{LawInputs, SteeringLaw};
use actuators::Linkage;
use rt_core::msg::{
    validity, ActuatorState, ControlCommand, Header, Permit, SensorFrame, WHEELSETS,
};
use rt_core::node::Node;
use rt_core::port::{Publisher, Subscriber};

/// Runs the steering law on every new sensor frame.
pub struct ControllerNode<F, P, A, O> {
    law: SteeringLaw,
    linkage: Linkage,
    frames: F,
    permits: P,
    actuators: A,
    command: O,
    permit: Permit,
    stroke_m: [f64; WHEELSETS],
    state_seq: u64,
    seq: u64,
    send_failures: u64,
}

impl<F, P, A, O> ControllerNode<F, P, A, O>
where
    F: Subscriber<SensorFrame>,
    P: Subscriber<Permit>,
    A: Subscriber<ActuatorState>,
    O: Publisher<ControlCommand>,
{
    /// A node around `law`; the linkage turns torque into actuator force at
    /// the stroke the actuators report.
    pub fn new(
        law: SteeringLaw,
        linkage: Linkage,
        frames: F,
        permits: P,
        actuators: A,
        command: O,
    ) -> Self {
        Self {
            law,
            linkage,
            frames,
            permits,
            actuators,
            command,
            permit: Permit::default(),
            stroke_m: [0.0; WHEELSETS],
            state_seq: 0,
            seq: 0,
            send_failures: 0,
        }
    }

    /// Commands that could not be published.
    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }
}

/// The offset of wheelset `w` from a frame: the mean of the two channels
/// when both are valid, else the valid one, else NaN (which turns the loop
/// off; the supervisor latches the fault).
pub fn fused_offset(f: &SensorFrame, w: usize) -> f64 {
    let a = (f.valid & validity::offset_a(w) != 0).then_some(f.offset_a_m[w]);
    let b = (f.valid & validity::offset_b(w) != 0).then_some(f.offset_b_m[w]);
    match (a, b) {
        (Some(a), Some(b)) => 0.5 * (a + b),
        (Some(x), None) | (None, Some(x)) => x,
        (None, None) => f64::NAN,
    }
}

impl<F, P, A, O> Node for ControllerNode<F, P, A, O>
where
    F: Subscriber<SensorFrame>,
    P: Subscriber<Permit>,
    A: Subscriber<ActuatorState>,
    O: Publisher<ControlCommand>,
{
    fn name(&self) -> &'static str {
        "controller"
    }

    /// Computes a command for each new frame; with no new frame it sends
    /// nothing (the actuators hold the last command, the supervisor watches
    /// the frames' freshness).
    fn step(&mut self, now_ns: u64) {
        if let Some(p) = self.permits.latest() {
            self.permit = p;
        }
        if let Some(a) = self.actuators.latest() {
            self.stroke_m = a.stroke_m;
            self.state_seq = a.header.seq;
        }
        let Some(frame) = self.frames.latest() else {
            return;
        };
        let inputs = LawInputs {
            offset_m: std::array::from_fn(|w| fused_offset(&frame, w)),
            yaw_rate_radps: frame.bogie_yaw_rate_radps,
            speed_mps: frame.speed_mps,
            permitted: std::array::from_fn(|w| self.permit.permit[w] != 0),
        };
        let out = self.law.update(&inputs);
        self.seq += 1;
        let mut cmd = ControlCommand {
            header: Header {
                seq: self.seq,
                stamp_ns: now_ns,
                origin_ns: frame.header.origin_ns,
            },
            reference_m: out.reference_m,
            frame_seq: frame.header.seq,
            permit_seq: self.permit.header.seq,
            state_seq: self.state_seq,
            ..ControlCommand::default()
        };
        for w in 0..WHEELSETS {
            cmd.force_n[w] = self
                .linkage
                .force_for_torque_at_stroke(out.torque_n_m[w], self.stroke_m[w]);
        }
        if self.command.send(&cmd).is_err() {
            self.send_failures += 1;
        }
    }
}
