//! What a node that does not exit at the stop was doing, written down
//! before the launcher kills it: a hang that only shows once in many runs
//! cannot be found afterwards, so the evidence is taken while it lasts.

use super::children::wait_or_kill;
use std::fmt::Write as _;
use std::path::Path;
use std::process::{Command, Stdio};

/// How long gdb may take to attach and print every thread's backtrace.
const GDB_LIMIT_S: f64 = 20.0;

/// Writes what process `pid` is doing to `path`: per thread its name,
/// scheduler state, kernel wait channel, current system call and kernel
/// stack (from `/proc`), then, when `gdb` is on the `PATH`, every thread's
/// user-space backtrace. Returns a one-line digest of the main thread
/// (`state S, in futex_wait_queue, syscall 202`), or `None` when the
/// process is gone.
pub(super) fn record(pid: u32, path: &Path) -> Option<String> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
    let mut tids: Vec<u32> = tasks
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
        .collect();
    tids.sort_unstable();
    let mut text = format!("process {pid}: {} threads\n", tids.len());
    let mut digest = None;
    for tid in &tids {
        let t = Task::read(pid, *tid);
        let _ = writeln!(
            text,
            "\n== thread {tid} `{}`: state {}, wchan {}, syscall {}\n{}",
            t.comm, t.state, t.wchan, t.syscall, t.stack
        );
        if *tid == pid {
            digest = Some(format!(
                "state {}, in {}, syscall {}",
                t.state,
                t.wchan,
                t.syscall.split_whitespace().next().unwrap_or("?")
            ));
        }
    }
    text.push_str("\n== user-space backtraces\n");
    text.push_str(&gdb_backtraces(pid));
    if let Some(parent) = path.parent() {
        let _ = std::fs::create_dir_all(parent);
    }
    if let Err(e) = std::fs::write(path, text) {
        tracing::warn!("cannot write {}: {e}", path.display());
    }
    digest
}

/// One thread as `/proc` shows it.
struct Task {
    comm: String,
    state: String,
    wchan: String,
    syscall: String,
    stack: String,
}

impl Task {
    fn read(pid: u32, tid: u32) -> Self {
        let base = format!("/proc/{pid}/task/{tid}");
        let read = |name: &str| {
            std::fs::read_to_string(format!("{base}/{name}"))
                .map(|s| s.trim_end().to_string())
                .unwrap_or_else(|e| format!("({name} unreadable: {e})"))
        };
        let stat = read("stat");
        // `pid (comm) state ...`: the name may hold spaces and brackets,
        // so the state is the first field after the last `)`.
        let state = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .unwrap_or("?")
            .to_string();
        let wchan = match read("wchan") {
            w if w.is_empty() || w == "0" => "-".to_string(),
            w => w,
        };
        Self {
            comm: read("comm"),
            state,
            wchan,
            syscall: read("syscall"),
            stack: read("stack"),
        }
    }
}

fn gdb_backtraces(pid: u32) -> String {
    let out = std::env::temp_dir().join(format!("railsteer-stuck-{pid}.txt"));
    let spawned = rt_core::exec::domain::without_inherited_fds(&mut Command::new("gdb"))
        .args(["-p", &pid.to_string(), "-batch", "-nx", "-q"])
        .args(["-ex", "set pagination off", "-ex", "thread apply all bt"])
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&out).map_or(Stdio::null(), Stdio::from))
        .stderr(Stdio::null())
        .spawn();
    let mut child = match spawned {
        Ok(c) => c,
        Err(e) => return format!("(gdb not run: {e})\n"),
    };
    let status = wait_or_kill(&mut child, GDB_LIMIT_S, "gdb");
    let text = std::fs::read_to_string(&out).unwrap_or_default();
    let _ = std::fs::remove_file(&out);
    match status {
        Some(s) if s.success() => text,
        s => format!("(gdb ended {s:?})\n{text}"),
    }
}
