//! The UDP backend: measurements from a real-time I/O box or from
//! `railsteer hil-peer` over the I/O link (`docs/io-datagram.md`).

use crate::backend::Backend;
use iolink::{Counters, Datagram, Link, LinkClock, Measurement};
use rt_core::msg::{Header, SensorFrame};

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

/// A frame for every valid measurement, in order, and nothing while none
/// arrives (the supervisor then sees the frames go stale). After a late
/// step every measurement that waited goes out, so the frames' sequence
/// numbers have gaps only where the link lost or dropped datagrams.
pub struct UdpBackend {
    link: Link<Measurement, ()>,
    clock: LinkClock,
}

impl UdpBackend {
    /// Measurements from `link`, their times read with `clock`.
    pub fn new(link: Link<Measurement, ()>, clock: LinkClock) -> Self {
        Self { link, clock }
    }

    /// What the link has received.
    pub fn counters(&self) -> Counters {
        self.link.counters()
    }
}

impl Backend for UdpBackend {
    fn acquire(&mut self, now_ns: u64, emit: &mut dyn FnMut(&SensorFrame)) {
        let clock = &self.clock;
        self.link.poll_each(now_ns + clock.epoch_ns, |d| {
            let origin = clock.run_time(d.sample_ns, now_ns);
            emit(&frame_of(&d, now_ns, origin));
        });
    }

    fn link_counters(&self) -> Option<Counters> {
        Some(self.link.counters())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SensorsNode;
    use iolink::{encode, MAX_LEN};
    use rt_core::node::Node;
    use rt_core::port::{local_topic, Subscriber};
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
    fn a_measurement_becomes_a_frame_with_its_sequence_and_sample_time() {
        let boxside = UdpSocket::bind(loopback()).unwrap();
        let link = Link::bind(loopback(), boxside.local_addr().unwrap(), 0).unwrap();
        let to = link.local_addr().unwrap();
        let (tx, mut rx) = local_topic::<SensorFrame>();
        let mut node = SensorsNode::new(UdpBackend::new(link, CLOCK), tx);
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
}
