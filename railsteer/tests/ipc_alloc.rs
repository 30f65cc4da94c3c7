//! What the 1 kHz path of process mode does with iceoryx2 allocates
//! nothing of railsteer's own: receive (with and without a sample), a
//! listener's timed wait, the clock. A send allocates exactly once, inside
//! iceoryx2 0.10's `loan_uninit` (the sample's shared state); the launch
//! reports subtract that count, and this test pins it, so an iceoryx2 that
//! stops allocating (or a send of ours that starts) shows here.

use rt_core::exec::alloc::{loop_allocations, CountingAllocator, LoopGuard};
use rt_core::ipc::{loans, remove_domain_leftovers, IpcNode};
use rt_core::msg::{LaunchControl, SensorFrame};
use rt_core::port::{Publisher, Subscriber};
use std::time::Duration;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Allocations and loans of 100 calls of `f`, after one uncounted call
/// (first-use set-up is start-up).
fn counted(mut f: impl FnMut()) -> (u64, u64) {
    f();
    let (a0, l0) = (loop_allocations(), loans());
    {
        let _g = LoopGuard::enter();
        for _ in 0..100 {
            f();
        }
    }
    (loop_allocations() - a0, loans() - l0)
}

/// Removes the test's iceoryx2 domain when the test ends, failed or not.
struct Domain(String);

impl Drop for Domain {
    fn drop(&mut self) {
        let _ = remove_domain_leftovers(&self.0);
    }
}

#[test]
fn ipc_operations_of_the_loop_allocate_only_inside_iceoryx2_loans() {
    let prefix = format!("rsalloc{}_", std::process::id());
    let _domain = Domain(prefix.clone());
    {
        let node = IpcNode::new("alloc", &prefix).unwrap();
        let mut tx = node
            .notifying_publisher::<SensorFrame>("sensors/frame")
            .unwrap();
        let mut rx = node.subscriber::<SensorFrame>("sensors/frame").unwrap();
        let listener = node.listener("sensors/frame").unwrap();
        let mut plain = node.publisher::<LaunchControl>("launch/control").unwrap();
        let mut ctl = node.subscriber::<LaunchControl>("launch/control").unwrap();
        let mut seq = 0;
        assert_eq!(
            counted(|| {
                let _ = ctl.latest();
            }),
            (0, 0),
            "receive, nothing there"
        );
        assert_eq!(
            counted(|| {
                seq += 1;
                let mut f = SensorFrame::default();
                f.header.seq = seq;
                tx.send(&f).unwrap();
                let _ = listener.wait(Duration::from_millis(1));
                let _ = rx.latest();
            }),
            (100, 100),
            "send, notify, wake, receive: one allocation per loan"
        );
        assert_eq!(
            counted(|| {
                seq += 1;
                let mut c = LaunchControl::default();
                c.header.seq = seq;
                plain.send(&c).unwrap();
            }),
            (100, 100),
            "send with the subscriber's buffer overflowing"
        );
        assert_eq!(
            counted(|| {
                let _ = listener.wait(Duration::from_micros(10));
            }),
            (0, 0),
            "a wait that times out"
        );
        assert_eq!(
            counted(|| {
                let _ = rt_core::exec::clock::monotonic_ns();
            }),
            (0, 0),
            "the clock"
        );
    }
}
