//! Counts the allocations a node's 1 kHz loop makes, so every launch
//! reports the ground rule (none after start-up) as a measured number.
//!
//! The binary installs [`CountingAllocator`] as its global allocator. A
//! loop thread marks itself with [`LoopGuard`]; allocations on a marked
//! thread are counted, those of every other thread (the timing thread,
//! start-up, the final report) are not.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

static IN_LOOP: AtomicU64 = AtomicU64::new(0);
static LOOP_LOANS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static MARKED: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    // `try_with`: during thread teardown the slot may be gone.
    if MARKED.try_with(|m| m.get()).unwrap_or(false) {
        IN_LOOP.fetch_add(1, Ordering::Relaxed);
    }
}

/// The system allocator, counting what marked threads allocate.
pub struct CountingAllocator;

// SAFETY: every call is passed on to the system allocator unchanged; the
// only addition is a counter (a thread-local read and an atomic add, which
// do not allocate).
#[allow(unsafe_code)]
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: the caller's contract is System's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: the caller's contract is System's.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract is System's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: the caller's contract is System's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Marks the current thread as a loop thread while it lives.
pub struct LoopGuard {
    loans_at_entry: u64,
}

impl LoopGuard {
    /// Starts counting this thread's allocations.
    pub fn enter() -> Self {
        MARKED.with(|m| m.set(true));
        Self {
            loans_at_entry: crate::ipc::loans(),
        }
    }
}

impl Drop for LoopGuard {
    fn drop(&mut self) {
        MARKED.with(|m| m.set(false));
        LOOP_LOANS.fetch_add(crate::ipc::loans() - self.loans_at_entry, Ordering::Relaxed);
    }
}

/// iceoryx2 sample loans made while a thread was marked: each costs one
/// allocation inside iceoryx2 0.10 (see [`crate::ipc::loans`]).
pub fn loop_loans() -> u64 {
    LOOP_LOANS.load(Ordering::Relaxed)
}

/// Allocations made by marked threads so far (0 unless the binary installed
/// [`CountingAllocator`]).
pub fn loop_allocations() -> u64 {
    IN_LOOP.load(Ordering::Relaxed)
}
