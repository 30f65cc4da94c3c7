//! Recordings of runs: the MCAP format and the launcher's recorder are
//! the [`tape`] crate; here is the simulation runs' recorder, [`SimTap`],
//! which records through the graph's hooks.

use rt_core::msg::{ActuatorState, Permit, SensorFrame};
use std::path::Path;
use tape::TapeWriter;
pub use tape::{
    parse, read, wall_clock_ns, Channel, LaunchRecorder, RecordStats, RecorderOutputs, Tape, FILE,
};

/// A simulation run's recorder: wraps the run's hooks, keeps every new
/// sample of every topic as the run goes (by sequence number), and writes
/// them once the run is over.
pub struct SimTap<'a, H: crate::simrun::Hooks> {
    inner: &'a mut H,
    last: [u64; 5],
    tape: Tape,
}

impl<'a, H: crate::simrun::Hooks> SimTap<'a, H> {
    /// Records around `inner`.
    pub fn new(inner: &'a mut H) -> Self {
        Self {
            inner,
            last: [0; 5],
            tape: Tape::default(),
        }
    }

    /// The hooks it wraps (a run that records nothing).
    pub fn inner_mut(&mut self) -> &mut H {
        self.inner
    }

    /// Writes what was recorded to `path`, with the run's `config` (TOML);
    /// simulated time counts from the Unix epoch plus `wall_zero_ns`.
    pub fn write(&self, path: &Path, config: &str, wall_zero_ns: u64) -> anyhow::Result<usize> {
        let mut w = TapeWriter::create(path, config, wall_zero_ns)?;
        // In stamp order across topics, as a viewer plays them.
        let t = &self.tape;
        let mut all: Vec<(u64, usize, usize)> = Vec::with_capacity(t.len());
        all.extend(
            t.truth
                .iter()
                .enumerate()
                .map(|(i, x)| (x.header.stamp_ns, 0, i)),
        );
        all.extend(
            t.frames
                .iter()
                .enumerate()
                .map(|(i, x)| (x.header.stamp_ns, 1, i)),
        );
        all.extend(
            t.commands
                .iter()
                .enumerate()
                .map(|(i, x)| (x.header.stamp_ns, 2, i)),
        );
        all.extend(
            t.permits
                .iter()
                .enumerate()
                .map(|(i, x)| (x.header.stamp_ns, 3, i)),
        );
        all.extend(
            t.states
                .iter()
                .enumerate()
                .map(|(i, x)| (x.header.stamp_ns, 4, i)),
        );
        all.sort_by_key(|&(stamp, ch, _)| (stamp, ch));
        for (stamp, ch, i) in all {
            match ch {
                0 => w.write(Channel::Truth, stamp, &t.truth[i])?,
                1 => w.write(Channel::Frame, stamp, &t.frames[i])?,
                2 => w.write(Channel::Command, stamp, &t.commands[i])?,
                3 => w.write(Channel::Permit, stamp, &t.permits[i])?,
                _ => w.write(Channel::State, stamp, &t.states[i])?,
            }
        }
        w.finish()?;
        Ok(t.len())
    }
}

impl<H: crate::simrun::Hooks> crate::simrun::Hooks for SimTap<'_, H> {
    fn on_frame(&mut self, tick: u64, frame: &mut SensorFrame) {
        self.inner.on_frame(tick, frame);
    }
    fn keep_frame(&mut self, tick: u64) -> bool {
        self.inner.keep_frame(tick)
    }
    fn runs(&self, tick: u64, kind: rt_core::NodeKind) -> bool {
        self.inner.runs(tick, kind)
    }
    fn on_actuator_state(&mut self, tick: u64, state: &mut ActuatorState) {
        self.inner.on_actuator_state(tick, state);
    }
    fn before_tick(&mut self, tick: u64, plant: &mut plant::Plant) {
        self.inner.before_tick(tick, plant);
    }
    fn applied(&mut self, tick: u64, forces_n: &[f64; rt_core::msg::WHEELSETS]) {
        self.inner.applied(tick, forces_n);
    }
    fn observe(&mut self, tick: u64, s: &crate::simrun::Samples) {
        self.inner.observe(tick, s);
        fn keep<T: rt_core::msg::Stamped + Copy>(last: &mut u64, x: Option<T>, to: &mut Vec<T>) {
            if let Some(x) = x {
                let seq = x.header().seq;
                if seq != *last {
                    *last = seq;
                    to.push(x);
                }
            }
        }
        let t = &mut self.tape;
        keep(&mut self.last[0], s.truth, &mut t.truth);
        keep(&mut self.last[1], s.frame, &mut t.frames);
        keep(&mut self.last[2], s.command, &mut t.commands);
        keep(&mut self.last[3], s.permit, &mut t.permits);
        keep(&mut self.last[4], s.state, &mut t.states);
    }
    fn after_tick(
        &mut self,
        tick: u64,
        permit: Option<&Permit>,
        actuators: Option<&ActuatorState>,
    ) {
        self.inner.after_tick(tick, permit, actuators);
    }
}

/// A simulation played to the live view (`sim --live`): wraps the run's
/// hooks, hands every new sample of every topic to the view as the run
/// goes, and paces the run to `speed` times real time. Without a view it
/// only passes the hooks through.
pub struct LivePlay<'a, H: crate::simrun::Hooks> {
    inner: &'a mut H,
    feed: Option<tape::live::LiveFeed>,
    last: [u64; 5],
    /// Wall ns per tick (tick length over speed).
    wall_per_tick_ns: f64,
    start_ns: Option<u64>,
}

impl<'a, H: crate::simrun::Hooks> LivePlay<'a, H> {
    /// Plays around `inner` to `feed` (none: no view, no pacing) at `speed`
    /// times real time, ticks of `tick_ns`.
    pub fn new(
        inner: &'a mut H,
        feed: Option<tape::live::LiveFeed>,
        speed: f64,
        tick_ns: u64,
    ) -> Self {
        Self {
            inner,
            feed,
            last: [0; 5],
            wall_per_tick_ns: tick_ns as f64 / speed,
            start_ns: None,
        }
    }

    /// Lets go of the view (the run is over).
    pub fn close(&mut self) {
        self.feed = None;
    }
}

impl<H: crate::simrun::Hooks> crate::simrun::Hooks for LivePlay<'_, H> {
    fn on_frame(&mut self, tick: u64, frame: &mut SensorFrame) {
        self.inner.on_frame(tick, frame);
    }
    fn keep_frame(&mut self, tick: u64) -> bool {
        self.inner.keep_frame(tick)
    }
    fn runs(&self, tick: u64, kind: rt_core::NodeKind) -> bool {
        self.inner.runs(tick, kind)
    }
    fn on_actuator_state(&mut self, tick: u64, state: &mut ActuatorState) {
        self.inner.on_actuator_state(tick, state);
    }
    fn before_tick(&mut self, tick: u64, plant: &mut plant::Plant) {
        self.inner.before_tick(tick, plant);
    }
    fn applied(&mut self, tick: u64, forces_n: &[f64; rt_core::msg::WHEELSETS]) {
        self.inner.applied(tick, forces_n);
    }
    fn observe(&mut self, tick: u64, s: &crate::simrun::Samples) {
        self.inner.observe(tick, s);
        let Some(feed) = &self.feed else {
            return;
        };
        fn give<T>(feed: &tape::live::LiveFeed, last: &mut u64, ch: Channel, x: Option<T>)
        where
            T: rt_core::msg::Stamped + serde::Serialize + Copy + 'static,
        {
            if let Some(x) = x {
                let seq = x.header().seq;
                if seq != *last {
                    *last = seq;
                    feed.sample(ch, &x);
                }
            }
        }
        let l = &mut self.last;
        give(feed, &mut l[0], Channel::Truth, s.truth);
        give(feed, &mut l[1], Channel::Frame, s.frame);
        give(feed, &mut l[2], Channel::Command, s.command);
        give(feed, &mut l[3], Channel::Permit, s.permit);
        give(feed, &mut l[4], Channel::State, s.state);
    }
    fn after_tick(
        &mut self,
        tick: u64,
        permit: Option<&Permit>,
        actuators: Option<&ActuatorState>,
    ) {
        self.inner.after_tick(tick, permit, actuators);
        if self.feed.is_none() {
            return;
        }
        // Paced on the monotonic clock: a played simulation is a viewer's
        // job, not a node's 1 kHz loop.
        let now = rt_core::exec::clock::monotonic_ns();
        let start = *self.start_ns.get_or_insert(now);
        let due = start + ((tick + 1) as f64 * self.wall_per_tick_ns) as u64;
        if due > now + 1_000_000 {
            rt_core::exec::clock::sleep_until(due);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A short recording of a real simulation run, in memory.
    fn small_recording() -> (Vec<u8>, Tape) {
        let mut cfg = crate::config::Config::baseline();
        cfg.run.duration_s = 1.0;
        cfg.run.window_s = [0.0, 1.0];
        let mut hooks = crate::simrun::NoHooks;
        let mut tap = SimTap::new(&mut hooks);
        crate::simrun::run_with(&cfg, plant::Variant::Active, &mut tap);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(FILE);
        tap.write(&path, &cfg.to_toml(), 1_700_000_000_000_000_000)
            .unwrap();
        (std::fs::read(&path).unwrap(), tap.tape.clone())
    }

    #[test]
    fn a_recording_reads_back_exactly_with_its_config() {
        let (bytes, recorded) = small_recording();
        let back = parse(&bytes, "test").unwrap();
        assert!(back.truncated.is_none(), "{:?}", back.truncated);
        assert_eq!(back.frames, recorded.frames);
        assert_eq!(back.commands, recorded.commands);
        assert_eq!(back.permits, recorded.permits);
        assert_eq!(back.states, recorded.states);
        assert_eq!(back.truth, recorded.truth);
        assert_eq!(back.frames.len(), 1000);
        let cfg = crate::config::Config::parse(back.config.as_deref().unwrap(), "x".as_ref());
        assert_eq!(cfg.unwrap().run.duration_s, 1.0);
    }

    #[test]
    fn a_truncated_recording_reads_up_to_its_last_complete_chunk() {
        let (bytes, recorded) = small_recording();
        // Without its last byte (the end magic) nothing is lost.
        let t = parse(&bytes[..bytes.len() - 1], "cut").unwrap();
        assert_eq!(t.frames, recorded.frames);
        let mut last = usize::MAX;
        // Cut the file shorter and shorter: each prefix reads, says it is
        // truncated, and holds a prefix of the recorded frames.
        for keep in [bytes.len() * 3 / 4, bytes.len() / 2, bytes.len() / 4] {
            let t = parse(&bytes[..keep], "cut").unwrap();
            assert!(t.truncated.is_some(), "cut at {keep}");
            assert!(t.frames.len() <= last, "cut at {keep}");
            assert_eq!(
                t.frames[..],
                recorded.frames[..t.frames.len()],
                "cut at {keep}"
            );
            last = t.frames.len();
        }
        assert!(last > 0, "a quarter of the file still holds frames");
    }

    #[test]
    fn bytes_that_are_not_a_recording_are_an_error_naming_the_file() {
        let e = parse(b"hello", "x.mcap").unwrap_err().to_string();
        assert!(
            e.contains("x.mcap") && e.contains("not an MCAP file"),
            "{e}"
        );
        let e = read(Path::new("/nonexistent/r.mcap")).unwrap_err();
        assert!(format!("{e:#}").contains("/nonexistent/r.mcap"), "{e:#}");
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// Arbitrary bytes behind the magic: an error or a tape, never a
        /// panic.
        #[test]
        fn the_reader_never_panics_on_arbitrary_bytes(tail in proptest::collection::vec(any::<u8>(), 0..2048)) {
            let mut bytes = mcap::MAGIC.to_vec();
            bytes.extend_from_slice(&tail);
            let _ = parse(&bytes, "fuzz");
            let _ = parse(&tail, "fuzz");
        }

        /// A real recording with bytes changed anywhere: never a panic.
        #[test]
        fn the_reader_never_panics_on_a_damaged_recording(
            flips in proptest::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..16),
            cut in any::<prop::sample::Index>(),
        ) {
            let (bytes, _) = RECORDING.with(|r| r.clone());
            let mut b = bytes.clone();
            for (at, v) in flips {
                let i = at.index(b.len());
                b[i] ^= v | 1;
            }
            let _ = parse(&b, "fuzz");
            let _ = parse(&b[..cut.index(b.len())], "fuzz");
        }
    }

    thread_local! {
        static RECORDING: (Vec<u8>, Tape) = small_recording();
    }
}
