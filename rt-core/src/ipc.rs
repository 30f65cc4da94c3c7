//! Ports over iceoryx2 shared memory (`ipc::Service`), for process mode.
//!
//! Every service of one run shares a prefix (iceoryx2's `global.prefix`),
//! so two launches, or two tests, on one machine never see each other's
//! samples. Publishing loans a sample in shared memory, writes the value in
//! place and sends it; receiving drains the subscriber's buffer and keeps
//! the newest sample (the header's sequence number tells how many were
//! skipped).

use crate::msg::Stamped;
use crate::port::{Publisher, SendError, Subscriber};
use iceoryx2::node::NodeView as _;
/// The trait every IPC payload implements (re-exported for the generic code
/// of process mode).
pub use iceoryx2::prelude::ZeroCopySend;
use iceoryx2::prelude::*;
use std::fmt::Debug;

/// Why an iceoryx2 port could not be set up.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IpcError {
    /// What was being set up.
    pub what: String,
    /// What iceoryx2 said.
    pub detail: String,
}

impl std::fmt::Display for IpcError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "iceoryx2: cannot {}: {}", self.what, self.detail)
    }
}

impl std::error::Error for IpcError {}

fn err(what: impl Into<String>, e: impl Debug) -> IpcError {
    IpcError {
        what: what.into(),
        detail: format!("{e:?}"),
    }
}

fn config_for(prefix: &str) -> Result<iceoryx2::config::Config, IpcError> {
    let mut config = iceoryx2::config::Config::default();
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|e| err(format!("use prefix `{prefix}`"), e))?;
    Ok(config)
}

/// Removes what iceoryx2 keeps of a prefix after its last node is gone:
/// the domain's global management segment (a node counter that iceoryx2
/// deliberately leaves in /dev/shm), and the resources of nodes that died
/// without cleaning up. Returns whether anything was removed.
///
/// Call it only when no process of this prefix is running any more: the
/// launcher after it has reaped every child, a test after dropping its
/// nodes. Each run has its own prefix, so no other run is touched.
pub fn remove_domain_leftovers(prefix: &str) -> Result<bool, IpcError> {
    let config = config_for(prefix)?;
    // Dead nodes first (their services), then the domain's own segment.
    let mut dead = 0usize;
    let listed = Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                dead += 1;
            }
        }
        CallbackProgression::Continue
    });
    listed.map_err(|e| err(format!("list the nodes of `{prefix}`"), e))?;
    // SAFETY: the caller guarantees that no process uses this prefix (this
    // iceoryx2 domain) any more, which is the function's one precondition.
    #[allow(unsafe_code)]
    let removed = unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&config) };
    let removed =
        removed.map_err(|e| err(format!("remove the domain segment of `{prefix}`"), e))?;
    Ok(removed || dead > 0)
}

/// How many nodes of prefix `prefix` are alive (their process runs).
pub fn alive_nodes(prefix: &str) -> Result<usize, IpcError> {
    live_nodes(prefix).map(|v| v.len())
}

/// The nodes of prefix `prefix` that are alive: each one's name and the
/// pid of its process, as iceoryx2 recorded them (`?` and 0 where it
/// could not read them).
pub fn live_nodes(prefix: &str) -> Result<Vec<(String, i32)>, IpcError> {
    let config = config_for(prefix)?;
    let mut alive = Vec::new();
    Node::<ipc::Service>::list(&config, |state| {
        if let NodeState::Alive(view) = state {
            alive.push(view.details().as_ref().map_or(("?".into(), 0), |d| {
                (d.name().to_string(), d.process_id().value())
            }));
        }
        CallbackProgression::Continue
    })
    .map_err(|e| err(format!("list the nodes of `{prefix}`"), e))?;
    Ok(alive)
}

/// One process's iceoryx2 node, with the run's prefix.
pub struct IpcNode {
    node: Node<ipc::Service>,
}

impl IpcNode {
    /// A node named `name` among the services of prefix `prefix` (letters,
    /// digits, `_` and `-`; it becomes part of file names in /dev/shm).
    pub fn new(name: &str, prefix: &str) -> Result<Self, IpcError> {
        let config = config_for(prefix)?;
        let node_name =
            NodeName::new(name).map_err(|e| err(format!("use node name `{name}`"), e))?;
        // The process handles its own signals (a node must withdraw before
        // it exits); iceoryx2 must not install handlers of its own.
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| err(format!("create node `{name}`"), e))?;
        Ok(Self { node })
    }

    fn service<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
        IpcError,
    > {
        let name =
            ServiceName::new(topic).map_err(|e| err(format!("use service name `{topic}`"), e))?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .max_publishers(2)
            .max_subscribers(8)
            .subscriber_max_buffer_size(64)
            .history_size(0)
            .open_or_create()
            .map_err(|e| err(format!("open service `{topic}`"), e))
    }

    /// The publisher of `topic`.
    pub fn publisher<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
    ) -> Result<IpcPublisher<T>, IpcError> {
        let port = self
            .service::<T>(topic)?
            .publisher_builder()
            .create()
            .map_err(|e| err(format!("create publisher of `{topic}`"), e))?;
        Ok(IpcPublisher { port })
    }

    fn event_service(
        &self,
        topic: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, IpcError> {
        let name =
            ServiceName::new(topic).map_err(|e| err(format!("use event name `{topic}`"), e))?;
        self.node
            .service_builder(&name)
            .event()
            .max_notifiers(2)
            .max_listeners(8)
            .open_or_create()
            .map_err(|e| err(format!("open event service `{topic}`"), e))
    }

    /// The publisher of `topic`, which also wakes the listeners of the
    /// event service of the same name after every sample.
    pub fn notifying_publisher<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
    ) -> Result<NotifyingPublisher<T>, IpcError> {
        let publisher = self.publisher(topic)?;
        let notifier = self
            .event_service(topic)?
            .notifier_builder()
            .create()
            .map_err(|e| err(format!("create notifier of `{topic}`"), e))?;
        Ok(NotifyingPublisher {
            publisher,
            notifier,
        })
    }

    /// A listener on the event service of `topic`: wakes when its
    /// notifying publisher has sent.
    pub fn listener(&self, topic: &str) -> Result<IpcListener, IpcError> {
        let port = self
            .event_service(topic)?
            .listener_builder()
            .create()
            .map_err(|e| err(format!("create listener of `{topic}`"), e))?;
        Ok(IpcListener { port })
    }

    /// A subscriber of `topic`.
    pub fn subscriber<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        topic: &str,
    ) -> Result<IpcSubscriber<T>, IpcError> {
        let port = self
            .service::<T>(topic)?
            .subscriber_builder()
            .create()
            .map_err(|e| err(format!("create subscriber of `{topic}`"), e))?;
        Ok(IpcSubscriber {
            port,
            last_seq: 0,
            lost: 0,
        })
    }
}

static LOANS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

/// Samples this process has loaned from iceoryx2. iceoryx2 0.10 allocates
/// one small block on the heap for every loan (the sample's shared state,
/// `ChunkMutSharedState`), which its public API offers no way around; the
/// count lets a loop's allocations be told apart from that one.
pub fn loans() -> u64 {
    LOANS.load(std::sync::atomic::Ordering::Relaxed)
}

/// A publisher over iceoryx2.
pub struct IpcPublisher<T: Debug + ZeroCopySend + 'static> {
    port: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Publisher<T> for IpcPublisher<T> {
    fn send(&mut self, sample: &T) -> Result<(), SendError> {
        LOANS.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let slot = self
            .port
            .loan_uninit()
            .map_err(|_| SendError::OutOfSamples)?;
        slot.write_payload(*sample)
            .send()
            .map_err(|_| SendError::Transport)?;
        Ok(())
    }
}

/// A publisher that notifies the listeners of its topic after each sample.
pub struct NotifyingPublisher<T: Debug + ZeroCopySend + 'static> {
    publisher: IpcPublisher<T>,
    notifier: iceoryx2::port::notifier::Notifier<ipc::Service>,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> Publisher<T> for NotifyingPublisher<T> {
    fn send(&mut self, sample: &T) -> Result<(), SendError> {
        self.publisher.send(sample)?;
        // `notify` reports a missed deadline as an error although the
        // notification was delivered; only the sample's fate counts here,
        // and a listener that was not woken still finds the sample on its
        // own deadline.
        let _ = self.notifier.notify();
        Ok(())
    }
}

/// The waiting side of an event service.
pub struct IpcListener {
    port: iceoryx2::port::listener::Listener<ipc::Service>,
}

impl IpcListener {
    /// Blocks until a notification arrives or `timeout` has passed; takes
    /// every pending notification. Returns whether one arrived. An error of
    /// the wait (an interrupted call) reads as a timeout: the caller's
    /// deadline logic decides what silence means.
    ///
    /// iceoryx2 0.10 waits through `SO_RCVTIMEO`, in whole microseconds,
    /// and a zero `timeval` there means no timeout at all: a wait of less
    /// than 1 µs would block until the next notification, and forever once
    /// its notifier is dead (a node woken at its deadline, after the one it
    /// listens to was killed, never stepped again). So the timeout is
    /// rounded up to whole microseconds, and below one it only polls.
    pub fn wait(&self, timeout: std::time::Duration) -> bool {
        let mut woken = false;
        let micros = timeout.as_nanos().div_ceil(1000);
        let _ = if micros == 0 {
            self.port.try_wait(|_| woken = true)
        } else {
            let micros = u64::try_from(micros).unwrap_or(u64::MAX);
            self.port
                .timed_wait(|_| woken = true, std::time::Duration::from_micros(micros))
        };
        woken
    }
}

/// A subscriber over iceoryx2. It counts the samples it never received
/// (gaps in the sequence numbers: the buffer overflowed, or the publisher
/// skipped), as distinct from those it received and superseded by a newer
/// one in the same drain.
pub struct IpcSubscriber<T: Debug + ZeroCopySend + 'static> {
    port: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    last_seq: u64,
    lost: u64,
}

impl<T: Debug + ZeroCopySend + 'static> IpcSubscriber<T> {
    /// Samples lost so far.
    pub fn lost_samples(&self) -> u64 {
        self.lost
    }
}

impl<T: Debug + ZeroCopySend + Copy + Stamped + 'static> Subscriber<T> for IpcSubscriber<T> {
    fn latest(&mut self) -> Option<T> {
        self.drain(&mut |_| {})
    }

    fn drain(&mut self, older: &mut dyn FnMut(T)) -> Option<T> {
        let mut newest: Option<T> = None;
        // Drain: the buffer holds the samples since the last call; a receive
        // error (the publisher gone mid-read) ends the drain like an empty
        // buffer, and the caller's deadline notices the silence.
        while let Ok(Some(sample)) = self.port.receive() {
            let v = *sample.payload();
            let seq = v.header().seq;
            // A lower number is a restarted publisher, not a loss.
            if self.last_seq != 0 && seq > self.last_seq + 1 {
                self.lost += seq - self.last_seq - 1;
            }
            self.last_seq = seq;
            if let Some(prev) = newest.replace(v) {
                older(prev);
            }
        }
        newest
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Header, SensorFrame};

    fn shm_entries(prefix: &str) -> Vec<String> {
        std::fs::read_dir("/dev/shm")
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .filter(|n| n.contains(prefix))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// Removes a test's domains when the test ends, passed or failed.
    struct Domains(Vec<String>);

    impl Drop for Domains {
        fn drop(&mut self) {
            for p in &self.0 {
                let _ = remove_domain_leftovers(p);
            }
        }
    }

    #[test]
    fn samples_cross_an_ipc_service_and_nothing_is_left_behind() {
        let prefix = format!("rstest_{}_", std::process::id());
        let _cleanup = Domains(vec![prefix.clone(), format!("{prefix}other_")]);
        {
            let node = IpcNode::new("test", &prefix).unwrap();
            let mut tx = node.publisher::<SensorFrame>("sensors/frame").unwrap();
            let mut rx = node.subscriber::<SensorFrame>("sensors/frame").unwrap();
            assert_eq!(rx.latest(), None);
            for seq in 1..=3 {
                let f = SensorFrame {
                    header: Header {
                        seq,
                        stamp_ns: seq * 1000,
                        origin_ns: seq * 1000,
                    },
                    speed_mps: 20.0,
                    ..SensorFrame::default()
                };
                tx.send(&f).unwrap();
            }
            // Draining hands over every sample, oldest first.
            let mut tx_all = node.publisher::<SensorFrame>("test/all").unwrap();
            let mut all = node.subscriber::<SensorFrame>("test/all").unwrap();
            for seq in 4..=6 {
                let mut f = SensorFrame::default();
                f.header.seq = seq;
                tx_all.send(&f).unwrap();
            }
            let mut older = Vec::new();
            let newest = all.drain(&mut |f| older.push(f.header.seq));
            assert_eq!((older, newest.map(|f| f.header.seq)), (vec![4, 5], Some(6)));
            // The newest of the first three, once.
            let got = rx.latest().unwrap();
            assert_eq!(got.header.seq, 3);
            assert_eq!(got.speed_mps, 20.0);
            assert_eq!(rx.latest(), None);
            assert_eq!(rx.lost_samples(), 0, "superseded is not lost");
            // Seq 4 never sent: one lost.
            let mut f5 = SensorFrame::default();
            f5.header.seq = 5;
            tx.send(&f5).unwrap();
            assert_eq!(rx.latest().unwrap().header.seq, 5);
            assert_eq!(rx.lost_samples(), 1);
            assert!(
                !shm_entries(&prefix).is_empty(),
                "the service lives in /dev/shm"
            );
            // Another prefix sees nothing of this one.
            let other = IpcNode::new("test", &format!("{prefix}other_")).unwrap();
            let mut rx2 = other.subscriber::<SensorFrame>("sensors/frame").unwrap();
            tx.send(&SensorFrame::default()).unwrap();
            assert_eq!(rx2.latest(), None);
        }
        // Dropping the ports and nodes removes the services; the domains'
        // counters stay until the owner of the prefix removes them.
        assert!(remove_domain_leftovers(&prefix).unwrap());
        assert!(remove_domain_leftovers(&format!("{prefix}other_")).unwrap());
        assert_eq!(
            shm_entries(&prefix),
            Vec::<String>::new(),
            "stale shared memory"
        );
        assert!(
            !remove_domain_leftovers(&prefix).unwrap(),
            "nothing left to remove"
        );
    }

    /// A wait of no time or of less than a microsecond returns at once,
    /// woken or not, also when no notifier is left to wake it; a
    /// notification that came before it is taken. (Before the fix, each of
    /// the short waits below blocked for good: the test then fails on its
    /// guard instead of hanging.)
    #[test]
    fn a_wait_shorter_than_a_microsecond_polls_and_never_blocks() {
        let prefix = format!("rswait_{}_", std::process::id());
        let _cleanup = Domains(vec![prefix.clone()]);
        let (done_tx, done) = std::sync::mpsc::channel();
        let prefix_in = prefix.clone();
        std::thread::spawn(move || {
            let node = IpcNode::new("test", &prefix_in).unwrap();
            let listener = node.listener("test/event").unwrap();
            let mut tx = node
                .notifying_publisher::<SensorFrame>("test/event")
                .unwrap();
            tx.send(&SensorFrame::default()).unwrap();
            let pending = listener.wait(std::time::Duration::ZERO);
            drop(tx);
            let short: Vec<bool> = [0, 1, 999]
                .iter()
                .map(|&ns| listener.wait(std::time::Duration::from_nanos(ns)))
                .collect();
            let _ = done_tx.send((pending, short));
        });
        let got = done.recv_timeout(std::time::Duration::from_secs(30));
        assert_eq!(
            got,
            Ok((true, vec![false, false, false])),
            "a short wait blocked (or the notification was lost)"
        );
    }

    #[test]
    fn a_bad_prefix_is_an_error_not_a_panic() {
        assert!(IpcNode::new("test", "no/slashes").is_err());
    }
}
