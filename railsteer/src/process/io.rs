//! The sensors and actuators nodes' backends other than the simulated one
//! (`[io] backend`): a UDP I/O link to a real-time I/O box or to
//! `railsteer hil-peer` (`docs/io-datagram.md`), and the sensor frames of
//! a recording played at their original timing.
//!
//! Each is a [`Node`] stepped by the node's 1 kHz loop like the simulated
//! ones; a step makes only its socket calls (non-blocking) and iceoryx2's,
//! and allocates nothing.

use crate::udp::{Counters, Datagram, Demand, Feedback, Link, Measurement};
use rt_core::msg::{ActuatorState, ControlCommand, Header, Permit, SensorFrame, WHEELSETS};
use rt_core::node::Node;
use rt_core::port::{Publisher, Subscriber};

/// How the vehicle side reads the times in the box's datagrams.
#[derive(Debug, Clone, Copy)]
pub struct LinkClock {
    /// The run's zero on `CLOCK_MONOTONIC` (datagrams carry raw monotonic
    /// times; nodes count from the run's zero).
    pub epoch_ns: u64,
    /// Whether the box reads the same clock (one machine): only then is a
    /// datagram's sample time a sensor origin this side can use.
    pub shared: bool,
}

impl LinkClock {
    /// The clock `[io]` describes, for a run whose zero is `epoch_ns`.
    pub fn of(io: &crate::config::IoConfig, epoch_ns: u64) -> Self {
        Self {
            epoch_ns,
            shared: io.shared_clock,
        }
    }

    /// The run time of the box's instant `box_ns`, or `fallback_ns` when
    /// the box has its own clock.
    fn run_time(&self, box_ns: u64, fallback_ns: u64) -> u64 {
        if self.shared {
            box_ns.saturating_sub(self.epoch_ns)
        } else {
            fallback_ns
        }
    }
}

/// Binds one end of the I/O link at `local` (the config key `key`),
/// accepting datagrams only from `peer`; an error names the key and the
/// address.
pub fn bind<I, O>(
    key: &str,
    local: std::net::SocketAddr,
    peer: std::net::SocketAddr,
    max_age_ns: u64,
) -> anyhow::Result<Link<I, O>> {
    use anyhow::Context;
    Link::bind(local, peer, max_age_ns).with_context(|| format!("binding `{key}` = {local}"))
}

/// The frame a measurement datagram stands for. Its sequence number is the
/// datagram's, so the box's gaps are the frames' gaps (the supervisor's
/// sequence check sees them).
pub fn frame_of(d: &Datagram<Measurement>, stamp_ns: u64, origin_ns: u64) -> SensorFrame {
    let m = &d.payload;
    SensorFrame {
        header: Header {
            seq: d.seq,
            stamp_ns,
            origin_ns,
        },
        offset_a_m: m.offset_a_m,
        offset_b_m: m.offset_b_m,
        bogie_yaw_rate_radps: m.yaw_rate_radps,
        speed_mps: m.speed_mps,
        valid: m.valid,
        reserved: 0,
        odometer_m: m.position_m,
    }
}

/// The sensors node on a UDP link: publishes a frame for every valid
/// measurement, in order, and nothing while none arrives (the supervisor
/// then sees the frames go stale). After a late step every measurement
/// that waited goes out, so the frames' sequence numbers have gaps only
/// where the link lost or dropped datagrams.
pub struct UdpSensors<P> {
    link: Link<Measurement, ()>,
    frames: P,
    clock: LinkClock,
    send_failures: u64,
}

impl<P: Publisher<SensorFrame>> UdpSensors<P> {
    /// Measurements from `link`, frames to `frames`.
    pub fn new(link: Link<Measurement, ()>, frames: P, clock: LinkClock) -> Self {
        Self {
            link,
            frames,
            clock,
            send_failures: 0,
        }
    }

    /// What the link has received.
    pub fn counters(&self) -> Counters {
        self.link.counters()
    }

    /// Frames that could not be published.
    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }
}

impl<P: Publisher<SensorFrame>> Node for UdpSensors<P> {
    fn name(&self) -> &'static str {
        "sensors"
    }

    fn step(&mut self, now_ns: u64) {
        let (clock, frames, failures) = (&self.clock, &mut self.frames, &mut self.send_failures);
        self.link.poll_each(now_ns + clock.epoch_ns, |d| {
            let origin = clock.run_time(d.sample_ns, now_ns);
            if frames.send(&frame_of(&d, now_ns, origin)).is_err() {
                *failures += 1;
            }
        });
    }
}

/// The actuators node on a UDP link: the force servos are in the box.
/// Each step sends the demand (the command's forces where a fresh permit
/// allows, zero elsewhere) and publishes the box's newest feedback. Without
/// new feedback it publishes nothing: the supervisor then sees the
/// actuator state go stale.
pub struct UdpActuators<C, P, O> {
    link: Link<Feedback, Demand>,
    inputs: actuators::DriverInputs<C, P>,
    state: O,
    clock: LinkClock,
    force_limit_n: f64,
    sending: bool,
    sent: Demand,
    seq: u64,
    send_failures: u64,
}

impl<C, P, O> UdpActuators<C, P, O>
where
    C: Subscriber<ControlCommand>,
    P: Subscriber<Permit>,
    O: Publisher<ActuatorState>,
{
    /// Demands to and feedback from `link`; a permit not heard again
    /// within `permit_timeout_ms` is no permit; no demand above
    /// `force_limit_n`.
    pub fn new(
        link: Link<Feedback, Demand>,
        (commands, permits, state): (C, P, O),
        clock: LinkClock,
        permit_timeout_ms: f64,
        force_limit_n: f64,
    ) -> Self {
        Self {
            link,
            inputs: actuators::DriverInputs::new(commands, permits, permit_timeout_ms),
            state,
            clock,
            force_limit_n,
            sending: false,
            sent: Demand::default(),
            seq: 0,
            send_failures: 0,
        }
    }

    /// Whether demands go out: the box holds the car until the first one,
    /// so they start with the run, not while the set comes up.
    pub fn set_sending(&mut self, on: bool) {
        self.sending = on;
    }

    /// The sensor origin of the command last demanded (0: none yet).
    pub fn command_origin_ns(&self) -> u64 {
        self.inputs.command().header.origin_ns
    }

    /// What the link has received and sent.
    pub fn counters(&self) -> Counters {
        self.link.counters()
    }

    /// States that could not be published.
    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }
}

impl<C, P, O> Node for UdpActuators<C, P, O>
where
    C: Subscriber<ControlCommand>,
    P: Subscriber<Permit>,
    O: Publisher<ActuatorState>,
{
    fn name(&self) -> &'static str {
        "actuators"
    }

    fn step(&mut self, now_ns: u64) {
        let fresh = self.inputs.update(now_ns);
        let command = *self.inputs.command();
        let mono = now_ns + self.clock.epoch_ns;
        if self.sending {
            let mut d = Demand::default();
            for w in 0..WHEELSETS {
                let f = command.force_n[w];
                if fresh.is_some_and(|p| p.permit[w] != 0) && f.is_finite() {
                    d.permit[w] = 1;
                    d.force_n[w] = f.clamp(-self.force_limit_n, self.force_limit_n);
                }
            }
            let origin = command.header.origin_ns;
            let sample = if origin == 0 {
                mono
            } else {
                origin + self.clock.epoch_ns
            };
            self.link.send(&d, sample, mono);
            self.sent = d;
        }
        if let Some(fb) = self.link.poll(mono) {
            self.seq += 1;
            let out = ActuatorState {
                header: Header {
                    seq: self.seq,
                    stamp_ns: now_ns,
                    origin_ns: command.header.origin_ns,
                },
                stroke_m: fb.payload.stroke_m,
                force_n: fb.payload.force_n,
                enabled: self.sent.permit,
                reserved: 0,
                command_seq: command.header.seq,
            };
            if self.state.send(&out).is_err() {
                self.send_failures += 1;
            }
        }
    }
}

/// The sensors node playing the frames of a recording at their original
/// timing: frame `i` goes out `stamp_i - stamp_0` after the first step,
/// with its recorded sequence number (commands then name the recorded
/// frames) and its recorded sample instant shifted by the same offset (so
/// two frames a late step sends together keep their recorded spacing).
/// After the last frame it publishes nothing, and the supervisor sees the
/// frames go stale.
pub struct ReplaySensors<P> {
    frames: Vec<SensorFrame>,
    next: usize,
    start_ns: Option<u64>,
    out: P,
    send_failures: u64,
}

impl<P: Publisher<SensorFrame>> ReplaySensors<P> {
    /// Plays `frames` (in recorded order) to `out`.
    pub fn new(frames: Vec<SensorFrame>, out: P) -> Self {
        Self {
            frames,
            next: 0,
            start_ns: None,
            out,
            send_failures: 0,
        }
    }

    /// Frames played so far.
    pub fn played(&self) -> usize {
        self.next
    }

    /// Frames that could not be published.
    pub fn send_failures(&self) -> u64 {
        self.send_failures
    }
}

impl<P: Publisher<SensorFrame>> Node for ReplaySensors<P> {
    fn name(&self) -> &'static str {
        "sensors"
    }

    fn step(&mut self, now_ns: u64) {
        let Some(first) = self.frames.first().map(|f| f.header.stamp_ns) else {
            return;
        };
        let start = *self.start_ns.get_or_insert(now_ns);
        while let Some(f) = self.frames.get(self.next) {
            let due = start + f.header.stamp_ns.saturating_sub(first);
            if due > now_ns {
                break;
            }
            let mut out = *f;
            out.header.stamp_ns = now_ns;
            out.header.origin_ns = (f.header.origin_ns + start).saturating_sub(first);
            if self.out.send(&out).is_err() {
                self.send_failures += 1;
            }
            self.next += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::udp::{encode, MAX_LEN};
    use rt_core::port::local_topic;
    use std::net::{SocketAddr, UdpSocket};

    fn loopback() -> SocketAddr {
        "127.0.0.1:0".parse().unwrap()
    }

    const CLOCK: LinkClock = LinkClock {
        epoch_ns: 1_000,
        shared: true,
    };

    fn send<Pl: crate::udp::Payload>(s: &UdpSocket, to: SocketAddr, d: &Datagram<Pl>) {
        let mut buf = [0u8; MAX_LEN];
        let n = encode(d, &mut buf);
        s.send_to(&buf[..n], to).unwrap();
    }

    /// Steps `node` until `cond` holds (loopback delivers at once, but a
    /// poll may come first).
    fn step_until(node: &mut impl Node, now: u64, mut cond: impl FnMut() -> bool) {
        for _ in 0..10_000 {
            node.step(now);
            if cond() {
                return;
            }
            std::thread::yield_now();
        }
        panic!("the datagram never arrived");
    }

    #[test]
    fn a_measurement_becomes_a_frame_with_its_sequence_and_sample_time() {
        let boxside = UdpSocket::bind(loopback()).unwrap();
        let link = Link::bind(loopback(), boxside.local_addr().unwrap(), 0).unwrap();
        let to = link.local_addr().unwrap();
        let (tx, mut rx) = local_topic::<SensorFrame>();
        let mut node = UdpSensors::new(link, tx, CLOCK);
        node.step(5_000);
        assert_eq!(rx.latest(), None, "no datagram, no frame");
        let m = Measurement {
            offset_a_m: [1e-3, 2e-3, 3e-3, 4e-3],
            offset_b_m: [1.1e-3, 2.1e-3, 3.1e-3, 4.1e-3],
            yaw_rate_radps: [0.01, 0.02],
            speed_mps: 20.0,
            position_m: 5.0,
            valid: 0x7ff,
        };
        let d = Datagram {
            seq: 7,
            sent_ns: 4_500,
            sample_ns: 4_000,
            payload: m,
        };
        send(&boxside, to, &d);
        let mut got = None;
        step_until(&mut node, 5_000, || {
            got = rx.latest();
            got.is_some()
        });
        let f = got.unwrap();
        assert_eq!(f.header.seq, 7);
        assert_eq!(f.header.stamp_ns, 5_000);
        assert_eq!(f.header.origin_ns, 3_000, "the sample instant, in run time");
        assert_eq!(f.offset_a_m, m.offset_a_m);
        assert_eq!(f.offset_b_m, m.offset_b_m);
        assert_eq!(f.bogie_yaw_rate_radps, m.yaw_rate_radps);
        assert_eq!((f.speed_mps, f.valid), (20.0, 0x7ff));
        // A box with its own clock: the origin is the arrival.
        let own = LinkClock {
            shared: false,
            ..CLOCK
        };
        assert_eq!(own.run_time(4_000, 5_000), 5_000);
    }

    #[test]
    fn demands_carry_only_permitted_bounded_forces_and_feedback_becomes_the_state() {
        let boxside = UdpSocket::bind(loopback()).unwrap();
        boxside
            .set_read_timeout(Some(std::time::Duration::from_secs(5)))
            .unwrap();
        let link = Link::bind(loopback(), boxside.local_addr().unwrap(), 0).unwrap();
        let to = link.local_addr().unwrap();
        let (mut ctx, crx) = local_topic::<ControlCommand>();
        let (mut ptx, prx) = local_topic::<Permit>();
        let (stx, mut srx) = local_topic::<ActuatorState>();
        let mut node = UdpActuators::new(link, (crx, prx, stx), CLOCK, 15.0, 10_000.0);
        let mut c = ControlCommand::default();
        c.header.seq = 3;
        c.header.origin_ns = 2_000;
        c.force_n = [5_000.0, 50_000.0, f64::NAN, 1_000.0];
        ctx.send(&c).unwrap();
        let p = Permit {
            permit: [1, 1, 1, 0],
            ..Permit::default()
        };
        ptx.send(&p).unwrap();

        // While the set comes up nothing is sent.
        node.step(10_000_000);
        assert_eq!(node.counters().sent, 0);
        node.set_sending(true);
        node.step(11_000_000);
        let mut buf = [0u8; MAX_LEN];
        let (n, _) = boxside.recv_from(&mut buf).unwrap();
        let d = crate::udp::decode::<Demand>(&buf[..n]).unwrap();
        assert_eq!(
            d.payload.permit,
            [1, 1, 0, 0],
            "NaN and unpermitted: no permit"
        );
        assert_eq!(d.payload.force_n, [5_000.0, 10_000.0, 0.0, 0.0]);
        assert_eq!(d.sample_ns, 3_000, "the command's sensor origin");
        assert_eq!(srx.latest(), None, "no feedback yet, no state");

        let fb = Datagram {
            seq: 1,
            sent_ns: 11_000_500,
            sample_ns: 11_000_000,
            payload: Feedback {
                stroke_m: [1e-3, 2e-3, 0.0, 0.0],
                force_n: [4_000.0, 9_000.0, 0.0, 0.0],
            },
        };
        send(&boxside, to, &fb);
        let mut state = None;
        step_until(&mut node, 11_500_000, || {
            state = srx.latest();
            state.is_some()
        });
        let s = state.unwrap();
        assert_eq!(s.force_n, fb.payload.force_n);
        assert_eq!(s.stroke_m, fb.payload.stroke_m);
        assert_eq!(s.enabled, [1, 1, 0, 0]);
        assert_eq!(s.command_seq, 3);

        // The permit not heard again within 15 ms: nothing is permitted.
        node.step(40_000_000);
        let mut last = None;
        while let Ok((n, _)) = boxside.recv_from(&mut buf) {
            last = crate::udp::decode::<Demand>(&buf[..n]).ok();
            if last.is_some_and(|d| d.payload.permit == [0; 4]) {
                break;
            }
        }
        let d = last.unwrap();
        assert_eq!((d.payload.permit, d.payload.force_n), ([0; 4], [0.0; 4]));
    }

    #[test]
    fn a_replay_plays_frames_at_their_recorded_spacing() {
        let frames: Vec<SensorFrame> = (1..=3u64)
            .map(|k| {
                let mut f = SensorFrame::default();
                f.header.seq = 10 + k;
                f.header.stamp_ns = 5_000_000 + k * 1_000_000;
                f.header.origin_ns = f.header.stamp_ns - 100;
                f
            })
            .collect();
        let (tx, mut rx) = local_topic::<SensorFrame>();
        let mut node = ReplaySensors::new(frames, tx);
        node.step(100_000_000);
        let f = rx.latest().unwrap();
        assert_eq!((f.header.seq, f.header.stamp_ns), (11, 100_000_000));
        assert_eq!(
            f.header.origin_ns,
            100_000_000 - 100,
            "the recorded instant, shifted"
        );
        node.step(100_500_000);
        assert_eq!(rx.latest(), None, "the next is due 1 ms after the first");
        node.step(102_000_000);
        // Two were due: both went out, the newest is seen, with its own
        // recorded instant.
        let f = rx.latest().unwrap();
        assert_eq!(f.header.seq, 13);
        assert_eq!(f.header.origin_ns, 102_000_000 - 100);
        assert_eq!(node.played(), 3);
        node.step(200_000_000);
        assert_eq!(rx.latest(), None, "after the last, silence");
    }
}
