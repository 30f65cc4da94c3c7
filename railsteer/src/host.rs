//! Host stalls: when the machine, not the vehicle, stopped the loop.
//!
//! Every node records the stretches in which it was not running for longer
//! than its schedule allows: from the end of one step to the wake-up of
//! the next (its gaps, [`rt_core::exec::timing::Gap`]). A stretch in which
//! every node of the run, or every node that shares one CPU, was in a gap
//! at once is a stall of the host: no node of the loop could have caused
//! it, since none of them was running, each runs at real-time priority on
//! its own schedule, and none waits for another to step (the event-driven
//! ones step on their deadline without input). A stall can strike a node
//! in the middle of a step, too: a step that took longer than the slack
//! counts as stopped while a node on other CPUs was not running either
//! (a node spinning in its own step can hold up its own CPU, not another;
//! see `stopped`). The launcher samples the
//! kernel's steal time (`/proc/stat`) beside the run, which grows when the
//! hypervisor took the CPUs away.
//!
//! A fault the supervisor latched during or shortly after such a stall is
//! tied to it: the loop was open for the stall's length, and passive was
//! the right answer to an outage of the machine.

use rt_core::exec::timing::Gap;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Every node stopped together at least this long is a host stall (five
/// ticks at 1 kHz: a third of the 15 ms the staleness checks allow).
pub const STALL_MIN_MS: f64 = 5.0;

/// A fault detected up to this long after an outage (a stall longer than
/// the checks allow) ended is tied to it: the stall left stale data behind, and the plant's catch-up moved the
/// wheelsets, for about the loop's settling time; the checks that persist
/// longest on such data (gyro disagreement 20 ms, curvature disagreement
/// 50 ms, stuck 50 ms, end stop 100 ms) latch within it.
pub const TIE_WINDOW_S: f64 = 0.25;

/// One node's gaps, as the host report takes them.
#[derive(Debug, Clone, Copy)]
pub struct NodeGaps<'a> {
    /// The node.
    pub node: &'a str,
    /// The CPUs it may run on (its attestation's).
    pub cpus: &'a [usize],
    /// Its gaps, in order, run-clock times.
    pub gaps: &'a [Gap],
    /// Gaps it could not keep.
    pub dropped: u64,
}

/// One stall of the host.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct HostStall {
    /// What stopped: `every node`, or `every node on CPUs [1]` (a CPU the
    /// hypervisor or the kernel took away while the others ran on).
    pub scope: String,
    /// Plant time at which the last node stopped stepping.
    pub from_s: f64,
    /// Plant time at which the first node stepped again.
    pub to_s: f64,
    /// How long every node was stopped at once.
    pub all_stopped_ms: f64,
    /// The longest gap of a node around it (the loop was open at least
    /// this long for that node's part).
    pub longest_gap_ms: f64,
    /// Each node's gap around the stall, ms.
    pub gaps_ms: BTreeMap<String, f64>,
    /// Plant time from the first node's stop to the last node's restart.
    pub span_s: [f64; 2],
    /// The kernel's steal time over the samples bracketing the stall
    /// (`/proc/stat`, sampled every 100 ms by the launcher; in
    /// `USER_HZ` ticks, so 10 ms steps); `None` without samples.
    pub steal_ms: Option<f64>,
    /// Longer than the 15 ms the staleness checks allow: a real outage of
    /// the loop, after which a latched fault is the right answer.
    pub outage: bool,
}

/// What the report says of one latched fault.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct FaultCause {
    /// The fault's code.
    pub code: String,
    /// When it was detected, plant time.
    pub detected_s: f64,
    /// The host stall it follows (an index into `stalls`), if any.
    pub stall: Option<usize>,
    /// In a launch on a recording's frames (`launch --replay`): the hole
    /// in the played frames it follows, if no stall of this run's host
    /// explains it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub played_hole: Option<PlayedHole>,
    /// In words.
    pub verdict: String,
}

/// A stretch without frames in a recording that a launch played (`launch
/// --replay`): the recorded run's sensors sent nothing then (its own host
/// stalled), and the replay, playing the frames at their recorded timing,
/// sends nothing either.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct PlayedHole {
    /// Where it falls in this run, plant time: from the frame before it
    /// to the frame after it.
    pub from_s: f64,
    /// See `from_s`.
    pub to_s: f64,
    /// Its length, ms.
    pub ms: f64,
}

/// The holes of at least [`STALL_MIN_MS`] in the `recorded` frames that a
/// replay launch played (`played`, this run's frames, with the recorded
/// sequence numbers), in this run's plant time (`zero_ns` its run-clock
/// time of plant time zero).
pub fn played_holes(
    recorded: &[rt_core::msg::SensorFrame],
    played: &[rt_core::msg::SensorFrame],
    zero_ns: u64,
) -> Vec<PlayedHole> {
    let plant_s = |ns: u64| (ns as f64 - zero_ns as f64) * 1e-9;
    recorded
        .windows(2)
        .filter_map(|w| {
            let ns = w[1].header.stamp_ns.saturating_sub(w[0].header.stamp_ns);
            if (ns as f64) * 1e-6 < STALL_MIN_MS {
                return None;
            }
            let i = played
                .binary_search_by_key(&w[1].header.seq, |f| f.header.seq)
                .ok()?;
            let to_ns = played[i].header.origin_ns;
            Some(PlayedHole {
                from_s: plant_s(to_ns.saturating_sub(ns)),
                to_s: plant_s(to_ns),
                ms: ns as f64 * 1e-6,
            })
        })
        .collect()
}

/// Ties each fault of `report` that no stall of this run's host explains
/// to a hole in the played frames (see [`played_holes`]) that it fell in
/// or shortly after ([`TIE_WINDOW_S`]), when the hole alone took the
/// frames within [`STALL_MIN_MS`] of the `allowed_ms` the checks allow: a
/// lateness of this run's nodes too short to be a stall of the host then
/// takes the silence past it.
pub fn tie_to_played(report: &mut HostReport, holes: &[PlayedHole], allowed_ms: f64) {
    for f in report.faults.iter_mut().filter(|f| f.stall.is_none()) {
        let Some(h) = holes.iter().rev().find(|h| {
            h.ms + STALL_MIN_MS > allowed_ms
                && h.from_s <= f.detected_s
                && f.detected_s <= h.to_s + TIE_WINDOW_S
        }) else {
            continue;
        };
        f.played_hole = Some(*h);
        f.verdict = format!(
            "follows a hole of {:.1} ms in the played frames at {:.3} s: the recorded run's \
             sensors sent nothing then (its host stalled), and played at its recorded timing \
             the hole leaves the checks, which allow {allowed_ms:.0} ms, without frames: the \
             recording's outage, replayed",
            h.ms, h.from_s
        );
    }
}

/// The host's part of a launch: its stalls and steal time, and which
/// latched fault each stall explains.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
pub struct HostReport {
    /// The nodes whose gaps were intersected.
    pub nodes: Vec<String>,
    /// The shortest stall reported, ms ([`STALL_MIN_MS`]).
    pub stall_min_ms: f64,
    /// Every stall, in order.
    pub stalls: Vec<HostStall>,
    /// The longest gap of any node around a stall, ms (0 without one).
    pub worst_stall_ms: f64,
    /// The longest gap of any node, stall or not, ms.
    pub worst_gap_ms: f64,
    /// Steal time over the whole run (all CPUs), ms; `None` when
    /// `/proc/stat` could not be read.
    pub steal_ms: Option<f64>,
    /// Gaps the nodes could not keep (beyond their limit): stalls may be
    /// missing from `stalls`.
    pub gaps_dropped: u64,
    /// Every latched fault, tied to the stall that preceded it or not.
    pub faults: Vec<FaultCause>,
}

/// The kernel's steal time, sampled: `(run-clock ns, ticks)`.
#[derive(Debug, Default, Clone)]
pub struct Steal {
    /// The samples, in order.
    pub samples: Vec<(u64, u64)>,
}

impl Steal {
    /// Takes a sample at run-clock time `now_ns` (nothing when
    /// `/proc/stat` cannot be read).
    pub fn sample(&mut self, now_ns: u64) {
        if let Some(t) = read_steal_ticks() {
            self.samples.push((now_ns, t));
        }
    }

    /// Steal time between the last sample at or before `from_ns` and the
    /// first at or after `to_ns`, ms.
    pub fn between_ms(&self, from_ns: u64, to_ns: u64) -> Option<f64> {
        let a = self.samples.iter().rev().find(|s| s.0 <= from_ns)?;
        let b = self.samples.iter().find(|s| s.0 >= to_ns)?;
        Some(b.1.saturating_sub(a.1) as f64 * 1e3 / user_hz())
    }

    /// Steal time over all samples, ms.
    pub fn total_ms(&self) -> Option<f64> {
        let (a, b) = (self.samples.first()?, self.samples.last()?);
        Some(b.1.saturating_sub(a.1) as f64 * 1e3 / user_hz())
    }
}

/// The clock ticks per second `/proc/stat` counts in: `USER_HZ`, 100 in
/// the kernel's ABI on every architecture railsteer builds for, whatever
/// the kernel's own tick rate.
fn user_hz() -> f64 {
    100.0
}

/// The steal column of the `cpu` line of `/proc/stat` (all CPUs).
fn read_steal_ticks() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/stat").ok()?;
    parse_steal(&text)
}

/// The eighth number of the `cpu` line: `user nice system idle iowait irq
/// softirq steal ...`.
fn parse_steal(stat: &str) -> Option<u64> {
    let line = stat.lines().find(|l| l.starts_with("cpu "))?;
    line.split_whitespace().nth(8)?.parse().ok()
}

/// The intervals in which every list has a gap (each list in order, its
/// gaps disjoint).
fn intersect(lists: &[&[Gap]]) -> Vec<Gap> {
    let Some((first, rest)) = lists.split_first() else {
        return Vec::new();
    };
    let mut acc: Vec<Gap> = first.to_vec();
    for list in rest {
        let (mut i, mut j, mut out) = (0, 0, Vec::new());
        while i < acc.len() && j < list.len() {
            let from_ns = acc[i].from_ns.max(list[j].from_ns);
            let to_ns = acc[i].to_ns.min(list[j].to_ns);
            if from_ns < to_ns {
                out.push(Gap::idle(from_ns, to_ns));
            }
            if acc[i].to_ns < list[j].to_ns {
                i += 1;
            } else {
                j += 1;
            }
        }
        acc = out;
    }
    acc
}

/// What each node's gaps say it was stopped for: the part of each gap
/// before its wake-up (the node was not running), and the part inside a
/// long step while a node on other CPUs was not running either (a host
/// stall that struck in the middle of the step). A node whose own step
/// runs long, spinning, can keep the nodes of its own CPU from running,
/// not those of another: alone, its long step is no evidence of a stall.
fn stopped(nodes: &[NodeGaps<'_>]) -> Vec<Vec<Gap>> {
    let disjoint = |a: &[usize], b: &[usize]| {
        !a.is_empty() && !b.is_empty() && !a.iter().any(|c| b.contains(c))
    };
    nodes
        .iter()
        .map(|n| {
            let mut elsewhere: Vec<Gap> = nodes
                .iter()
                .filter(|m| disjoint(m.cpus, n.cpus))
                .flat_map(|m| m.gaps.iter().filter_map(Gap::not_running))
                .collect();
            elsewhere.sort_by_key(|g| g.from_ns);
            let elsewhere = merged(elsewhere);
            let mut out: Vec<Gap> = Vec::with_capacity(n.gaps.len());
            for g in n.gaps {
                let parts = g.not_running().into_iter().chain(
                    g.in_step()
                        .map(|s| intersect(&[&[s], &elsewhere]))
                        .unwrap_or_default(),
                );
                out.extend(merged(parts.collect()));
            }
            merged(out)
        })
        .collect()
}

/// Sorted stretches with the touching and overlapping ones joined.
fn merged(sorted: Vec<Gap>) -> Vec<Gap> {
    let mut out: Vec<Gap> = Vec::with_capacity(sorted.len());
    for g in sorted {
        match out.last_mut() {
            Some(last) if g.from_ns <= last.to_ns => {
                *last = Gap::idle(last.from_ns, last.to_ns.max(g.to_ns));
            }
            _ => out.push(g),
        }
    }
    out
}

/// The sets of nodes whose common gaps are host stalls: all of them, and
/// every group of two or more that share their CPUs; with each, its scope.
fn scopes<'a>(nodes: &'a [NodeGaps<'a>]) -> Vec<(String, Vec<&'a NodeGaps<'a>>)> {
    let mut out = vec![("every node".to_string(), nodes.iter().collect::<Vec<_>>())];
    let mut cpu_sets: Vec<&[usize]> = nodes.iter().map(|n| n.cpus).collect();
    cpu_sets.sort();
    cpu_sets.dedup();
    if cpu_sets.len() > 1 {
        for cpus in cpu_sets {
            let group: Vec<&NodeGaps> = nodes.iter().filter(|n| n.cpus == cpus).collect();
            if group.len() >= 2 {
                out.push((format!("every node on CPUs {cpus:?}"), group));
            }
        }
    }
    out
}

/// The host's report of a run: each node's gaps (run-clock times),
/// `zero_ns` the run-clock time of plant time zero, the steal samples, the
/// latched faults (code, detection in plant time) and the longest silence
/// the checks allow.
pub fn report(
    nodes: &[NodeGaps<'_>],
    zero_ns: u64,
    steal: &Steal,
    faults: &[(String, f64)],
    allowed_ms: f64,
) -> HostReport {
    let plant_s = |ns: u64| (ns as f64 - zero_ns as f64) * 1e-9;
    // The run's gaps: not those of the start-up, while the set held.
    let raw: Vec<NodeGaps> = nodes
        .iter()
        .map(|n| NodeGaps {
            gaps: &n.gaps[n.gaps.partition_point(|g| g.to_ns <= zero_ns)..],
            ..*n
        })
        .collect();
    let stopped = stopped(&raw);
    let nodes: Vec<NodeGaps> = raw
        .iter()
        .zip(&stopped)
        .map(|(n, gaps)| NodeGaps { gaps, ..*n })
        .collect();
    let mut common: Vec<(String, Gap, Vec<&NodeGaps>)> = Vec::new();
    for (i, (scope, group)) in scopes(&nodes).into_iter().enumerate() {
        let lists: Vec<&[Gap]> = group.iter().map(|n| n.gaps).collect();
        for g in intersect(&lists) {
            // A group's stall inside a stall of every node is that one.
            let inside = i > 0
                && common
                    .iter()
                    .any(|(_, c, _)| c.from_ns < g.to_ns && g.from_ns < c.to_ns);
            if g.len_ns() as f64 * 1e-6 >= STALL_MIN_MS && !inside {
                common.push((scope.clone(), g, group.clone()));
            }
        }
    }
    common.sort_by_key(|c| c.1.from_ns);
    let stalls: Vec<HostStall> = common
        .into_iter()
        .map(|(scope, common, group)| {
            let around: Vec<(&str, &Gap)> = group
                .iter()
                .filter_map(|n| {
                    let g = n
                        .gaps
                        .iter()
                        .find(|g| g.from_ns <= common.from_ns && g.to_ns >= common.to_ns)?;
                    Some((n.node, g))
                })
                .collect();
            let first = around.iter().map(|a| a.1.from_ns).min();
            let last = around.iter().map(|a| a.1.to_ns).max();
            let (first, last) = (
                first.unwrap_or(common.from_ns),
                last.unwrap_or(common.to_ns),
            );
            let longest = around
                .iter()
                .map(|a| a.1.len_ns() as f64 * 1e-6)
                .fold(0.0, f64::max);
            HostStall {
                scope,
                from_s: plant_s(common.from_ns),
                to_s: plant_s(common.to_ns),
                all_stopped_ms: common.len_ns() as f64 * 1e-6,
                longest_gap_ms: longest,
                gaps_ms: around
                    .iter()
                    .map(|(n, g)| (n.to_string(), g.len_ns() as f64 * 1e-6))
                    .collect(),
                span_s: [plant_s(first), plant_s(last)],
                steal_ms: steal.between_ms(first, last),
                outage: longest > allowed_ms,
            }
        })
        .collect();
    let faults = faults
        .iter()
        .map(|(code, detected_s)| {
            // Only an outage opens the loop for longer than the checks
            // allow: a shorter stall cannot make data stale, nor move the
            // plant far enough to trip a check.
            let stall = stalls.iter().rposition(|s| {
                s.outage && s.span_s[0] <= *detected_s && *detected_s <= s.span_s[1] + TIE_WINDOW_S
            });
            let verdict = match stall.map(|i| &stalls[i]) {
                Some(s) => format!(
                    "follows a host stall at {:.3} s: {} stopped for {:.1} ms \
                     ({}longest gap {:.1} ms{}); the machine, not the vehicle, opened the loop \
                     for longer than the checks allow: passive was right",
                    s.from_s,
                    s.scope,
                    s.all_stopped_ms,
                    s.gaps_ms
                        .iter()
                        .map(|(n, ms)| format!("{n} {ms:.0} ms, "))
                        .collect::<String>(),
                    s.longest_gap_ms,
                    s.steal_ms
                        .map(|m| format!(", steal {m:.0} ms"))
                        .unwrap_or_default(),
                ),
                None => format!(
                    "no outage of the host in the {:.0} ms before it: a fault of the \
                     vehicle, its sensors or the stack",
                    TIE_WINDOW_S * 1e3
                ),
            };
            FaultCause {
                code: code.clone(),
                detected_s: *detected_s,
                stall,
                played_hole: None,
                verdict,
            }
        })
        .collect();
    let worst_gap_ms = raw
        .iter()
        .flat_map(|n| n.gaps.iter())
        .map(|g| g.len_ns() as f64 * 1e-6)
        .fold(0.0, f64::max);
    HostReport {
        nodes: nodes.iter().map(|n| n.node.to_string()).collect(),
        stall_min_ms: STALL_MIN_MS,
        worst_stall_ms: stalls.iter().map(|s| s.longest_gap_ms).fold(0.0, f64::max),
        worst_gap_ms,
        steal_ms: steal.total_ms(),
        gaps_dropped: nodes.iter().map(|n| n.dropped).sum(),
        stalls,
        faults,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn gap(from_ms: u64, to_ms: u64) -> Gap {
        Gap::idle(from_ms * MS, to_ms * MS)
    }

    /// Not running from `from_ms`, woken at `woke_ms`, in the step until
    /// `to_ms`.
    fn stepping(from_ms: u64, woke_ms: u64, to_ms: u64) -> Gap {
        Gap {
            from_ns: from_ms * MS,
            woke_ns: woke_ms * MS,
            to_ns: to_ms * MS,
        }
    }

    /// The default placement: the plant on CPU 0, the other four on CPU 1;
    /// each node's gaps.
    fn placed<'a>(
        plant: &'a [Gap],
        [sensors, supervisor, actuators, controller]: [&'a [Gap]; 4],
    ) -> [NodeGaps<'a>; 5] {
        let node = |node, cpus, gaps| NodeGaps {
            node,
            cpus,
            gaps,
            dropped: 0,
        };
        [
            node("plant", &[0], plant),
            node("sensors", &[1], sensors),
            node("supervisor", &[1], supervisor),
            node("actuators", &[1], actuators),
            node("controller", &[1], controller),
        ]
    }

    #[test]
    fn the_steal_column_is_the_eighth_number_of_the_cpu_line() {
        let stat = "cpu  4705 356 584 3699 23 0 23 77 0 0\ncpu0 1 2 3 4 5 6 7 8 0 0\n";
        assert_eq!(parse_steal(stat), Some(77));
        assert_eq!(parse_steal("intr 1 2 3"), None);
        assert!(read_steal_ticks().is_some(), "this machine has /proc/stat");
    }

    #[test]
    fn a_stall_is_where_every_node_stopped_at_once_and_ties_the_fault_after_it() {
        // The measurement: sensors and supervisor stopped 100 ms,
        // the plant 42 ms inside it; the other two nodes as long.
        let sensors = [gap(1000, 1100), gap(2000, 2003)];
        let supervisor = [gap(1000, 1100)];
        let plant = [gap(1030, 1072), gap(3000, 3020)];
        let controller = [gap(1001, 1099), gap(3000, 3020)];
        let actuators = [gap(1001, 1099)];
        let node = |node, gaps| NodeGaps {
            node,
            cpus: &[0, 1],
            gaps,
            dropped: 0,
        };
        let gaps = [
            node("sensors", &sensors),
            node("supervisor", &supervisor),
            node("plant", &plant),
            node("controller", &controller),
            node("actuators", &actuators),
        ];
        let steal = Steal {
            samples: vec![
                (900 * MS, 10),
                (1000 * MS, 10),
                (1100 * MS, 17),
                (1200 * MS, 17),
            ],
        };
        // Plant time zero at 500 ms of the run clock.
        let faults = [
            ("gyro-inconsistent".to_string(), 0.70),
            ("sensor-offset-implausible".to_string(), 2.0),
        ];
        let r = report(&gaps, 500 * MS, &steal, &faults, 15.0);
        // 3000-3020 is only two nodes' gap; 2000-2003 only one's.
        assert_eq!(r.stalls.len(), 1, "{r:?}");
        let s = &r.stalls[0];
        assert_eq!(s.scope, "every node");
        assert!((s.from_s - 0.530).abs() < 1e-9 && (s.to_s - 0.572).abs() < 1e-9);
        assert!((s.all_stopped_ms - 42.0).abs() < 1e-9);
        assert!((s.longest_gap_ms - 100.0).abs() < 1e-9);
        assert_eq!(s.gaps_ms["plant"], 42.0);
        assert!((s.span_s[0] - 0.5).abs() < 1e-9 && (s.span_s[1] - 0.6).abs() < 1e-9);
        assert!(s.outage);
        let hz = user_hz();
        assert_eq!(s.steal_ms, Some(7.0 * 1e3 / hz));
        assert_eq!(r.worst_stall_ms, 100.0);
        assert_eq!(r.worst_gap_ms, 100.0);
        assert_eq!(r.steal_ms, Some(7.0 * 1e3 / hz));
        // The fault 100 ms after the stall is tied to it, the one at 2 s
        // is not.
        assert_eq!(r.faults[0].stall, Some(0));
        assert!(
            r.faults[0].verdict.contains("not the vehicle"),
            "{}",
            r.faults[0].verdict
        );
        assert!(r.faults[0].verdict.contains("passive was right"));
        assert_eq!(r.faults[1].stall, None);
        assert!(r.faults[1].verdict.contains("no outage of the host"));
    }

    #[test]
    fn the_nodes_of_one_cpu_stopped_at_once_are_a_stall_one_node_alone_is_not() {
        // Measured under load: the four nodes of CPU 1 stopped 100 ms while
        // the plant ran on CPU 0; later the plant alone stopped 30 ms.
        let plant = [gap(3000, 3030)];
        let rest = [gap(2000, 2100)];
        let gaps = placed(&plant, [&rest; 4]);
        let faults = [("sensor-frame-stale".to_string(), 2.11)];
        let r = report(&gaps, 0, &Steal::default(), &faults, 15.0);
        assert_eq!(r.stalls.len(), 1, "{r:?}");
        assert_eq!(r.stalls[0].scope, "every node on CPUs [1]");
        assert_eq!(r.stalls[0].gaps_ms.len(), 4);
        assert!(r.stalls[0].outage);
        assert_eq!(r.faults[0].stall, Some(0));
        assert!(r.faults[0]
            .verdict
            .contains("every node on CPUs [1] stopped for 100.0 ms"));
        assert_eq!(r.worst_gap_ms, 100.0);
    }

    #[test]
    fn a_stall_that_struck_a_node_inside_its_step_is_a_stall() {
        // Measured under load: every node stopped 28 ms, the controller in
        // the middle of a step (woken on time, its step took 38 ms); the
        // bogie's actuator forces lapsed in the plant's catch-up and
        // `gyro-inconsistent` latched 47 ms after the stall ended.
        let idle = [gap(9139, 9167)];
        let plant = [stepping(9142, 9167, 9168)];
        let controller = [stepping(9130, 9130, 9168)];
        let gaps = placed(&plant, [&idle, &idle, &idle, &controller]);
        let faults = [("gyro-inconsistent".to_string(), 9.214)];
        let r = report(&gaps, 0, &Steal::default(), &faults, 15.0);
        assert_eq!(r.stalls.len(), 1, "{r:?}");
        let s = &r.stalls[0];
        assert_eq!(s.scope, "every node");
        assert!((s.all_stopped_ms - 25.0).abs() < 1e-6, "{s:?}");
        assert!(s.outage);
        assert_eq!(r.faults[0].stall, Some(0), "{r:?}");
        // The worst gap is the controller's step, as long as it was.
        assert!((r.worst_gap_ms - 38.0).abs() < 1e-6);
    }

    #[test]
    fn a_node_spinning_in_its_own_step_is_no_stall_of_its_cpu() {
        // The supervisor's step runs 30 ms on CPU 1 (a bug, at the highest
        // priority there): the other nodes of CPU 1 cannot run. The plant
        // on CPU 0 runs on: the host did not stop, and the fault after it
        // is the stack's.
        let idle = [gap(2000, 2031)];
        let supervisor = [stepping(2000, 2000, 2030)];
        let mut gaps = placed(&[], [&idle, &supervisor, &idle, &idle]);
        let faults = [("sensor-frame-stale".to_string(), 2.03)];
        let r = report(&gaps, 0, &Steal::default(), &faults, 15.0);
        assert_eq!(r.stalls, vec![], "{r:?}");
        assert_eq!(r.faults[0].stall, None);
        // Had the plant stopped with them, the host stopped: a stall.
        let plant = [gap(2002, 2028)];
        gaps[0].gaps = &plant;
        let r = report(&gaps, 0, &Steal::default(), &faults, 15.0);
        assert_eq!(r.stalls.len(), 1, "{r:?}");
        assert_eq!(r.stalls[0].scope, "every node");
        assert!((r.stalls[0].all_stopped_ms - 26.0).abs() < 1e-6);
        // With every node on one CPU there is no other CPU to tell: a
        // long step alone never makes a stall.
        for n in &mut gaps {
            n.cpus = &[0, 1];
        }
        let r = report(&gaps, 0, &Steal::default(), &faults, 15.0);
        assert_eq!(r.stalls, vec![], "{r:?}");
    }

    #[test]
    fn a_replayed_hole_in_the_frames_explains_a_fault_no_stall_does() {
        // The recording: frames every ms, then none for 14 ms (its run's
        // host stalled), then every ms again; sequence numbers 1.., stamps
        // on its own clock.
        let frame = |seq: u64, stamp_ms: u64, origin_ns: u64| {
            let mut f = rt_core::msg::SensorFrame::default();
            f.header.seq = seq;
            f.header.stamp_ns = stamp_ms * MS;
            f.header.origin_ns = origin_ns;
            f
        };
        let stamps: Vec<u64> = (100..110).chain(123..130).collect();
        let recorded: Vec<_> = stamps
            .iter()
            .enumerate()
            .map(|(i, &t)| frame(i as u64 + 1, t, t * MS - 50_000))
            .collect();
        // Played 2 s later on this run's clock, plant zero at 1.9 s: the
        // hole falls at 0.209-0.223 s of plant time.
        let played: Vec<_> = recorded
            .iter()
            .map(|f| frame(f.header.seq, 0, f.header.origin_ns + 2000 * MS))
            .collect();
        let holes = played_holes(&recorded, &played, 1900 * MS);
        assert_eq!(holes.len(), 1, "{holes:?}");
        let h = holes[0];
        assert!((h.ms - 14.0).abs() < 1e-9);
        assert!((h.to_s - 0.22295).abs() < 1e-9, "{h:?}");
        assert!((h.from_s - 0.20895).abs() < 1e-9, "{h:?}");
        // A hole in frames the run did not play is none of its business.
        assert_eq!(played_holes(&recorded, &played[..5], 1900 * MS), vec![]);
        let cause = |code: &str, at: f64, stall| FaultCause {
            code: code.into(),
            detected_s: at,
            stall,
            played_hole: None,
            verdict: "v".into(),
        };
        let mut r = HostReport {
            faults: vec![
                cause("sensor-frame-stale", 0.2255, None),
                cause("sensor-frame-stale", 0.2255, Some(0)),
                cause("x", 0.2, None),
                cause("y", 0.224 + TIE_WINDOW_S + 0.001, None),
            ],
            ..HostReport::default()
        };
        // With 15 ms allowed, a 14 ms hole and 1 ms more of lateness.
        tie_to_played(&mut r, &holes, 15.0);
        assert_eq!(r.faults[0].played_hole, Some(h));
        assert!(r.faults[0].verdict.contains("hole of 14.0 ms"), "{r:?}");
        // A stall of this run's explains the second already; the third
        // came before the hole, the fourth after its window.
        assert_eq!(r.faults[1].played_hole, None);
        assert_eq!(r.faults[1].verdict, "v");
        assert_eq!(r.faults[2].played_hole, None);
        assert_eq!(r.faults[3].played_hole, None);
        // With 40 ms allowed, a 14 ms hole explains nothing.
        r.faults[0].played_hole = None;
        tie_to_played(&mut r, &holes, 40.0);
        assert_eq!(r.faults[0].played_hole, None);
    }

    #[test]
    fn a_short_common_gap_or_a_fault_before_the_stall_is_not_tied() {
        // A gap of the start-up (before plant time zero, 50 ms) is not
        // the run's.
        let a = [gap(10, 40), gap(100, 104), gap(500, 530)];
        let b = [gap(10, 40), gap(101, 105), gap(505, 520)];
        let gaps = [
            NodeGaps {
                node: "plant",
                cpus: &[0],
                gaps: &a,
                dropped: 0,
            },
            NodeGaps {
                node: "sensors",
                cpus: &[1],
                gaps: &b,
                dropped: 3,
            },
        ];
        let faults = [
            ("x".to_string(), 0.449),
            ("y".to_string(), 0.48 + TIE_WINDOW_S + 0.011),
            ("z".to_string(), 0.49),
        ];
        let r = report(&gaps, 50 * MS, &Steal::default(), &faults, 40.0);
        // 101-104 is 3 ms together: below the minimum.
        assert_eq!(r.stalls.len(), 1);
        assert_eq!(r.stalls[0].all_stopped_ms, 15.0);
        assert_eq!(r.worst_gap_ms, 30.0);
        // The longest gap, 30 ms, is within the 40 ms allowed.
        assert!(!r.stalls[0].outage, "{r:?}");
        assert_eq!(r.stalls[0].steal_ms, None);
        assert_eq!(r.gaps_dropped, 3);
        // Before the first node stopped, or after the window: not tied.
        assert_eq!(r.faults[0].stall, None, "{r:?}");
        assert_eq!(r.faults[1].stall, None);
        // Right after it, but the stall was no outage: not tied either.
        assert_eq!(r.faults[2].stall, None);
        let again = report(&gaps, 50 * MS, &Steal::default(), &faults, 15.0);
        assert_eq!(again.faults[2].stall, Some(0), "{again:?}");
        assert_eq!(r.steal_ms, None);
    }
}
