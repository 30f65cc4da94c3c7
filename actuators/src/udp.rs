//! The UDP backend: the force servos are in a real-time I/O box (or
//! `railsteer hil-peer`) at the other end of the I/O link
//! (`docs/io-datagram.md`).

use crate::backend::{Backend, Measured};
use iolink::{Counters, Demand, Feedback, Link, LinkClock};
use rt_core::msg::{ControlCommand, WHEELSETS};

/// Each step sends the demand (the command's forces where a fresh permit
/// allows, zero elsewhere) and reports the box's newest feedback. Without
/// new feedback it reports nothing: the supervisor then sees the actuator
/// state go stale.
pub struct UdpBackend {
    link: Link<Feedback, Demand>,
    clock: LinkClock,
    force_limit_n: f64,
    sending: bool,
    sent: Demand,
}

impl UdpBackend {
    /// Demands to and feedback from `link`, times read with `clock`; no
    /// demand above `force_limit_n`.
    pub fn new(link: Link<Feedback, Demand>, clock: LinkClock, force_limit_n: f64) -> Self {
        Self {
            link,
            clock,
            force_limit_n,
            sending: false,
            sent: Demand::default(),
        }
    }

    /// What the link has received and sent.
    pub fn counters(&self) -> Counters {
        self.link.counters()
    }
}

impl Backend for UdpBackend {
    fn drive(
        &mut self,
        now_ns: u64,
        command: &ControlCommand,
        permitted: &[bool; WHEELSETS],
    ) -> Option<Measured> {
        let mono = now_ns + self.clock.epoch_ns;
        if self.sending {
            let mut d = Demand::default();
            for (w, &on) in permitted.iter().enumerate() {
                let f = command.force_n[w];
                if on && f.is_finite() {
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
        self.link.poll(mono).map(|fb| Measured {
            stroke_m: fb.payload.stroke_m,
            force_n: fb.payload.force_n,
            enabled: self.sent.permit,
        })
    }

    /// The box holds the car until the first demand: demands start with
    /// the run, not while the set comes up.
    fn set_running(&mut self, running: bool) {
        self.sending = running;
    }

    fn link_counters(&self) -> Option<Counters> {
        Some(self.link.counters())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ActuatorsNode;
    use iolink::{encode, Datagram, MAX_LEN};
    use rt_core::msg::{ActuatorState, Permit};
    use rt_core::node::Node;
    use rt_core::port::{local_topic, Publisher, Subscriber};
    use std::net::{SocketAddr, UdpSocket};

    fn loopback() -> SocketAddr {
        "127.0.0.1:0".parse().unwrap()
    }

    const CLOCK: LinkClock = LinkClock {
        epoch_ns: 1_000,
        shared: true,
    };

    fn send<Pl: iolink::Payload>(s: &UdpSocket, to: SocketAddr, d: &Datagram<Pl>) {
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
        let backend = UdpBackend::new(link, CLOCK, 10_000.0);
        let mut node = ActuatorsNode::new(backend, crx, prx, 15.0, stx);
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
        assert_eq!(node.backend().counters().sent, 0);
        node.backend_mut().set_running(true);
        node.step(11_000_000);
        let mut buf = [0u8; MAX_LEN];
        let (n, _) = boxside.recv_from(&mut buf).unwrap();
        let d = iolink::decode::<Demand>(&buf[..n]).unwrap();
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
            last = iolink::decode::<Demand>(&buf[..n]).ok();
            if last.is_some_and(|d| d.payload.permit == [0; 4]) {
                break;
            }
        }
        let d = last.unwrap();
        assert_eq!((d.payload.permit, d.payload.force_n), ([0; 4], [0.0; 4]));
    }
}
