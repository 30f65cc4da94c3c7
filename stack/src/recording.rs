//! Recordings of runs: the MCAP format and the launcher's recorder are
//! the [`tape`] crate; here is the simulation runs' tap, [`SimTap`],
//! which records, and plays to the live view, through the graph's hooks.

use rt_core::msg::{ActuatorState, Permit, SensorFrame};
use std::path::Path;
use tape::TapeWriter;
pub use tape::{
    parse, read, wall_clock_ns, Channel, LaunchRecorder, RecordStats, RecorderOutputs, Tape, FILE,
};

/// A simulation run's tap: wraps the run's hooks, finds every new sample
/// of every topic as the run goes (by sequence number), keeps it for the
/// recording written once the run is over, and, with a live view
/// ([`SimTap::with_live`], `sim --live`), hands it to the view and paces
/// the run to real time.
pub struct SimTap<'a, H: crate::simrun::Hooks> {
    inner: &'a mut H,
    last: [u64; 5],
    record: bool,
    tape: Tape,
    play: Option<Play>,
}

/// A run played to the live view.
struct Play {
    feed: tape::live::LiveFeed,
    /// Wall ns per tick (tick length over speed).
    wall_per_tick_ns: f64,
    start_ns: Option<u64>,
}

impl<'a, H: crate::simrun::Hooks> SimTap<'a, H> {
    /// Records around `inner`.
    pub fn new(inner: &'a mut H) -> Self {
        Self {
            inner,
            last: [0; 5],
            record: true,
            tape: Tape::default(),
            play: None,
        }
    }

    /// Keeps nothing for a recording (`[recording] enabled = false`).
    pub fn without_recording(mut self) -> Self {
        self.record = false;
        self
    }

    /// Also plays the run to `feed` at `speed` times real time, ticks of
    /// `tick_ns`.
    pub fn with_live(mut self, feed: tape::live::LiveFeed, speed: f64, tick_ns: u64) -> Self {
        self.play = Some(Play {
            feed,
            wall_per_tick_ns: tick_ns as f64 / speed,
            start_ns: None,
        });
        self
    }

    /// Lets go of the live view (the run is over).
    pub fn close_live(&mut self) {
        self.play = None;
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
    fn on_command(&mut self, tick: u64, command: &mut rt_core::msg::ControlCommand) {
        self.inner.on_command(tick, command);
    }
    fn on_permit(&mut self, tick: u64, permit: &mut rt_core::msg::Permit) {
        self.inner.on_permit(tick, permit);
    }
    fn before_tick(&mut self, tick: u64, plant: &mut plant::Plant) {
        self.inner.before_tick(tick, plant);
    }
    fn applied(&mut self, tick: u64, forces_n: &[f64; rt_core::msg::WHEELSETS]) {
        self.inner.applied(tick, forces_n);
    }
    fn observe(&mut self, tick: u64, s: &crate::simrun::Samples) {
        self.inner.observe(tick, s);
        fn keep<T>(
            last: &mut u64,
            x: Option<T>,
            ch: Channel,
            to: Option<&mut Vec<T>>,
            play: Option<&Play>,
        ) where
            T: rt_core::msg::Stamped + serde::Serialize + Copy + 'static,
        {
            let Some(x) = x else {
                return;
            };
            let seq = x.header().seq;
            if seq == *last {
                return;
            }
            *last = seq;
            if let Some(to) = to {
                to.push(x);
            }
            if let Some(p) = play {
                p.feed.sample(ch, &x);
            }
        }
        let (l, t, p) = (&mut self.last, &mut self.tape, self.play.as_ref());
        let r = self.record;
        keep(
            &mut l[0],
            s.truth,
            Channel::Truth,
            r.then_some(&mut t.truth),
            p,
        );
        keep(
            &mut l[1],
            s.frame,
            Channel::Frame,
            r.then_some(&mut t.frames),
            p,
        );
        keep(
            &mut l[2],
            s.command,
            Channel::Command,
            r.then_some(&mut t.commands),
            p,
        );
        keep(
            &mut l[3],
            s.permit,
            Channel::Permit,
            r.then_some(&mut t.permits),
            p,
        );
        keep(
            &mut l[4],
            s.state,
            Channel::State,
            r.then_some(&mut t.states),
            p,
        );
    }
    fn after_tick(
        &mut self,
        tick: u64,
        permit: Option<&Permit>,
        actuators: Option<&ActuatorState>,
    ) {
        self.inner.after_tick(tick, permit, actuators);
        let Some(play) = &mut self.play else {
            return;
        };
        // Paced on the monotonic clock: a played simulation is a viewer's
        // job, not a node's 1 kHz loop.
        let now = rt_core::exec::clock::monotonic_ns();
        let start = *play.start_ns.get_or_insert(now);
        let due = start + ((tick + 1) as f64 * play.wall_per_tick_ns) as u64;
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
