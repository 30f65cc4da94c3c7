//! What the nodes of a launch write into the run folder's `nodes/`, and
//! how the launcher and the jobs read it back.

use crate::record::Row;
use anyhow::Context;
use rt_core::exec::rt::Attestation;
use rt_core::exec::timing::Percentiles;
use rt_core::NodeKind;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use supervisor::Fault;

/// What every node reports at its end (`nodes/<kind>.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct NodeReport {
    /// The node kind.
    pub node: String,
    /// What the real-time set-up got.
    pub attestation: Attestation,
    /// Steps run.
    pub steps: u64,
    /// Deadlines missed (see [`NodeHealth::deadline_misses`]).
    pub deadline_misses: u64,
    /// Input samples lost (sequence gaps).
    pub lost_samples: u64,
    /// Timing samples the background thread could not take (0 normally).
    pub timing_dropped: u64,
    /// Every stretch the node did not step for longer than its schedule
    /// allows, or spent in a step longer than the slack (see
    /// [`rt_core::exec::timing::Gap`]), run-clock times.
    #[serde(default)]
    pub gaps: Vec<rt_core::exec::timing::Gap>,
    /// Gaps beyond those kept ([`rt_core::exec::timing::MAX_GAPS`]).
    #[serde(default)]
    pub gaps_dropped: u64,
    /// The hop this node measures, e.g. `sensors -> controller`.
    pub hop: Option<String>,
    /// Percentiles per metric (`lateness`, `step`, `hop`, `end-to-end`,
    /// `ipc-receive`, `ipc-send`).
    pub timing: BTreeMap<String, Percentiles>,
    /// Allocations the 1 kHz loop made.
    pub loop_allocations: u64,
    /// iceoryx2 sample loans the loop made: iceoryx2 0.10 allocates once
    /// per loan, so `loop_allocations - loop_loans` is what railsteer's own
    /// code allocated (the rule: zero).
    pub loop_loans: u64,
    /// CPU time used (user + system).
    pub cpu_s: f64,
    /// Peak resident set size.
    pub rss_mib: f64,
    /// The UDP I/O link's counters (`io.backend = "udp"`, sensors and
    /// actuators only): what was received, accepted, dropped and why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub link: Option<iolink::Counters>,
}

/// What the plant hands the run folder (`nodes/plant-rows.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct PlantReport {
    /// The recorded time series.
    pub rows: Vec<Row>,
    /// Whether the outer wheel is the left one.
    pub outer_is_left: bool,
    /// Ticks simulated.
    pub ticks: u64,
    /// Run-clock time of the first simulated tick: plant time zero (the
    /// plant holds while the set comes up). Other nodes' times minus this
    /// are plant times, the time axis of the rows.
    pub run_start_ns: u64,
}

/// What the supervisor hands the run folder (`nodes/supervisor-faults.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SupervisorReport {
    /// The mode before the orderly stop withdrew the permits.
    pub mode_before_stop: String,
    /// Every fault latched.
    pub faults: Vec<Fault>,
    /// Commands the command monitor could not recompute, their frame,
    /// permit or state no longer known (`null`: no monitor).
    #[serde(default)]
    pub commands_unchecked: Option<u64>,
}

/// Reads a node's report from a run folder.
pub fn read_report(dir: &Path, kind: NodeKind) -> anyhow::Result<NodeReport> {
    read_json(&dir.join("nodes").join(format!("{}.json", kind.name())))
}

/// Reads a JSON file a node wrote.
pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> anyhow::Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}
