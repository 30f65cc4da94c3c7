//! The replay backend: the sensor frames of a recording, played at their
//! original timing.

use crate::backend::Backend;
use rt_core::msg::SensorFrame;

/// Frame `i` goes out `stamp_i - stamp_0` after the first step, with its
/// recorded sequence number (commands then name the recorded frames) and
/// its recorded sample instant shifted by the same offset (so two frames a
/// late step sends together keep their recorded spacing). After the last
/// frame nothing comes, and the supervisor sees the frames go stale.
pub struct ReplayBackend {
    frames: Vec<SensorFrame>,
    next: usize,
    start_ns: Option<u64>,
}

impl ReplayBackend {
    /// Plays `frames` (in recorded order).
    pub fn new(frames: Vec<SensorFrame>) -> Self {
        Self {
            frames,
            next: 0,
            start_ns: None,
        }
    }

    /// Frames played so far.
    pub fn played(&self) -> usize {
        self.next
    }
}

impl Backend for ReplayBackend {
    fn acquire(&mut self, now_ns: u64, emit: &mut dyn FnMut(&SensorFrame)) {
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
            emit(&out);
            self.next += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SensorsNode;
    use rt_core::node::Node;
    use rt_core::port::{local_topic, Subscriber};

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
        let mut node = SensorsNode::new(ReplayBackend::new(frames), tx);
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
        assert_eq!(node.backend().played(), 3);
        node.step(200_000_000);
        assert_eq!(rx.latest(), None, "after the last, silence");
    }
}
