//! Port wrappers of the real-time runtime: a subscriber that measures the
//! samples it hands over, ports that time each of their iceoryx2 calls,
//! and a subscriber shared by a loop and its node.

use super::timing::{Metric, Probe};
use crate::ipc::{IpcSubscriber, ZeroCopySend};
use crate::msg::Stamped;
use crate::port::{Publisher, SendError, Subscriber};
use std::cell::{Cell, RefCell};
use std::fmt::Debug;
use std::rc::Rc;

/// What a [`Timed`] subscriber measures at each new sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Measure {
    /// The hop: now minus the publisher's stamp.
    pub hop: bool,
    /// The end-to-end age: now minus the sensor origin.
    pub end_to_end: bool,
}

/// An iceoryx2 subscriber that measures, at each new sample, its hop and
/// its end-to-end age against the step's time (see
/// [`super::Executor::now_cell`]).
pub struct Timed<T: Debug + ZeroCopySend + 'static> {
    inner: IpcSubscriber<T>,
    now: Rc<Cell<u64>>,
    probe: Probe,
    measure: Measure,
}

impl<T: Debug + ZeroCopySend + 'static> Timed<T> {
    /// `inner`, measured with `probe` against `now`.
    pub fn new(
        inner: IpcSubscriber<T>,
        now: Rc<Cell<u64>>,
        probe: Probe,
        measure: Measure,
    ) -> Self {
        Self {
            inner,
            now,
            probe,
            measure,
        }
    }

    /// Samples the subscriber never received.
    pub fn lost_samples(&self) -> u64 {
        self.inner.lost_samples()
    }
}

impl<T> Subscriber<T> for Timed<T>
where
    T: Debug + ZeroCopySend + Copy + Stamped + 'static,
{
    fn latest(&mut self) -> Option<T> {
        self.drain(&mut |_| {})
    }

    fn drain(&mut self, older: &mut dyn FnMut(T)) -> Option<T> {
        let v = timed_drain(&mut self.inner, &self.probe, older)?;
        let now = self.now.get();
        if self.measure.hop {
            self.probe
                .record(Metric::Hop, now.saturating_sub(v.header().stamp_ns));
        }
        if self.measure.end_to_end && v.header().origin_ns != 0 {
            self.probe
                .record(Metric::EndToEnd, now.saturating_sub(v.header().origin_ns));
        }
        Some(v)
    }
}

/// A port whose every call is timed into the node's histograms: a
/// subscriber's drains as [`Metric::Receive`], a publisher's sends as
/// [`Metric::Send`] (see [`Probe::time`]).
pub struct CallTimed<P> {
    inner: P,
    probe: Probe,
}

impl<P> CallTimed<P> {
    /// `inner`, timed with `probe`.
    pub fn new(inner: P, probe: Probe) -> Self {
        Self { inner, probe }
    }
}

/// A drain of `inner`, timed as one receive call. The time includes what
/// `older` does with the samples before the newest (nothing, on a loop
/// that keeps up: one sample per step).
fn timed_drain<T: Copy, S: Subscriber<T>>(
    inner: &mut S,
    probe: &Probe,
    older: &mut dyn FnMut(T),
) -> Option<T> {
    probe.time(Metric::Receive, || inner.drain(older))
}

impl<T: Copy, S: Subscriber<T>> Subscriber<T> for CallTimed<S> {
    fn latest(&mut self) -> Option<T> {
        self.drain(&mut |_| {})
    }

    fn drain(&mut self, older: &mut dyn FnMut(T)) -> Option<T> {
        timed_drain(&mut self.inner, &self.probe, older)
    }
}

impl<T: Copy, P: Publisher<T>> Publisher<T> for CallTimed<P> {
    fn send(&mut self, sample: &T) -> Result<(), SendError> {
        self.probe.time(Metric::Send, || self.inner.send(sample))
    }
}

/// A subscriber shared by a loop and the node it drives (both read it, one
/// at a time, on the one thread): the node takes the samples, the loop
/// reads the lost-sample count.
pub struct Shared<S>(Rc<RefCell<S>>);

impl<S> Shared<S> {
    /// Shares `inner`.
    pub fn new(inner: S) -> Self {
        Self(Rc::new(RefCell::new(inner)))
    }
}

impl<T: Debug + ZeroCopySend + 'static> Shared<Timed<T>> {
    /// Samples the subscriber never received.
    pub fn lost_samples(&self) -> u64 {
        self.0.borrow().lost_samples()
    }
}

impl<S> Clone for Shared<S> {
    fn clone(&self) -> Self {
        Self(Rc::clone(&self.0))
    }
}

impl<T: Copy, S: Subscriber<T>> Subscriber<T> for Shared<S> {
    fn latest(&mut self) -> Option<T> {
        self.0.borrow_mut().latest()
    }

    fn drain(&mut self, older: &mut dyn FnMut(T)) -> Option<T> {
        self.0.borrow_mut().drain(older)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ipc::IpcNode;
    use crate::msg::SensorFrame;
    use crate::port::Publisher;

    /// Each drain is one receive call, empty or not, and each send one
    /// send call; the wrapped port works as before.
    #[test]
    fn every_call_of_a_call_timed_port_is_one_value_of_its_metric() {
        use crate::port::local_topic;
        let recorder = super::super::timing::Histograms::start().unwrap();
        let (tx, rx) = local_topic::<u32>();
        let mut tx = CallTimed::new(tx, recorder.probe());
        let mut rx = CallTimed::new(rx, recorder.probe());
        tx.send(&7).unwrap();
        tx.send(&8).unwrap();
        assert_eq!(rx.latest(), Some(8));
        assert_eq!(rx.latest(), None);
        assert_eq!(rx.drain(&mut |_| {}), None);
        let drained = recorder.finish();
        let count = |name: &str| {
            drained
                .histograms
                .iter()
                .find(|(n, _)| *n == name)
                .map(|(_, h)| h.len())
        };
        assert_eq!(count("ipc-receive"), Some(3));
        assert_eq!(count("ipc-send"), Some(2));
        assert_eq!(count("hop"), None, "nothing else is recorded");
        assert_eq!(drained.dropped, 0);
    }

    /// The supervisor must see every frame, so the wrappers around its
    /// subscriber pass the whole drain on, not only the newest sample.
    #[test]
    fn the_timing_and_sharing_wrappers_hand_over_every_sample() {
        let prefix = format!("rswrap{}_", std::process::id());
        {
            let ipc = IpcNode::new("wrap", &prefix).unwrap();
            let mut tx = ipc.publisher::<SensorFrame>("sensors/frame").unwrap();
            let recorder = super::super::timing::Histograms::start().unwrap();
            let timed = Timed::new(
                ipc.subscriber::<SensorFrame>("sensors/frame").unwrap(),
                Rc::new(Cell::new(0)),
                recorder.probe(),
                Measure {
                    hop: true,
                    end_to_end: false,
                },
            );
            let mut rx = Shared::new(timed);
            for seq in 1..=3 {
                let mut f = SensorFrame::default();
                f.header.seq = seq;
                tx.send(&f).unwrap();
            }
            let mut older = Vec::new();
            let newest = rx.drain(&mut |f| older.push(f.header.seq));
            assert_eq!((older, newest.map(|f| f.header.seq)), (vec![1, 2], Some(3)));
            assert_eq!(rx.lost_samples(), 0);
            let _ = recorder.finish();
        }
        crate::ipc::remove_domain_leftovers(&prefix).unwrap();
    }
}
