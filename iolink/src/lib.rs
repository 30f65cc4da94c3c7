//! The datagrams of the I/O link to a real-time I/O box or a HIL simulator,
//! and a validated UDP endpoint for them. The format is specified in
//! `docs/io-datagram.md`; this crate is its reference implementation, used
//! by the sensors' and the actuators' UDP backends and by `railsteer
//! hil-peer` on the box's side.
//!
//! Every datagram is checked before anything in it is used: length, magic,
//! version, kind, payload length, CRC-32, sender address, sequence (a
//! duplicate or a reordered datagram is older than the last one accepted)
//! and age. What fails is dropped and counted by reason; sequence gaps are
//! counted as lost datagrams. Encoding and decoding allocate nothing and
//! make no system call; [`Link::poll`] and [`Link::send`] make only their
//! socket calls (non-blocking), so they may run on the 1 kHz path.

use serde::{Deserialize, Serialize};
use std::net::{SocketAddr, UdpSocket};

/// The first four bytes of every datagram.
pub const MAGIC: [u8; 4] = *b"RSIO";
/// The format version this code reads and writes.
pub const VERSION: u8 = 1;
/// Bytes before the payload.
pub const HEADER_LEN: usize = 32;
/// Bytes of the CRC-32 after the payload.
pub const CRC_LEN: usize = 4;
/// The largest datagram of any kind.
pub const MAX_LEN: usize = HEADER_LEN + 128 + CRC_LEN;

/// What a datagram carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// I/O box → sensors node: the measured values.
    Measurement = 1,
    /// Actuators node → I/O box: force demands and the permit.
    Demand = 2,
    /// I/O box → actuators node: measured stroke and force.
    Feedback = 3,
}

/// A payload type: its kind, its fixed length and its little-endian layout.
pub trait Payload: Sized + Copy {
    /// The kind byte.
    const KIND: Kind;
    /// Payload bytes.
    const LEN: usize;
    /// Writes the payload into `out` (`LEN` bytes).
    fn put(&self, out: &mut [u8]);
    /// Reads a payload from `b` (`LEN` bytes).
    fn get(b: &[u8]) -> Self;
}

fn put_f64s(out: &mut [u8], at: usize, v: &[f64]) -> usize {
    let mut i = at;
    for x in v {
        out[i..i + 8].copy_from_slice(&x.to_le_bytes());
        i += 8;
    }
    i
}

fn get_f64s<const N: usize>(b: &[u8], at: usize) -> ([f64; N], usize) {
    let mut v = [0.0; N];
    let mut i = at;
    for x in &mut v {
        let mut w = [0u8; 8];
        w.copy_from_slice(&b[i..i + 8]);
        *x = f64::from_le_bytes(w);
        i += 8;
    }
    (v, i)
}

/// The measured values (kind 1): the lasers' channels A and B, the two
/// bogie gyros, speed, the car's track position, and validity bits (those
/// of `rt_core::msg::validity`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Measurement {
    /// Channel A of each wheelset's lateral offset, m.
    pub offset_a_m: [f64; 4],
    /// Channel B, m.
    pub offset_b_m: [f64; 4],
    /// Each bogie's yaw rate, rad/s.
    pub yaw_rate_radps: [f64; 2],
    /// Vehicle speed, m/s.
    pub speed_mps: f64,
    /// Track position of the car body, m.
    pub position_m: f64,
    /// Validity bits.
    pub valid: u32,
}

impl Payload for Measurement {
    const KIND: Kind = Kind::Measurement;
    const LEN: usize = 12 * 8 + 8;
    fn put(&self, out: &mut [u8]) {
        let i = put_f64s(out, 0, &self.offset_a_m);
        let i = put_f64s(out, i, &self.offset_b_m);
        let i = put_f64s(out, i, &self.yaw_rate_radps);
        let i = put_f64s(out, i, &[self.speed_mps, self.position_m]);
        out[i..i + 4].copy_from_slice(&self.valid.to_le_bytes());
        out[i + 4..i + 8].fill(0);
    }
    fn get(b: &[u8]) -> Self {
        let (offset_a_m, i) = get_f64s::<4>(b, 0);
        let (offset_b_m, i) = get_f64s::<4>(b, i);
        let (yaw_rate_radps, i) = get_f64s::<2>(b, i);
        let ([speed_mps, position_m], i) = get_f64s::<2>(b, i);
        let mut w = [0u8; 4];
        w.copy_from_slice(&b[i..i + 4]);
        Self {
            offset_a_m,
            offset_b_m,
            yaw_rate_radps,
            speed_mps,
            position_m,
            valid: u32::from_le_bytes(w),
        }
    }
}

/// Force demands and the permit (kind 2). The box must apply a force only
/// where the permit byte is 1, and drop every force when demands stop
/// coming (its own watchdog).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Demand {
    /// Force demand per actuator, N.
    pub force_n: [f64; 4],
    /// 1 where the actuator may push, 0 elsewhere.
    pub permit: [u8; 4],
}

impl Payload for Demand {
    const KIND: Kind = Kind::Demand;
    const LEN: usize = 4 * 8 + 8;
    fn put(&self, out: &mut [u8]) {
        let i = put_f64s(out, 0, &self.force_n);
        out[i..i + 4].copy_from_slice(&self.permit);
        out[i + 4..i + 8].fill(0);
    }
    fn get(b: &[u8]) -> Self {
        let (force_n, i) = get_f64s::<4>(b, 0);
        let mut permit = [0u8; 4];
        permit.copy_from_slice(&b[i..i + 4]);
        Self { force_n, permit }
    }
}

/// Measured stroke and force of each actuator (kind 3).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Feedback {
    /// Stroke from nominal, m.
    pub stroke_m: [f64; 4],
    /// Force applied, N.
    pub force_n: [f64; 4],
}

impl Payload for Feedback {
    const KIND: Kind = Kind::Feedback;
    const LEN: usize = 8 * 8;
    fn put(&self, out: &mut [u8]) {
        let i = put_f64s(out, 0, &self.stroke_m);
        put_f64s(out, i, &self.force_n);
    }
    fn get(b: &[u8]) -> Self {
        let (stroke_m, i) = get_f64s::<4>(b, 0);
        let (force_n, _) = get_f64s::<4>(b, i);
        Self { stroke_m, force_n }
    }
}

/// One datagram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Datagram<P> {
    /// The sender's sequence number, one more per datagram sent.
    pub seq: u64,
    /// The sender's monotonic clock when it sent it, ns.
    pub sent_ns: u64,
    /// The time the data refers to (the sample instant), ns.
    pub sample_ns: u64,
    /// What it carries.
    pub payload: P,
}

/// Writes `d` into `buf`; returns its length. Allocates nothing.
pub fn encode<P: Payload>(d: &Datagram<P>, buf: &mut [u8; MAX_LEN]) -> usize {
    let n = HEADER_LEN + P::LEN;
    buf[0..4].copy_from_slice(&MAGIC);
    buf[4] = VERSION;
    buf[5] = P::KIND as u8;
    buf[6..8].copy_from_slice(&(P::LEN as u16).to_le_bytes());
    buf[8..16].copy_from_slice(&d.seq.to_le_bytes());
    buf[16..24].copy_from_slice(&d.sent_ns.to_le_bytes());
    buf[24..32].copy_from_slice(&d.sample_ns.to_le_bytes());
    d.payload.put(&mut buf[HEADER_LEN..n]);
    let crc = crc32fast::hash(&buf[..n]);
    buf[n..n + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    n + CRC_LEN
}

/// Why a datagram was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// Shorter than its header and CRC, or than its payload says.
    Length,
    /// Not `RSIO`.
    Magic,
    /// Another format version.
    Version,
    /// Another kind than this endpoint receives.
    Kind,
    /// The CRC-32 does not match.
    Crc,
}

fn u64_at(b: &[u8], at: usize) -> u64 {
    let mut w = [0u8; 8];
    w.copy_from_slice(&b[at..at + 8]);
    u64::from_le_bytes(w)
}

/// Checks and reads a datagram of payload `P`. Never panics on any bytes.
pub fn decode<P: Payload>(b: &[u8]) -> Result<Datagram<P>, Reject> {
    if b.len() < HEADER_LEN + CRC_LEN {
        return Err(Reject::Length);
    }
    if b[0..4] != MAGIC {
        return Err(Reject::Magic);
    }
    if b[4] != VERSION {
        return Err(Reject::Version);
    }
    let len = u16::from_le_bytes([b[6], b[7]]) as usize;
    if len != P::LEN || b.len() != HEADER_LEN + len + CRC_LEN {
        return Err(Reject::Length);
    }
    let n = HEADER_LEN + len;
    let crc = u32::from_le_bytes([b[n], b[n + 1], b[n + 2], b[n + 3]]);
    if crc32fast::hash(&b[..n]) != crc {
        return Err(Reject::Crc);
    }
    // The kind is checked after the CRC: a damaged kind byte is damage.
    if b[5] != P::KIND as u8 {
        return Err(Reject::Kind);
    }
    Ok(Datagram {
        seq: u64_at(b, 8),
        sent_ns: u64_at(b, 16),
        sample_ns: u64_at(b, 24),
        payload: P::get(&b[HEADER_LEN..n]),
    })
}

/// What an endpoint received, by outcome.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Counters {
    /// Datagrams read from the socket.
    pub received: u64,
    /// Accepted and handed on.
    pub accepted: u64,
    /// Dropped: wrong length.
    pub bad_length: u64,
    /// Dropped: wrong magic.
    pub bad_magic: u64,
    /// Dropped: other version.
    pub bad_version: u64,
    /// Dropped: other kind.
    pub bad_kind: u64,
    /// Dropped: CRC mismatch.
    pub bad_crc: u64,
    /// Dropped: not from the configured peer.
    pub bad_sender: u64,
    /// Dropped: a sequence number not newer than the last accepted one (a
    /// duplicate or a reordered datagram).
    pub out_of_order: u64,
    /// Dropped: older than the age limit.
    pub too_old: u64,
    /// Datagrams never seen: the sum of the sequence gaps.
    pub lost: u64,
    /// Datagrams this endpoint sent, and sends that failed.
    pub sent: u64,
    /// See `sent`.
    pub send_failed: u64,
}

/// One end of the link: a non-blocking UDP socket that sends `O` to its
/// peer and accepts `I` from it only. An end that only sends has `I = ()`,
/// one that only receives `O = ()`.
pub struct Link<I, O> {
    socket: UdpSocket,
    peer: SocketAddr,
    max_age_ns: u64,
    last_seq: Option<u64>,
    seq: u64,
    counters: Counters,
    buf: [u8; MAX_LEN],
    _kinds: std::marker::PhantomData<(I, O)>,
}

impl<I, O> Link<I, O> {
    /// Binds `local` and talks to `peer`. A datagram older than
    /// `max_age_ns` by the sender's clock (comparable only when both ends
    /// share a clock, as on one machine) is dropped; 0 switches the age
    /// check off.
    pub fn bind(local: SocketAddr, peer: SocketAddr, max_age_ns: u64) -> std::io::Result<Self> {
        let socket = UdpSocket::bind(local)?;
        socket.set_nonblocking(true)?;
        Ok(Self {
            socket,
            peer,
            max_age_ns,
            last_seq: None,
            seq: 0,
            counters: Counters::default(),
            buf: [0; MAX_LEN],
            _kinds: std::marker::PhantomData,
        })
    }

    /// The address it is bound to.
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// What it has received and sent so far.
    pub fn counters(&self) -> Counters {
        self.counters
    }

    /// The newest sequence number accepted (none yet: `None`).
    pub fn last_seq(&self) -> Option<u64> {
        self.last_seq
    }
}

impl<I, O: Payload> Link<I, O> {
    /// Sends `payload` about `sample_ns`, stamped `now_ns`.
    pub fn send(&mut self, payload: &O, sample_ns: u64, now_ns: u64) {
        self.seq += 1;
        let d = Datagram {
            seq: self.seq,
            sent_ns: now_ns,
            sample_ns,
            payload: *payload,
        };
        let n = encode(&d, &mut self.buf);
        match self.socket.send_to(&self.buf[..n], self.peer) {
            Ok(_) => self.counters.sent += 1,
            Err(_) => self.counters.send_failed += 1,
        }
    }
}

impl<I: Payload, O> Link<I, O> {
    /// Reads every datagram waiting, checks each, and returns the newest
    /// accepted one (older accepted ones of the same poll are superseded,
    /// not lost).
    pub fn poll(&mut self, now_ns: u64) -> Option<Datagram<I>> {
        let mut newest = None;
        self.poll_each(now_ns, |d| newest = Some(d));
        newest
    }

    /// Reads every datagram waiting, checks each, and hands every accepted
    /// one to `accept`, oldest first.
    pub fn poll_each(&mut self, now_ns: u64, mut accept: impl FnMut(Datagram<I>)) {
        while let Ok((n, from)) = self.socket.recv_from(&mut self.buf) {
            self.counters.received += 1;
            if from != self.peer {
                self.counters.bad_sender += 1;
                continue;
            }
            let d = match decode::<I>(&self.buf[..n]) {
                Ok(d) => d,
                Err(r) => {
                    let c = &mut self.counters;
                    match r {
                        Reject::Length => c.bad_length += 1,
                        Reject::Magic => c.bad_magic += 1,
                        Reject::Version => c.bad_version += 1,
                        Reject::Kind => c.bad_kind += 1,
                        Reject::Crc => c.bad_crc += 1,
                    }
                    continue;
                }
            };
            if self.last_seq.is_some_and(|last| d.seq <= last) {
                self.counters.out_of_order += 1;
                continue;
            }
            // Intact and in order: its number is used up, whether it is
            // fresh enough or not (so `lost` counts only what never came).
            if let Some(last) = self.last_seq {
                self.counters.lost += d.seq - last - 1;
            }
            self.last_seq = Some(d.seq);
            if self.max_age_ns > 0 && now_ns.saturating_sub(d.sent_ns) > self.max_age_ns {
                self.counters.too_old += 1;
                continue;
            }
            self.counters.accepted += 1;
            accept(d);
        }
    }
}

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
    /// The run time of the box's instant `box_ns`, or `fallback_ns` when
    /// the box has its own clock.
    pub fn run_time(&self, box_ns: u64, fallback_ns: u64) -> u64 {
        if self.shared {
            box_ns.saturating_sub(self.epoch_ns)
        } else {
            fallback_ns
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn measurement(k: f64) -> Measurement {
        Measurement {
            offset_a_m: [k, 2.0 * k, -k, 0.5],
            offset_b_m: [k + 1e-6, 2.0 * k, -k, 0.5],
            yaw_rate_radps: [0.01 * k, -0.02],
            speed_mps: 20.8,
            position_m: 100.0 * k,
            valid: 0x7ff,
        }
    }

    fn bytes_of<P: Payload>(d: &Datagram<P>) -> Vec<u8> {
        let mut buf = [0u8; MAX_LEN];
        let n = encode(d, &mut buf);
        buf[..n].to_vec()
    }

    #[test]
    fn every_kind_round_trips() {
        let m = Datagram {
            seq: 7,
            sent_ns: 11,
            sample_ns: 13,
            payload: measurement(0.003),
        };
        assert_eq!(decode::<Measurement>(&bytes_of(&m)), Ok(m));
        let d = Datagram {
            seq: 1,
            sent_ns: 2,
            sample_ns: 3,
            payload: Demand {
                force_n: [1.0, -2.0, 3.5, 0.0],
                permit: [1, 1, 0, 0],
            },
        };
        assert_eq!(decode::<Demand>(&bytes_of(&d)), Ok(d));
        let f = Datagram {
            seq: u64::MAX,
            sent_ns: 0,
            sample_ns: 9,
            payload: Feedback {
                stroke_m: [0.01, -0.02, 0.0, 0.03],
                force_n: [100.0; 4],
            },
        };
        assert_eq!(decode::<Feedback>(&bytes_of(&f)), Ok(f));
        // A demand is not a measurement.
        assert_eq!(decode::<Measurement>(&bytes_of(&d)), Err(Reject::Length));
    }

    #[test]
    fn every_single_bit_flip_and_every_truncation_is_rejected() {
        let m = Datagram {
            seq: 42,
            sent_ns: 1_000,
            sample_ns: 2_000,
            payload: measurement(0.004),
        };
        let good = bytes_of(&m);
        for i in 0..good.len() {
            for bit in 0..8 {
                let mut b = good.clone();
                b[i] ^= 1 << bit;
                assert!(decode::<Measurement>(&b).is_err(), "byte {i} bit {bit}");
            }
        }
        for n in 0..good.len() {
            assert!(decode::<Measurement>(&good[..n]).is_err(), "cut at {n}");
        }
        let mut long = good.clone();
        long.push(0);
        assert_eq!(decode::<Measurement>(&long), Err(Reject::Length));
    }

    proptest! {
        #[test]
        fn decoding_arbitrary_bytes_never_panics(b in proptest::collection::vec(any::<u8>(), 0..300)) {
            let _ = decode::<Measurement>(&b);
            let _ = decode::<Demand>(&b);
            let _ = decode::<Feedback>(&b);
        }

        #[test]
        fn a_damaged_header_with_a_valid_crc_is_still_checked(kind in any::<u8>(), version in any::<u8>()) {
            // A sender that computes the CRC over a wrong header: the
            // header checks catch what the CRC cannot.
            let d = Datagram { seq: 1, sent_ns: 0, sample_ns: 0, payload: Demand::default() };
            let mut b = bytes_of(&d);
            b[4] = version;
            b[5] = kind;
            let n = b.len() - CRC_LEN;
            let crc = crc32fast::hash(&b[..n]).to_le_bytes();
            b[n..].copy_from_slice(&crc);
            let ok = decode::<Demand>(&b).is_ok();
            prop_assert_eq!(ok, version == VERSION && kind == Kind::Demand as u8);
        }
    }

    fn loopback() -> SocketAddr {
        "127.0.0.1:0".parse().unwrap()
    }

    /// Polls until `n` datagrams have been read (the kernel delivers
    /// loopback datagrams at once, but a poll may come first).
    fn poll_all(link: &mut Link<Measurement, Demand>, n: u64) -> Vec<Datagram<Measurement>> {
        let mut got = Vec::new();
        for _ in 0..10_000 {
            if let Some(d) = link.poll(0) {
                got.push(d);
            }
            if link.counters().received >= n {
                break;
            }
            std::thread::yield_now();
        }
        got
    }

    /// A proxy between box and endpoint that corrupts, duplicates,
    /// reorders and drops datagrams: each is counted for what it is, and
    /// only intact, new datagrams are handed on.
    #[test]
    fn a_lossy_link_counts_every_bad_datagram_and_applies_none() {
        let boxside = UdpSocket::bind(loopback()).unwrap();
        let mut link: Link<Measurement, Demand> =
            Link::bind(loopback(), boxside.local_addr().unwrap(), 0).unwrap();
        let to = link.local_addr().unwrap();
        let wire = |seq: u64| {
            bytes_of(&Datagram {
                seq,
                sent_ns: 0,
                sample_ns: seq,
                payload: measurement(seq as f64 * 1e-4),
            })
        };
        // One at a time, each read before the next, so the order on the
        // wire is the order of reading.
        let step = |b: &[u8], link: &mut Link<Measurement, Demand>| {
            let before = link.counters().received;
            boxside.send_to(b, to).unwrap();
            poll_all(link, before + 1)
        };
        let mut applied = Vec::new();
        applied.extend(step(&wire(1), &mut link));
        applied.extend(step(&wire(2), &mut link));
        let mut corrupt = wire(3);
        corrupt[40] ^= 0x10;
        applied.extend(step(&corrupt, &mut link)); // damaged: CRC
        applied.extend(step(&wire(3), &mut link)); // then intact
        applied.extend(step(&wire(3), &mut link)); // duplicate
        applied.extend(step(&wire(5), &mut link)); // 4 lost
        applied.extend(step(&wire(4), &mut link)); // 4 late: reordered
        applied.extend(step(&wire(6)[..50], &mut link)); // truncated
        let mut other = wire(6);
        other[0] = b'X';
        applied.extend(step(&other, &mut link)); // not ours
        applied.extend(step(&wire(6), &mut link));
        // From someone else than the peer.
        let stranger = UdpSocket::bind(loopback()).unwrap();
        let before = link.counters().received;
        stranger.send_to(&wire(7), to).unwrap();
        applied.extend(poll_all(&mut link, before + 1));

        let seqs: Vec<u64> = applied.iter().map(|d| d.seq).collect();
        assert_eq!(seqs, vec![1, 2, 3, 5, 6], "only intact, new datagrams");
        assert_eq!(applied[3].payload, measurement(5e-4));
        let c = link.counters();
        assert_eq!(c.received, 11);
        assert_eq!(c.accepted, 5);
        assert_eq!(c.bad_crc, 1);
        assert_eq!(c.out_of_order, 2, "the duplicate and the late one");
        assert_eq!(c.lost, 1, "4 never came in order");
        assert_eq!(c.bad_length, 1);
        assert_eq!(c.bad_magic, 1);
        assert_eq!(c.bad_sender, 1);

        // And the other way: demands reach the box intact.
        link.send(
            &Demand {
                force_n: [5.0; 4],
                permit: [1; 4],
            },
            10,
            20,
        );
        let mut buf = [0u8; MAX_LEN];
        boxside
            .set_read_timeout(Some(std::time::Duration::from_secs(5)))
            .unwrap();
        let (n, from) = boxside.recv_from(&mut buf).unwrap();
        assert_eq!(from, to);
        let d = decode::<Demand>(&buf[..n]).unwrap();
        assert_eq!((d.seq, d.sample_ns, d.sent_ns), (1, 10, 20));
        assert_eq!(d.payload.permit, [1; 4]);
    }

    #[test]
    fn a_datagram_older_than_the_age_limit_is_dropped() {
        let boxside = UdpSocket::bind(loopback()).unwrap();
        let mut link: Link<Measurement, Demand> =
            Link::bind(loopback(), boxside.local_addr().unwrap(), 20_000_000).unwrap();
        let to = link.local_addr().unwrap();
        let d = |seq, sent_ns| {
            bytes_of(&Datagram {
                seq,
                sent_ns,
                sample_ns: 0,
                payload: measurement(0.0),
            })
        };
        boxside.send_to(&d(1, 100_000_000), to).unwrap();
        boxside.send_to(&d(2, 75_000_000), to).unwrap();
        let mut got = Vec::new();
        for _ in 0..10_000 {
            if let Some(x) = link.poll(100_000_000) {
                got.push(x.seq);
            }
            if link.counters().received >= 2 {
                break;
            }
            std::thread::yield_now();
        }
        assert_eq!(got, vec![1]);
        assert_eq!(link.counters().too_old, 1);
        assert_eq!(link.counters().lost, 0, "a datagram too old was not lost");
    }
}
