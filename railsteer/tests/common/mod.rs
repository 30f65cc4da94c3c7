//! What the process-mode test suites share: waiting, and looking for what
//! a run left behind.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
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

/// The short scenario (`config/short-curve.toml`), `duration_s` long with
/// the second half as its analysis window, under the iceoryx2 prefix
/// `prefix`, with `extra` TOML appended; written to `dir/<prefix>.toml`.
pub fn short_curve(dir: &Path, prefix: &str, duration_s: f64, extra: &str) -> PathBuf {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/short-curve.toml"),
    )
    .unwrap();
    let text = base.replace(
        "duration-s = 12.0\nwindow-s = [6.0, 12.0]",
        &format!(
            "duration-s = {duration_s}\nwindow-s = [{}, {duration_s}]",
            duration_s / 2.0
        ),
    ) + &format!("\n[launch]\nprefix = \"{prefix}\"\n{extra}");
    let path = dir.join(format!("{prefix}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// `railsteer replay --json RUN`, which must succeed: its report.
pub fn replay(run: &Path) -> serde_json::Value {
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .args(["replay", "--json"])
        .arg(run)
        .output()
        .unwrap();
    let r: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("no report ({e}): {}", String::from_utf8_lossy(&o.stderr)));
    assert!(o.status.success(), "{r}");
    r
}
