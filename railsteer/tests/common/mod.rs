//! What the process-mode test suites share: waiting, and looking for what
//! a run left behind.

#![allow(dead_code)]

use std::path::PathBuf;
use std::time::Duration;

/// Gives the run wall time to reach a state; nothing is asserted on it.
#[allow(clippy::disallowed_methods)]
pub fn pause(d: Duration) {
    std::thread::sleep(d);
}

/// What of `prefix` exists in shared memory and iceoryx2's folders.
pub fn leftovers(prefix: &str) -> Vec<String> {
    let mut found = Vec::new();
    for root in ["/dev/shm", "/tmp/iceoryx2"] {
        let mut stack = vec![PathBuf::from(root)];
        while let Some(d) = stack.pop() {
            let Ok(rd) = std::fs::read_dir(&d) else {
                continue;
            };
            for e in rd.flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p.clone());
                }
                if e.file_name().to_string_lossy().contains(prefix) {
                    found.push(p.display().to_string());
                }
            }
        }
    }
    found
}

/// Processes whose command line mentions `prefix`.
pub fn processes(prefix: &str) -> Vec<String> {
    let mut found = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        if cmd.contains(prefix) && cmd.contains("railsteer") {
            found.push(format!("{}: {cmd}", e.file_name().to_string_lossy()));
        }
    }
    found
}
