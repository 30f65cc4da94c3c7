//! Real-time set-up of one node process, and the attestation of what the
//! kernel really granted, read back from the kernel (`/proc/self`).

use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::io::Write as _;

/// A scheduling policy as the config names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Policy {
    /// `SCHED_FIFO`.
    Fifo,
    /// `SCHED_RR`.
    Rr,
    /// `SCHED_OTHER`, the default time-sharing policy.
    Other,
}

/// What one node asks for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct RtParams {
    /// Scheduling policy of the node's 1 kHz thread.
    pub policy: Policy,
    /// Its priority, 1..=99 for `fifo` and `rr` (ignored for `other`).
    pub priority: u8,
    /// CPUs to pin the process to; empty: no pinning.
    pub cpus: Vec<usize>,
    /// Lock every page, present and future, in memory (`mlockall`).
    pub mlockall: bool,
    /// Stack touched once at start so the loop never page-faults on it.
    pub prefault_stack_kib: u32,
}

impl Default for RtParams {
    fn default() -> Self {
        Self {
            policy: Policy::Fifo,
            priority: 80,
            cpus: Vec::new(),
            mlockall: true,
            prefault_stack_kib: 256,
        }
    }
}

impl RtParams {
    /// A table of the config read over `base`: the keys it gives replace
    /// base's, the keys it leaves out keep them. Each node has its own
    /// defaults (the plant at 70 on CPU 0, the supervisor at 85 on CPU
    /// 1, ...): serde's container default would reset what a partial table
    /// leaves out to [`RtParams::default`] instead.
    pub fn deserialize_over<'de, D: serde::Deserializer<'de>>(
        d: D,
        base: RtParams,
    ) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(rename_all = "kebab-case", deny_unknown_fields)]
        struct Given {
            policy: Option<Policy>,
            priority: Option<u8>,
            cpus: Option<Vec<usize>>,
            mlockall: Option<bool>,
            prefault_stack_kib: Option<u32>,
        }
        let g = Given::deserialize(d)?;
        Ok(Self {
            policy: g.policy.unwrap_or(base.policy),
            priority: g.priority.unwrap_or(base.priority),
            cpus: g.cpus.unwrap_or(base.cpus),
            mlockall: g.mlockall.unwrap_or(base.mlockall),
            prefault_stack_kib: g.prefault_stack_kib.unwrap_or(base.prefault_stack_kib),
        })
    }

    /// Checks the values; `prefix` is the TOML key of the table.
    pub fn validate(&self, prefix: &str) -> Result<(), crate::param::ParamError> {
        if self.policy != Policy::Other && !(1..=99).contains(&self.priority) {
            return Err(crate::param::ParamError {
                key: format!("{prefix}.priority"),
                value: self.priority.to_string(),
                expected: "1..=99 for policy fifo or rr".into(),
            });
        }
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        if let Some(c) = self.cpus.iter().find(|&&c| c >= 1024) {
            return Err(crate::param::ParamError {
                key: format!("{prefix}.cpus"),
                value: c.to_string(),
                expected: format!(
                    "CPU numbers below 1024, the size of a CPU set (this machine has 0..{cpus}; \
                     `launch --check` says whether a number this machine lacks is refused)"
                ),
            });
        }
        if self.prefault_stack_kib > 4096 {
            return Err(crate::param::ParamError {
                key: format!("{prefix}.prefault-stack-kib"),
                value: self.prefault_stack_kib.to_string(),
                expected: "at most 4096 (the main thread's stack is 8 MiB)".into(),
            });
        }
        Ok(())
    }
}

/// What a node really got, read back after the set-up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Attestation {
    /// The node kind.
    pub node: String,
    /// Its process id.
    pub pid: u32,
    /// The policy the kernel reports (`fifo`, `rr`, `other`, ...).
    pub policy: String,
    /// The real-time priority the kernel reports (0 for `other`).
    pub priority: u32,
    /// The CPUs the process may run on.
    pub cpus: Vec<usize>,
    /// Memory locked (`VmLck` of /proc/self/status), KiB.
    pub locked_kib: u64,
    /// The `/dev/cpu_dma_latency` request held by the process, if any (µs).
    pub dma_latency_us: Option<i32>,
    /// What was asked for and refused.
    pub refused: Vec<String>,
}

impl Attestation {
    /// Whether everything asked for was granted.
    pub fn complete(&self) -> bool {
        self.refused.is_empty()
    }

    /// One line: policy, priority, CPUs, locked memory, DMA latency, and
    /// anything refused.
    pub fn describe(&self) -> String {
        let cpus = self
            .cpus
            .iter()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(",");
        let mut s = format!(
            "{} {} on CPU {cpus}, {} MiB locked, DMA latency {}",
            self.policy,
            self.priority,
            self.locked_kib / 1024,
            self.dma_latency_us
                .map_or("not held".to_string(), |v| format!("{v} µs"))
        );
        if !self.refused.is_empty() {
            s += &format!(" (refused: {})", self.refused.join("; "));
        }
        s
    }
}

/// Keeps `/dev/cpu_dma_latency` open: the kernel honours the request only
/// while the file stays open.
pub struct DmaLatencyHold(#[allow(dead_code)] Option<std::fs::File>);

/// Applies `p` to the calling thread and process; returns the attestation
/// and the latency hold, which must live as long as the loop.
pub fn apply(node: &str, p: &RtParams, dma_latency: bool) -> (Attestation, DmaLatencyHold) {
    let mut refused = Vec::new();
    if !p.cpus.is_empty() {
        let mut set = nix::sched::CpuSet::new();
        let mut ok = true;
        for &c in &p.cpus {
            ok &= set.set(c).is_ok();
        }
        match nix::sched::sched_setaffinity(nix::unistd::Pid::from_raw(0), &set) {
            Ok(()) if ok => {}
            Ok(()) => refused.push(format!("cpus {:?}: some are out of range", p.cpus)),
            Err(e) => refused.push(format!("cpus {:?}: {e}", p.cpus)),
        }
    }
    if p.mlockall {
        use nix::sys::mman::{mlockall, MlockAllFlags};
        if let Err(e) = mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE) {
            refused.push(format!("mlockall: {e}"));
        }
    }
    if p.prefault_stack_kib > 0 {
        prefault_stack(p.prefault_stack_kib as usize * 1024);
    }
    if let Err(e) = set_policy(p) {
        refused.push(e);
    }
    let hold = if dma_latency {
        match std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")
        {
            Ok(mut f) => match f.write_all(&0i32.to_ne_bytes()) {
                Ok(()) => Some(f),
                Err(e) => {
                    refused.push(format!("/dev/cpu_dma_latency: {e}"));
                    None
                }
            },
            Err(e) => {
                refused.push(format!("/dev/cpu_dma_latency: {e}"));
                None
            }
        }
    } else {
        None
    };
    let (policy, priority) = read_policy().unwrap_or_else(|| ("unknown".into(), 0));
    let cpus = nix::sched::sched_getaffinity(nix::unistd::Pid::from_raw(0))
        .map(|set| {
            (0..1024)
                .filter(|&c| set.is_set(c).unwrap_or(false))
                .collect()
        })
        .unwrap_or_default();
    let attestation = Attestation {
        node: node.to_string(),
        pid: std::process::id(),
        policy,
        priority,
        cpus,
        locked_kib: read_status_kib("VmLck:").unwrap_or(0),
        dma_latency_us: hold.as_ref().map(|_| 0),
        refused,
    };
    (attestation, DmaLatencyHold(hold))
}

fn set_policy(p: &RtParams) -> Result<(), String> {
    use thread_priority::unix::{
        set_thread_priority_and_policy, thread_native_id, NormalThreadSchedulePolicy,
        RealtimeThreadSchedulePolicy, ThreadSchedulePolicy,
    };
    use thread_priority::{ThreadPriority, ThreadPriorityValue};
    // For the real-time policies the cross-platform value is passed to the
    // kernel unchanged (1..=99); the attestation reads back what it set.
    let value = |v: u8| {
        ThreadPriorityValue::try_from(v)
            .map(ThreadPriority::Crossplatform)
            .map_err(|e| format!("priority {v}: {e}"))
    };
    let (policy, priority) = match p.policy {
        Policy::Fifo => (
            ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
            value(p.priority)?,
        ),
        Policy::Rr => (
            ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::RoundRobin),
            value(p.priority)?,
        ),
        Policy::Other => (
            ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Other),
            ThreadPriority::Min,
        ),
    };
    set_thread_priority_and_policy(thread_native_id(), priority, policy)
        .map_err(|e| format!("policy {:?} priority {}: {e:?}", p.policy, p.priority))
}

/// Touches `bytes` of stack below the caller so that the pages exist (and
/// are locked, after `mlockall`) before the loop starts.
#[inline(never)]
fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 16 * 1024;
    fn touch(remaining: usize) {
        let mut buf = [0u8; CHUNK];
        std::hint::black_box(&mut buf);
        if remaining > CHUNK {
            touch(remaining - CHUNK);
        }
    }
    touch(bytes);
}

/// The scheduling policy and real-time priority of this process's main
/// thread, fields 41 and 40 of /proc/self/stat.
fn read_policy() -> Option<(String, u32)> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // The command name (field 2) may hold spaces: split after its ')'.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // `rest` starts at field 3.
    let rt_priority: u32 = fields.get(40 - 3)?.parse().ok()?;
    let policy: u32 = fields.get(41 - 3)?.parse().ok()?;
    let name = match policy {
        0 => "other",
        1 => "fifo",
        2 => "rr",
        3 => "batch",
        5 => "idle",
        6 => "deadline",
        _ => "unknown",
    };
    Some((name.to_string(), rt_priority))
}

/// A `kB` line of /proc/self/status.
pub fn read_status_kib(key: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(key))?;
    line[key.len()..].split_whitespace().next()?.parse().ok()
}

/// The attestation table as the launcher prints it.
pub fn table(rows: &[Attestation]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<11} {:>7}  {:<6} {:>4}  {:<9} {:>10}  {:>7}  refused",
        "node", "pid", "policy", "prio", "cpus", "locked", "dma-lat"
    );
    for a in rows {
        let cpus = a
            .cpus
            .iter()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(",");
        let _ = writeln!(
            s,
            "{:<11} {:>7}  {:<6} {:>4}  {:<9} {:>7} KiB  {:>7}  {}",
            a.node,
            a.pid,
            a.policy,
            a.priority,
            cpus,
            a.locked_kib,
            a.dma_latency_us
                .map_or("-".to_string(), |v| format!("{v} us")),
            if a.refused.is_empty() {
                "-".to_string()
            } else {
                a.refused.join("; ")
            }
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_attestation_reads_back_what_the_kernel_reports() {
        // Time-sharing and no locking: allowed for every user, so the test
        // runs anywhere and checks the read-back against known values.
        let p = RtParams {
            policy: Policy::Other,
            priority: 0,
            cpus: vec![0],
            mlockall: false,
            prefault_stack_kib: 64,
        };
        let a = std::thread::spawn(move || apply("test", &p, false).0)
            .join()
            .unwrap();
        assert_eq!(a.policy, "other");
        assert_eq!(a.priority, 0);
        assert_eq!(a.cpus, vec![0]);
        assert!(a.complete(), "{:?}", a.refused);
        assert!(table(&[a]).contains("other"));
    }

    #[test]
    fn a_priority_out_of_range_names_its_key() {
        let p = RtParams {
            priority: 0,
            ..RtParams::default()
        };
        let e = p.validate("launch.controller").unwrap_err();
        assert_eq!(e.key, "launch.controller.priority");
    }
}
