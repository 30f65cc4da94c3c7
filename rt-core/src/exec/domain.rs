//! Who removes a run's iceoryx2 leftovers: the last process of the run to
//! leave, whichever it is.
//!
//! Every process of a run (the launcher and its nodes) holds a shared
//! `flock` on the run folder's `.domain.lock` while it lives. Leaving, it
//! drops its iceoryx2 node, releases the shared lock and tries for an
//! exclusive one without waiting: only the last one out gets it, and it
//! removes the domain's resources (dead nodes' services and the domain
//! segment iceoryx2 leaves in /dev/shm). The kernel releases the lock of
//! a process that dies, so this holds when the launcher is killed with
//! SIGKILL: its children get the parent-death signal, leave in order, and
//! the last of them cleans up.
//!
//! One catch: the parent-death signal comes when the thread that started
//! the child exits, and a process killed with SIGKILL ends its threads one
//! by one; its files (its share of the lock among them) close only with
//! the last. Until then the children's parent is still the dying process
//! (its main thread a zombie). Nodes at real-time priority stop within
//! milliseconds, ahead of the launcher's threads at normal priority, so
//! they can all find its share still held, each conclude that it is not
//! the last, and leave the run's files behind (seen now and then in the
//! launch tests: all five nodes refused). So a process whose parent is
//! exiting or gone keeps trying for a while: the rest of the run is on
//! its way out too.

use nix::fcntl::{Flock, FlockArg};
use std::fs::File;
use std::path::{Path, PathBuf};

/// How long a process whose parent is gone keeps trying to be the last
/// one out: the others' orderly stop (the launcher gives its nodes
/// `launch.stop-timeout-s`, 2 s by default, for the same) with room.
const ORPHAN_RETRY_NS: u64 = 5_000_000_000;

/// A process's share in a run's iceoryx2 domain.
pub struct DomainLease {
    lock: Flock<File>,
    path: PathBuf,
    prefix: String,
    parent_pid: Option<u32>,
}

impl DomainLease {
    /// Takes a share of the domain `prefix` whose lock lives in `dir`;
    /// `parent_pid` is the process of the run that started this one (the
    /// launcher of a node), if any.
    pub fn join(dir: &Path, prefix: &str, parent_pid: Option<u32>) -> anyhow::Result<Self> {
        let path = dir.join(".domain.lock");
        let file = std::fs::OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(|e| anyhow::anyhow!("opening {}: {e}", path.display()))?;
        let lock = Flock::lock(file, FlockArg::LockShared)
            .map_err(|(_, e)| anyhow::anyhow!("locking {}: {e}", path.display()))?;
        Ok(Self {
            lock,
            path,
            prefix: prefix.to_string(),
            parent_pid,
        })
    }

    /// Gives the share back; the last one out removes the domain's
    /// leftovers and the lock file. Call it after the process's iceoryx2
    /// node is dropped. Returns whether this process was the last.
    pub fn leave(self) -> bool {
        let Ok(mut file) = self.lock.unlock() else {
            return false;
        };
        let orphaned = || {
            self.parent_pid
                .is_some_and(|p| nix::unistd::getppid().as_raw() as u32 != p || exiting(p))
        };
        let mut deadline = None;
        loop {
            match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
                Ok(exclusive) => {
                    if let Err(e) = crate::ipc::remove_domain_leftovers(&self.prefix) {
                        tracing::warn!("cleaning iceoryx2 prefix `{}`: {e}", self.prefix);
                    }
                    let _ = std::fs::remove_file(&self.path);
                    drop(exclusive);
                    return true;
                }
                Err((back, _)) if orphaned() => {
                    let now = super::clock::monotonic_ns();
                    let end = *deadline.get_or_insert(now + ORPHAN_RETRY_NS);
                    if now >= end {
                        return false;
                    }
                    file = back;
                    super::clock::sleep_until(now + 2_000_000);
                }
                Err(_) => return false,
            }
        }
    }
}

/// Makes `cmd`'s child start with only its standard streams open.
///
/// iceoryx2 opens its files without close-on-exec, so a child would
/// otherwise hold whatever its parent had open for as long as it lives
/// (every node held the files of the launcher's two iceoryx2 nodes, their
/// ports and shared memory). Between fork and exec the child closes every
/// descriptor from 3 up (`close_range`, Linux 5.9; on an older kernel it
/// keeps them, as before).
pub fn without_inherited_fds(cmd: &mut std::process::Command) -> &mut std::process::Command {
    use std::os::unix::process::CommandExt as _;
    // SAFETY: the hook runs in the child between fork and exec, where
    // only async-signal-safe calls are allowed: it makes one system call
    // and touches no memory. The standard streams (0-2) are set up before
    // it and stay.
    #[allow(unsafe_code)]
    unsafe {
        cmd.pre_exec(|| {
            nix::libc::syscall(nix::libc::SYS_close_range, 3u32, u32::MAX, 0u32);
            Ok(())
        })
    }
}

/// Whether process `pid`, still our parent, is on its way out: its main
/// thread has exited (a zombie, while its other threads may still run;
/// our launchers start their children from the main thread, which ends
/// only with the process). Unreadable: not known to be, so no.
fn exiting(pid: u32) -> bool {
    process_state(pid).is_some_and(|p| p.zombie())
}

/// What /proc says of a process: its main thread's one-letter state and
/// how many of its threads are left.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProcessState {
    /// `R`, `S`, ..., `Z` for a zombie: the state of the main thread.
    pub state: char,
    /// Threads not yet gone, the main thread counted even as a zombie.
    pub threads: u32,
}

impl ProcessState {
    /// Whether the main thread has exited.
    pub fn zombie(&self) -> bool {
        matches!(self.state, 'Z' | 'X')
    }

    /// Whether the whole process has exited: its main thread a zombie
    /// and no other thread left. Its files, and the locks on them, are
    /// closed only then: a process whose main thread is a zombie can
    /// still hold them in its other threads.
    pub fn finished(&self) -> bool {
        self.zombie() && self.threads <= 1
    }
}

/// The state of process `pid` (from `/proc/<pid>/status`); `None` when
/// there is no such process (or /proc cannot be read).
pub fn process_state(pid: u32) -> Option<ProcessState> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |name: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(name))
            .map(str::trim)
    };
    Some(ProcessState {
        state: field("State:")?.chars().next()?,
        threads: field("Threads:")?.parse().ok()?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// This process lives (its main thread, whose state /proc gives, runs
    /// or waits for this test) with this thread and more, a pid above the
    /// kernel's limit has no state, and a child that has exited and is
    /// not yet reaped is a finished zombie.
    #[test]
    fn process_state_reads_running_missing_and_zombie() {
        let me = process_state(std::process::id()).unwrap();
        assert!(matches!(me.state, 'R' | 'S'), "{me:?}");
        assert!(me.threads >= 2 && !me.zombie() && !me.finished(), "{me:?}");
        assert!(!exiting(std::process::id()));
        assert_eq!(process_state(99_999_999), None);
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        let mut state = process_state(pid);
        for _ in 0..2000 {
            if state.is_some_and(|s| s.zombie()) {
                break;
            }
            super::super::clock::sleep_until(super::super::clock::monotonic_ns() + 1_000_000);
            state = process_state(pid);
        }
        let state = state.unwrap();
        assert!(state.zombie() && state.finished(), "{state:?}");
        assert!(exiting(pid));
        child.wait().unwrap();
        assert_eq!(process_state(pid), None);
    }
}
