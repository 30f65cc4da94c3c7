//! The 1 kHz path allocates nothing after start-up: every node's step, the
//! runtime and the recorder (whose rows are reserved up front), counted by a
//! global allocator over the whole active run from the second second to the
//! last tick.

use plant::Variant;
use railsteer::config::Config;
use rt_core::msg::{ActuatorState, Permit};
use stack::simrun::{self, Hooks};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: defers every call to the system allocator; only counts.
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

struct Window {
    from: u64,
    to: u64,
    at_from: u64,
    at_to: u64,
}

impl Hooks for Window {
    fn after_tick(&mut self, tick: u64, _p: Option<&Permit>, _a: Option<&ActuatorState>) {
        if tick == self.from {
            self.at_from = ALLOCATIONS.load(Ordering::Relaxed);
        }
        if tick == self.to {
            self.at_to = ALLOCATIONS.load(Ordering::Relaxed);
        }
    }
}

#[test]
fn the_control_loop_allocates_nothing_per_tick() {
    // Through the entry transition and into the curve, the supervisor armed
    // and the controller steering: every branch of the loop runs.
    let cfg = Config::parse(
        "[run]\nduration-s = 12\nwindow-s = [10, 12]\n",
        std::path::Path::new("t.toml"),
    )
    .unwrap();
    let mut w = Window {
        from: 1_000,
        to: 11_999,
        at_from: 0,
        at_to: 0,
    };
    let out = simrun::run_with(&cfg, Variant::Active, &mut w);
    assert!(w.at_from > 0, "the counter runs");
    assert_eq!(
        w.at_to - w.at_from,
        0,
        "allocations in 11 000 ticks of the loop"
    );
    // It really was steering in that window.
    let last = out.rows.last().unwrap().active.unwrap();
    assert!(last.wheelsets[0].force_n.abs() > 1e3);
}
