//! The last one out of a run whose launcher is being killed.
//!
//! A process killed with SIGKILL ends its threads one by one: its children
//! get the parent-death signal when the thread that started them exits,
//! but its files, and its share of the run's lock, close only with its
//! last thread. Here a parent plays that launcher: it takes a share,
//! starts a child from its main thread, ends that thread (the child's
//! parent-death signal) and keeps its share open in another thread for
//! 300 ms more before the process exits without leaving. The child stops
//! on the signal and leaves at once, while the share is still held: it
//! must still find itself the last one out and clean up.
//!
//! Its own harness (`harness = false`): the parent's main thread must be
//! the one that starts the child and exits, as in the launcher, and
//! libtest runs tests on threads of its own.

// Tests, benchmarks and examples print to a terminal or to the test
// harness, which never goes away under them: the plain macros are fine.
#![allow(clippy::disallowed_macros)]

use rt_core::exec::domain::DomainLease;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

const ROLE: &str = "RAILSTEER_LEASE_TEST_ROLE";
const DIR: &str = "RAILSTEER_LEASE_TEST_DIR";
const PARENT: &str = "RAILSTEER_LEASE_TEST_PARENT";
/// An iceoryx2 prefix with nothing in it: the cleanup finds nothing.
const PREFIX: &str = "rslease_test_";

fn main() {
    match std::env::var(ROLE).as_deref() {
        Ok("parent") => parent(&dir()),
        Ok("child") => child(&dir()),
        _ => driver(),
    }
}

fn dir() -> PathBuf {
    PathBuf::from(std::env::var(DIR).expect("the driver sets the folder"))
}

/// Waits up to 20 s for `path` to exist.
#[allow(clippy::disallowed_methods)] // A test process, not a node.
fn wait_for(path: &Path) -> bool {
    for _ in 0..2000 {
        if path.exists() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    false
}

fn driver() {
    println!("\nrunning 1 test");
    // The child outlives its parent: it comes to this process, which reaps
    // it, rather than to init.
    nix::sys::prctl::set_child_subreaper(true).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let status = Command::new(std::env::current_exe().unwrap())
        .env(ROLE, "parent")
        .env(DIR, tmp.path())
        .status()
        .unwrap();
    assert!(status.success(), "the parent: {status}");
    let result = tmp.path().join("child.result");
    assert!(wait_for(&result), "the child wrote no result");
    let said = std::fs::read_to_string(&result).unwrap();
    // The child, reparented here, ends right after its result.
    let reaped = nix::sys::wait::waitpid(None, None).unwrap();
    assert!(
        matches!(reaped, nix::sys::wait::WaitStatus::Exited(_, 0)),
        "the child: {reaped:?}"
    );
    assert_eq!(
        said, "last",
        "the child left while the dying parent still held its share"
    );
    assert!(
        !tmp.path().join(".domain.lock").exists(),
        "the last one out removes the lock file"
    );
    println!("test a_child_of_a_dying_parent_is_still_the_last_one_out ... ok");
    println!("\ntest result: ok. 1 passed; 0 failed\n");
}

#[allow(clippy::disallowed_methods)] // A test process, not a node.
fn parent(dir: &Path) {
    let lease = DomainLease::join(dir, PREFIX, None).unwrap();
    // Not waited for: the child outlives this process (the driver, its
    // subreaper, reaps it).
    #[allow(clippy::zombie_processes)]
    let _child = Command::new(std::env::current_exe().unwrap())
        .env(ROLE, "child")
        .env(DIR, dir)
        .env(PARENT, std::process::id().to_string())
        .spawn()
        .unwrap();
    assert!(
        wait_for(&dir.join("child.ready")),
        "the child did not start"
    );
    // The share stays open with the process, held by this thread now; the
    // process exits without leaving, as a killed one does.
    std::thread::spawn(move || {
        let _share = lease;
        std::thread::sleep(Duration::from_millis(300));
        std::process::exit(0);
    });
    // The main thread, which started the child, ends first, as under
    // SIGKILL: the kernel's exit of this one thread, without unwinding
    // (`pthread_exit` would unwind through Rust's frames and abort).
    // SAFETY: the thread ends here, so nothing on its stack is used again;
    // the process lives on in the thread above, which touches only what
    // it owns.
    #[allow(unsafe_code)]
    unsafe {
        nix::libc::syscall(nix::libc::SYS_exit, 0)
    };
    unreachable!("the thread has exited");
}

#[allow(clippy::disallowed_methods)] // A test process, not a node.
fn child(dir: &Path) {
    let parent: u32 = std::env::var(PARENT).unwrap().parse().unwrap();
    nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM).unwrap();
    let stop = rt_core::exec::stop_flag().unwrap();
    let lease = DomainLease::join(dir, PREFIX, Some(parent)).unwrap();
    std::fs::write(dir.join("child.ready"), "").unwrap();
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(1));
    }
    let last = lease.leave();
    // Whole or not at all: the driver reads it as soon as it exists.
    let partial = dir.join("child.result.part");
    std::fs::write(&partial, if last { "last" } else { "not last" }).unwrap();
    std::fs::rename(&partial, dir.join("child.result")).unwrap();
}
