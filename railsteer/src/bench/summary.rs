//! The benchmark's summary and its verdict: the latency turned into a
//! delay, and the phase margin each loop crossover keeps with it.

use super::{BenchConfig, PERCENTILES};
use rt_core::exec::timing::Percentiles;
use serde::{Deserialize, Serialize};
use stack::control_analysis::Crossover;
use std::collections::BTreeMap;

/// A node's resources over the stack's rounds.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct NodeUse {
    /// CPU time (user and system) over the wall time it ran, per cent of
    /// one CPU.
    pub cpu_pct: f64,
    /// Largest resident set of any round.
    pub rss_mib: f64,
    /// Deadline misses over all rounds.
    pub deadline_misses: u64,
    /// Samples lost (sequence gaps) over all rounds.
    pub lost_samples: u64,
    /// Allocations of its loop in railsteer's own code, that is beyond the
    /// one inside each iceoryx2 loan (0 is the rule).
    pub loop_allocations: u64,
    /// Samples loaned from iceoryx2 in its loop (iceoryx2 0.10 allocates
    /// once in each loan).
    pub loop_loans: u64,
}

/// One histogram in the summary: its percentiles and its `.hgrm` file.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Hist {
    /// The percentiles, µs.
    #[serde(flatten)]
    pub pc: Percentiles,
    /// Its `.hgrm` file in the bench folder.
    pub file: String,
    /// The one-second interval of any round with its largest value (from
    /// the rounds' `.hlog` interval logs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub worst_interval: Option<WorstInterval>,
}

/// The worst interval of a histogram over the bench's rounds: where and
/// when, and what it held.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct WorstInterval {
    /// The interval log (`.hlog`) it is in, in the bench folder.
    pub log: String,
    /// Its start, seconds from the start of that log (the node's start).
    pub start_s: f64,
    /// Its largest value, µs.
    pub max_us: f64,
    /// Its 99th percentile, µs.
    pub p99_us: f64,
    /// Its number of values.
    pub count: u64,
}

/// A loop crossover and what the measured delay leaves of its margin.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Margin {
    /// `straight` or `curve`.
    pub point: String,
    /// The wheelset whose loop is broken (the others closed).
    pub wheelset: usize,
    /// Crossover frequency.
    pub frequency_hz: f64,
    /// The margin without any loop delay.
    pub phase_margin_deg: f64,
    /// The margin with the verdict's delay.
    pub margin_left_deg: f64,
}

/// `summary.json` of a bench.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct BenchSummary {
    /// Total measured time of the stack (each baseline ran as long).
    pub duration_s: f64,
    /// Rounds of stack, chain and sleep loop.
    pub rounds: usize,
    /// How the nodes ran: the kernel's answer to each one's real-time
    /// set-up (from the first round).
    pub conditions: Vec<String>,
    /// Every histogram, by name.
    pub histograms: BTreeMap<String, Hist>,
    /// Stack end to end over the bare chain's, per percentile.
    pub ratio_vs_raw_iceoryx2: BTreeMap<String, f64>,
    /// Each time-triggered node's wake-up lateness over the sleep loop's on
    /// its CPUs, per percentile.
    pub ratio_vs_sleep_floor: BTreeMap<String, BTreeMap<String, f64>>,
    /// Each percentile of end to end plus half a period of hold, as phase
    /// lag at `requirement-hz`.
    pub phase_lag_deg_at_3hz: BTreeMap<String, f64>,
    /// The frequency that lag is taken at.
    pub requirement_hz: f64,
    /// The percentile of the verdict.
    pub percentile: f64,
    /// The delay of the verdict: end to end at that percentile plus half a
    /// period.
    pub delay_us: f64,
    /// Every loop crossover with its margin.
    pub phase_margin_deg: Vec<Margin>,
    /// The margin asked for.
    pub min_phase_margin_deg: f64,
    /// The largest end-to-end latency that still leaves that margin at
    /// every crossover.
    pub latency_budget_us: f64,
    /// The -3 dB bandwidth of wheelset 1's offset against its reference
    /// (relative to DC), in the curving state, with the verdict's delay.
    pub bandwidth_hz: Option<f64>,
    /// Where that response finally rolls off below -3 dB.
    pub rolloff_hz: Option<f64>,
    /// `PASS` when `bandwidth_hz` reaches `requirement_hz`.
    pub bandwidth_check: String,
    /// Why.
    pub bandwidth_reason: String,
    /// The order each round ran the stack, the bare chain and the sleep
    /// loop in (shuffled with `[bench] seed`).
    pub round_order: Vec<String>,
    /// Stack end to end over the bare chain's, per percentile, with its
    /// bootstrap interval over the rounds and each round's own ratio.
    pub ratio_interval_vs_raw_iceoryx2: BTreeMap<String, super::interval::RatioInterval>,
    /// The intervals' confidence.
    pub confidence: f64,
    /// The stack's end-to-end p99 over the bare chain's (all rounds merged).
    pub overhead_ratio_p99: f64,
    /// The upper bound of that ratio's interval: what the overhead check
    /// judges.
    pub overhead_ratio_p99_high: f64,
    /// `PASS` when `overhead_ratio_p99_high` is at most `[bench]
    /// max-overhead-ratio`.
    pub overhead_check: String,
    /// Why.
    pub overhead_reason: String,
    /// `PASS` or `FAIL`: the timing (phase margin) and the overhead check.
    pub verdict: String,
    /// Why, in one line.
    pub reason: String,
    /// Per node: CPU share, peak RSS, misses, losses.
    pub nodes: BTreeMap<String, NodeUse>,
    /// Loop allocations and loans of the baselines' processes.
    pub baseline_loops: BTreeMap<String, serde_json::Value>,
}

/// The verdict on a delay.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// Every crossover keeps the margin.
    pub pass: bool,
    /// Why, in one line.
    pub reason: String,
    /// The largest end-to-end latency that keeps it (µs; negative when
    /// even zero latency does not).
    pub budget_us: f64,
}

/// Judges an end-to-end latency `lat_us` at the configured percentile,
/// plus `hold_s` of zero-order hold, against the loop `crossings`.
pub fn judge(b: &BenchConfig, crossings: &[Crossover], lat_us: f64, hold_s: f64) -> Verdict {
    let delay_s = lat_us * 1e-6 + hold_s;
    let budget_s = crossings
        .iter()
        .map(|c| (c.phase_margin_deg - b.min_phase_margin_deg) / (360.0 * c.frequency_hz))
        .fold(f64::INFINITY, f64::min)
        - hold_s;
    let budget_us = budget_s * 1e6;
    let worst = crossings.iter().min_by(|x, y| {
        x.margin_with_delay_deg(delay_s)
            .total_cmp(&y.margin_with_delay_deg(delay_s))
    });
    let pct = format_percentile(b.percentile);
    let Some(w) = worst else {
        return Verdict {
            pass: false,
            reason: "the linearised loop has no gain crossover to judge".into(),
            budget_us,
        };
    };
    let left = w.margin_with_delay_deg(delay_s);
    let pass = left >= b.min_phase_margin_deg;
    let reason = format!(
        "{} end to end {lat_us:.0} µs + {:.0} µs hold costs {:.2}° at {} Hz; the worst loop \
         ({}, wheelset {}, crossover {:.2} Hz) keeps {left:.1}° of phase margin, {} the {}° asked \
         (budget {:.0} µs)",
        pct,
        hold_s * 1e6,
        360.0 * b.requirement_hz * delay_s,
        b.requirement_hz,
        w.point,
        w.wheelset,
        w.frequency_hz,
        if pass { "at least" } else { "below" },
        b.min_phase_margin_deg,
        budget_us,
    );
    Verdict {
        pass,
        reason,
        budget_us,
    }
}

/// The bandwidth check (`PASS` or `FAIL`, and why): the reference
/// response within -3 dB of its DC value up to `requirement_hz`.
pub fn bandwidth_check(
    requirement_hz: f64,
    bandwidth_hz: Option<f64>,
    rolloff_hz: Option<f64>,
) -> (String, String) {
    match bandwidth_hz {
        Some(f) if f >= requirement_hz => (
            "PASS".to_string(),
            format!("the offset follows its reference to -3 dB up to {f:.2} Hz"),
        ),
        Some(f) => (
            "FAIL".to_string(),
            format!(
                "the offset falls 3 dB below its DC response at {f:.3} Hz, below {} Hz{}",
                requirement_hz,
                rolloff_hz.map_or(String::new(), |r| format!(
                    " (after a shelf it rolls off for good at {r:.2} Hz)"
                ))
            ),
        ),
        None => (
            "FAIL".to_string(),
            "no -3 dB point found up to 100 Hz".to_string(),
        ),
    }
}

pub(super) fn format_percentile(p: f64) -> String {
    if p >= 100.0 {
        "max".into()
    } else {
        format!("p{p}")
    }
}

/// The plain-text report.
pub fn report(s: &BenchSummary) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let _ = writeln!(
        o,
        "railsteer bench: {:.0} s of the stack in {} rounds, each alternated with as long of a bare \
         iceoryx2 chain and of a bare sleep loop",
        s.duration_s, s.rounds
    );
    for c in &s.conditions {
        let _ = writeln!(o, "  {c}");
    }
    let _ = writeln!(
        o,
        "\n{:<26} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "histogram (µs)", "p50", "p90", "p99", "p99.9", "p99.99", "max", "count"
    );
    for (n, h) in &s.histograms {
        let p = &h.pc;
        let _ = writeln!(
            o,
            "{n:<26} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9}",
            p.p50_us, p.p90_us, p.p99_us, p.p999_us, p.p9999_us, p.max_us, p.count
        );
    }
    let _ = writeln!(
        o,
        "\nthe worst 1-s interval of each histogram (from the rounds' .hlog files):"
    );
    for (n, h) in &s.histograms {
        if let Some(w) = &h.worst_interval {
            let _ = writeln!(
                o,
                "{n:<26} max {:>9.1} µs, p99 {:>8.1} µs, {:>5} values, at {:>6.1} s of {}",
                w.max_us, w.p99_us, w.count, w.start_s, w.log
            );
        }
    }
    let row = |m: &BTreeMap<String, f64>| {
        PERCENTILES
            .iter()
            .map(|(n, _)| format!("{n} {:.2}", m.get(*n).copied().unwrap_or(f64::NAN)))
            .collect::<Vec<_>>()
            .join("  ")
    };
    let _ = writeln!(
        o,
        "\nend to end / raw iceoryx2 chain, all rounds merged, with the {:.0} % interval over \
         the {} rounds:",
        100.0 * s.confidence,
        s.rounds
    );
    for (n, _) in PERCENTILES {
        if let Some(iv) = s.ratio_interval_vs_raw_iceoryx2.get(n) {
            let _ = writeln!(
                o,
                "  {n:<6} {:>5.2}  [{:.2}, {:.2}]   rounds: {}",
                iv.ratio,
                iv.low,
                iv.high,
                iv.per_round
                    .iter()
                    .map(|r| format!("{r:.2}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            );
        }
    }
    for (k, m) in &s.ratio_vs_sleep_floor {
        let _ = writeln!(o, "{k} lateness / sleep floor: {}", row(m));
    }
    let _ = writeln!(
        o,
        "phase lag at {} Hz (end to end + hold): {}",
        s.requirement_hz,
        PERCENTILES
            .iter()
            .map(|(n, _)| format!(
                "{n} {:.2}°",
                s.phase_lag_deg_at_3hz.get(*n).copied().unwrap_or(f64::NAN)
            ))
            .collect::<Vec<_>>()
            .join("  ")
    );
    let _ = writeln!(
        o,
        "\nloop crossovers (margin without delay -> with {:.0} µs):",
        s.delay_us
    );
    for m in &s.phase_margin_deg {
        let _ = writeln!(
            o,
            "  {:<8} wheelset {} at {:>7.3} Hz: {:>6.1}° -> {:>6.1}°",
            m.point, m.wheelset, m.frequency_hz, m.phase_margin_deg, m.margin_left_deg
        );
    }
    let hz = |x: Option<f64>| x.map_or("-".into(), |f| format!("{f:.3} Hz"));
    let _ = writeln!(
        o,
        "closed-loop bandwidth (wheelset 1, reference to offset, -3 dB): {}, roll-off {}: {}: {}",
        hz(s.bandwidth_hz),
        hz(s.rolloff_hz),
        s.bandwidth_check,
        s.bandwidth_reason
    );
    let _ = writeln!(o, "\nresources over the stack's rounds:");
    for (k, u) in &s.nodes {
        let _ = writeln!(
            o,
            "  {k:<11} cpu {:>5.1} %  rss {:>5.1} MiB  deadline misses {:>4}  lost {:>3}  loop allocations {}",
            u.cpu_pct, u.rss_mib, u.deadline_misses, u.lost_samples, u.loop_allocations
        );
    }
    let _ = writeln!(
        o,
        "\nstack overhead: end-to-end p99 {:.2}x the bare chain's (interval up to {:.2}x): {}: {}",
        s.overhead_ratio_p99, s.overhead_ratio_p99_high, s.overhead_check, s.overhead_reason
    );
    let _ = writeln!(o, "{}: {}", s.verdict, s.reason);
    o
}

#[cfg(test)]
mod tests {
    use super::*;

    fn crossing(f: f64, pm: f64) -> Crossover {
        Crossover {
            point: "curve".into(),
            wheelset: 1,
            frequency_hz: f,
            phase_margin_deg: pm,
        }
    }

    #[test]
    fn the_verdict_is_the_worst_crossover_against_the_margin_asked() {
        let b = BenchConfig::default();
        let c = [crossing(2.6, 45.0), crossing(30.0, 40.0)];
        // 300 µs + 500 µs of hold: 0.75° at 2.6 Hz, 8.6° at 30 Hz, which
        // leaves 31.4° there.
        let v = judge(&b, &c, 300.0, 0.0005);
        assert!(v.pass, "{v:?}");
        assert!(v.reason.contains("30.00 Hz"), "{}", v.reason);
        // The budget leaves exactly 30° at 30 Hz: (40 - 30) / (360 · 30) s
        // less the hold.
        let budget = (10.0 / (360.0 * 30.0) - 0.0005) * 1e6;
        assert!((v.budget_us - budget).abs() < 1e-6, "{v:?}");
        let v = judge(&b, &c, budget + 10.0, 0.0005);
        assert!(!v.pass && v.reason.contains("below"), "{v:?}");
        // No crossover: nothing to judge, no pass.
        assert!(!judge(&b, &[], 1.0, 0.0005).pass);
    }
}
