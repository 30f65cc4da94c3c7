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

use nix::fcntl::{Flock, FlockArg};
use std::fs::File;
use std::path::{Path, PathBuf};

/// A process's share in a run's iceoryx2 domain.
pub struct DomainLease {
    lock: Flock<File>,
    path: PathBuf,
    prefix: String,
}

impl DomainLease {
    /// Takes a share of the domain `prefix` whose lock lives in `dir`.
    pub fn join(dir: &Path, prefix: &str) -> anyhow::Result<Self> {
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
        })
    }

    /// Gives the share back; the last one out removes the domain's
    /// leftovers and the lock file. Call it after the process's iceoryx2
    /// node is dropped. Returns whether this process was the last.
    pub fn leave(self) -> bool {
        let Ok(file) = self.lock.unlock() else {
            return false;
        };
        match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
            Ok(exclusive) => {
                if let Err(e) = crate::ipc::remove_domain_leftovers(&self.prefix) {
                    tracing::warn!("cleaning iceoryx2 prefix `{}`: {e}", self.prefix);
                }
                let _ = std::fs::remove_file(&self.path);
                drop(exclusive);
                true
            }
            Err(_) => false,
        }
    }
}
