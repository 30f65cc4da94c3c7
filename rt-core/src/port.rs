//! Ports: how a node sends and receives samples, whatever the transport.
//!
//! A node is written against [`Publisher`] and [`Subscriber`]; simulation
//! mode hands it the in-process [`LocalPublisher`]/[`LocalSubscriber`] made by
//! [`local_topic`], process mode hands it iceoryx2 ports. Only message types
//! (see [`crate::msg`]) travel through ports.

use std::cell::RefCell;
use std::fmt;
use std::rc::Rc;

/// Why a sample could not be sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SendError {
    /// The transport had no sample memory to loan.
    OutOfSamples,
    /// The transport refused the sample for another reason.
    Transport,
}

impl fmt::Display for SendError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SendError::OutOfSamples => write!(f, "no sample memory left to loan"),
            SendError::Transport => write!(f, "the transport refused the sample"),
        }
    }
}

impl std::error::Error for SendError {}

/// The sending end of a topic.
///
/// Contract: `send` never blocks and never allocates once the port exists.
pub trait Publisher<T: Copy> {
    /// Publishes one sample to every subscriber of the topic.
    fn send(&mut self, sample: &T) -> Result<(), SendError>;
}

/// The receiving end of a topic.
///
/// Contract: `latest` never blocks and never allocates; it returns the newest
/// sample published since the previous call, or `None` if nothing new came.
/// Older unread samples are dropped; the header's sequence number tells how
/// many.
pub trait Subscriber<T: Copy> {
    /// The newest sample not seen before, if any.
    fn latest(&mut self) -> Option<T>;

    /// Every sample not seen before, oldest first, all but the newest to
    /// `older` and the newest returned: for a reader that must look at
    /// every sample (the supervisor), not only the newest. A transport that
    /// keeps only the newest has no older ones.
    fn drain(&mut self, _older: &mut dyn FnMut(T)) -> Option<T> {
        self.latest()
    }
}

impl<T: Copy, P: Publisher<T> + ?Sized> Publisher<T> for Box<P> {
    fn send(&mut self, sample: &T) -> Result<(), SendError> {
        (**self).send(sample)
    }
}

impl<T: Copy, S: Subscriber<T> + ?Sized> Subscriber<T> for Box<S> {
    fn latest(&mut self) -> Option<T> {
        (**self).latest()
    }

    fn drain(&mut self, older: &mut dyn FnMut(T)) -> Option<T> {
        (**self).drain(older)
    }
}

#[derive(Debug)]
struct Slot<T> {
    sample: Option<T>,
    version: u64,
}

/// The in-process publisher of simulation mode.
#[derive(Debug)]
pub struct LocalPublisher<T> {
    slot: Rc<RefCell<Slot<T>>>,
}

/// The in-process subscriber of simulation mode.
#[derive(Debug)]
pub struct LocalSubscriber<T> {
    slot: Rc<RefCell<Slot<T>>>,
    seen: u64,
}

impl<T> Clone for LocalSubscriber<T> {
    fn clone(&self) -> Self {
        Self {
            slot: Rc::clone(&self.slot),
            seen: self.seen,
        }
    }
}

/// Makes an in-process topic: one publisher, and subscribers cloned from the
/// one returned. Single-threaded by construction (`Rc`), which is all
/// simulation mode needs.
pub fn local_topic<T: Copy>() -> (LocalPublisher<T>, LocalSubscriber<T>) {
    let slot = Rc::new(RefCell::new(Slot {
        sample: None,
        version: 0,
    }));
    (
        LocalPublisher {
            slot: Rc::clone(&slot),
        },
        LocalSubscriber { slot, seen: 0 },
    )
}

impl<T: Copy> Publisher<T> for LocalPublisher<T> {
    fn send(&mut self, sample: &T) -> Result<(), SendError> {
        let mut slot = self.slot.borrow_mut();
        slot.sample = Some(*sample);
        slot.version += 1;
        Ok(())
    }
}

impl<T: Copy> Subscriber<T> for LocalSubscriber<T> {
    fn latest(&mut self) -> Option<T> {
        let slot = self.slot.borrow();
        if slot.version == self.seen {
            return None;
        }
        self.seen = slot.version;
        slot.sample
    }
}

impl<T: Copy> LocalSubscriber<T> {
    /// The newest sample ever published, whether seen or not; for recorders
    /// that observe a topic without consuming it.
    pub fn peek(&self) -> Option<T> {
        self.slot.borrow().sample
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subscriber_sees_each_new_sample_once_and_only_the_newest() {
        let (mut tx, mut rx) = local_topic::<u32>();
        let mut rx2 = rx.clone();
        assert_eq!(rx.latest(), None);
        tx.send(&1).unwrap();
        tx.send(&2).unwrap();
        assert_eq!(rx.latest(), Some(2));
        assert_eq!(rx.latest(), None);
        assert_eq!(rx2.latest(), Some(2));
        tx.send(&3).unwrap();
        assert_eq!(rx.latest(), Some(3));
        assert_eq!(rx2.peek(), Some(3));
        assert_eq!(rx2.latest(), Some(3));
    }
}
