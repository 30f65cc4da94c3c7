//! The controller as a node: frame and permit in, command out.

use crate::law::{LawInputs, LawOutputs, SteeringLaw};
use linkage::Linkage;
use rt_core::msg::{
    validity, ActuatorState, ControlCommand, Header, Permit, SensorFrame, WHEELSETS,
};
use rt_core::node::Node;
use rt_core::port::{Publisher, Subscriber};

/// What a command says, computed from a frame, a permit and the strokes
/// the actuators reported: everything of a [`ControlCommand`] but its
/// header and sequence numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Computed {
    /// Actuator force demand per wheelset.
    pub force_n: [f64; WHEELSETS],
    /// Reference lateral offset per wheelset.
    pub reference_m: [f64; WHEELSETS],
    /// The curvature the law steered by, per bogie.
    pub curvature_1pm: [f64; rt_core::msg::BOGIES],
    /// Where it came from.
    pub curvature_source: u8,
    /// Bit w set: the law holds wheelset w's stroke short of its end stop.
    pub stroke_held: u8,
}

/// The steering law with what turns its torques into actuator forces: the
/// whole of the controller's computation, with no ports. The controller
/// node runs one; the supervisor's command monitor runs another on the
/// same inputs and compares.
#[derive(Debug, Clone)]
pub struct Commander {
    law: SteeringLaw,
    linkage: Linkage,
    /// The newest fresh sample the law has advanced to: its origin and the
    /// inputs it gave.
    last_sample: Option<(u64, LawInputs)>,
    /// Periods the law has advanced on republished (held) copies of that
    /// sample.
    held_steps: u64,
    tick_ns: u64,
    /// The actuators' force limit, turned into a torque capacity at each
    /// stroke for the law.
    force_limit_n: f64,
}

/// The most periods the law catches up in one step (a gap longer than this
/// is far beyond every freshness budget: the supervisor has withdrawn).
pub const MAX_CATCH_UP_STEPS: u64 = 50;

impl Commander {
    /// `law`, its torques turned into force through `linkage` at the
    /// stroke the actuators report.
    pub fn new(law: SteeringLaw, linkage: Linkage) -> Self {
        Self {
            linkage,
            last_sample: None,
            held_steps: 0,
            tick_ns: (law.dt_s() * 1e9).round() as u64,
            force_limit_n: law.design().actuator_force_limit_n,
            law,
        }
    }

    /// The steering law.
    pub fn law(&self) -> &SteeringLaw {
        &self.law
    }

    /// The command for `frame` under `permit`, with the actuators at
    /// `stroke_m`; advances the law.
    pub fn compute(
        &mut self,
        frame: &SensorFrame,
        permit: &Permit,
        stroke_m: &[f64; WHEELSETS],
    ) -> Computed {
        // The linkage's angle at each reported stroke, solved once for the
        // capacity and the force.
        let theta: [f64; WHEELSETS] =
            std::array::from_fn(|w| self.linkage.theta_for_stroke(stroke_m[w]));
        let inputs = LawInputs {
            offset_m: std::array::from_fn(|w| fused_offset(frame, w)),
            yaw_rate_radps: frame.bogie_yaw_rate_radps,
            speed_mps: frame.speed_mps,
            odometer_m: if frame.valid & validity::ODOMETER != 0 {
                frame.odometer_m
            } else {
                f64::NAN
            },
            permitted: std::array::from_fn(|w| permit.permit[w] != 0),
            torque_capacity_n_m: std::array::from_fn(|w| {
                self.linkage
                    .torque_for_force_at_theta(self.force_limit_n, theta[w])
                    .abs()
            }),
            stroke_m: *stroke_m,
            steering_rad: std::array::from_fn(|w| self.linkage.steering_at_theta(theta[w])),
        };
        let out = self.advance(frame.header.origin_ns, inputs);
        Computed {
            force_n: std::array::from_fn(|w| {
                self.linkage
                    .force_for_torque_at_theta(out.torque_n_m[w], theta[w])
            }),
            reference_m: out.reference_m,
            curvature_1pm: out.curvature_1pm,
            curvature_source: out.curvature_source,
            stroke_held: (0..WHEELSETS)
                .filter(|&w| out.stroke_held[w])
                .fold(0, |bits, w| bits | 1 << w),
        }
    }

    /// Advances the law to the sample `inputs` taken at `origin_ns`, by the
    /// time that really passed since the last fresh sample: one period per
    /// period of sample time, the measurements interpolated linearly in
    /// between. After a stall (of the sensors, whose next sample is then
    /// many periods on, or of this node, which then finds a burst and takes
    /// its newest) the integrator, the filters and the curvature estimate
    /// advance by the whole gap, not by one period. A republished (held)
    /// sample advances the law by one period, as the sample-and-hold it is.
    fn advance(&mut self, origin_ns: u64, inputs: LawInputs) -> LawOutputs {
        let Some((last_origin, prev)) = self.last_sample else {
            self.last_sample = Some((origin_ns, inputs));
            return self.law.update(&inputs);
        };
        if origin_ns <= last_origin {
            self.held_steps += 1;
            return self.law.update(&inputs);
        }
        let periods = (origin_ns - last_origin + self.tick_ns / 2) / self.tick_ns;
        let steps = periods
            .saturating_sub(self.held_steps)
            .clamp(1, MAX_CATCH_UP_STEPS);
        self.last_sample = Some((origin_ns, inputs));
        self.held_steps = 0;
        for k in 1..steps {
            self.law
                .update(&prev.towards(&inputs, k as f64 / steps as f64));
        }
        self.law.update(&inputs)
    }
}

/// Runs the steering law on every new sensor frame.
pub struct ControllerNode<F, P, A, O> {
    commander: Commander,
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
            commander: Commander::new(law, linkage),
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

    /// The steering law the node runs.
    pub fn law(&self) -> &SteeringLaw {
        self.commander.law()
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
        let out = self.commander.compute(&frame, &self.permit, &self.stroke_m);
        self.seq += 1;
        let cmd = ControlCommand {
            header: Header {
                seq: self.seq,
                stamp_ns: now_ns,
                origin_ns: frame.header.origin_ns,
            },
            force_n: out.force_n,
            reference_m: out.reference_m,
            frame_seq: frame.header.seq,
            permit_seq: self.permit.header.seq,
            state_seq: self.state_seq,
            curvature_1pm: out.curvature_1pm,
            curvature_source: out.curvature_source,
            stroke_held: out.stroke_held,
            ..ControlCommand::default()
        };
        if self.command.send(&cmd).is_err() {
            self.send_failures += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::law::ControllerParams;
    use linkage::LinkageParams;
    use rt_core::port::{local_topic, LocalPublisher, LocalSubscriber};

    type Under = ControllerNode<
        LocalSubscriber<SensorFrame>,
        LocalSubscriber<Permit>,
        LocalSubscriber<ActuatorState>,
        LocalPublisher<ControlCommand>,
    >;

    struct Rig {
        node: Under,
        frames: LocalPublisher<SensorFrame>,
        commands: LocalSubscriber<ControlCommand>,
    }

    fn rig(kind: crate::law::ControllerKind) -> Rig {
        let design = crate::law::tests::design();
        let p = ControllerParams {
            kind,
            ..ControllerParams::default()
        };
        let law = SteeringLaw::new(p, design, 1e-3);
        let (frames, frames_rx) = local_topic::<SensorFrame>();
        let (mut permit_tx, permit_rx) = local_topic::<Permit>();
        let (_state_tx, state_rx) = local_topic::<ActuatorState>();
        let (command_tx, commands) = local_topic::<ControlCommand>();
        let mut permit = Permit::default();
        permit.header.seq = 1;
        permit.permit = [1; WHEELSETS];
        permit_tx.send(&permit).unwrap();
        let node = ControllerNode::new(
            law,
            Linkage::new(LinkageParams::default()),
            frames_rx,
            permit_rx,
            state_rx,
            command_tx,
        );
        Rig {
            node,
            frames,
            commands,
        }
    }

    /// A sample of a ramp: the wheelsets drifting out at 2 mm/s in a
    /// 300 m curve at 75 km/h, taken at tick `k`.
    fn sample(k: u64) -> SensorFrame {
        let t = k as f64 * 1e-3;
        let v = 75.0 / 3.6;
        SensorFrame {
            header: Header {
                seq: k + 1,
                stamp_ns: k * 1_000_000,
                origin_ns: k * 1_000_000,
            },
            offset_a_m: [1e-3 + 2e-3 * t; WHEELSETS],
            offset_b_m: [1e-3 + 2e-3 * t; WHEELSETS],
            bogie_yaw_rate_radps: [-v / 300.0 * (t / 2.0).min(1.0); 2],
            speed_mps: v,
            valid: validity::ALL,
            reserved: 0,
            odometer_m: 100.0 + v * t,
        }
    }

    fn step(r: &mut Rig, frame: &SensorFrame, now_ns: u64) -> ControlCommand {
        r.frames.send(frame).unwrap();
        r.node.step(now_ns);
        r.commands.latest().expect("a command for every frame")
    }

    /// A stall of 20 ms followed by a burst (the controller finds 20 frames
    /// and takes the newest) advances the law by the 20 ms that passed, not
    /// by one period: on a ramp, whose samples the interpolation gives back
    /// exactly, the next commands are those of the run without the stall.
    /// Stepped once, the paper law's derivative would see 20 periods of
    /// ramp in one and its integral would lag 19 ms behind.
    #[test]
    fn after_a_stall_the_law_advances_by_the_time_that_passed() {
        // The paper's law: its derivative is what a wrong time step would
        // throw furthest off.
        let paper = crate::law::ControllerKind::Paper;
        let (mut steady, mut stalled) = (rig(paper), rig(paper));
        for k in 0..3000 {
            let a = step(&mut steady, &sample(k), k * 1_000_000);
            let stalled_out = (1000..1019).contains(&k);
            if stalled_out {
                // The frames pile up unread; only the newest will count.
                stalled.frames.send(&sample(k)).unwrap();
                continue;
            }
            let b = step(&mut stalled, &sample(k), k * 1_000_000);
            for w in 0..WHEELSETS {
                let tol = 1e-6 * a.force_n[w].abs().max(1.0);
                assert!(
                    (a.force_n[w] - b.force_n[w]).abs() < tol,
                    "tick {k} ws{}: {} N against {} N",
                    w + 1,
                    b.force_n[w],
                    a.force_n[w]
                );
                assert_eq!(a.reference_m[w].to_bits(), b.reference_m[w].to_bits());
            }
        }
    }

    /// A sample republished unchanged (sample-and-hold slower than the
    /// loop) advances the law one period per frame, and the next fresh
    /// sample only by the periods not yet stepped: the feed-forward law's
    /// integral then grows at the rate of the run that samples every
    /// period (counted twice, it would grow half as fast again).
    #[test]
    fn held_samples_advance_one_period_each_and_are_not_counted_twice() {
        let ff = crate::law::ControllerKind::Feedforward;
        let (mut every, mut held) = (rig(ff), rig(ff));
        for k in 0..2000 {
            let a = step(&mut every, &sample(k), k * 1_000_000);
            // The held rig samples every 2 ms and republishes in between,
            // with the sample's own origin; on an even tick both agree.
            let mut f = sample(k - k % 2);
            f.header.seq = k + 1;
            f.header.stamp_ns = k * 1_000_000;
            let b = step(&mut held, &f, k * 1_000_000);
            // (50 N: the held rig sees the curve one period later, so its
            // loop fades in one period later.)
            if k % 2 == 0 {
                assert!(
                    (a.force_n[0] - b.force_n[0]).abs() < 0.01 * a.force_n[0].abs() + 50.0,
                    "tick {k}: {} against {}",
                    b.force_n[0],
                    a.force_n[0]
                );
            }
        }
    }
}
