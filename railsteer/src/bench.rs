//! `railsteer bench`: does this PC, with this configuration, keep the
//! control loop inside the design's timing budget?
//!
//! The bench alternates, in rounds, three measurements on the same machine
//! so that a noisy minute hits all of them:
//! 1. the stack: a real launch (simulated plant, so the loop is closed);
//! 2. a bare iceoryx2 chain with the stack's hops, payloads, wake-up scheme
//!    and real-time set-up ([`crate::process::chain`]);
//! 3. a bare 1 kHz absolute-time sleep loop on each CPU set the stack uses.
//!
//! Histograms of each round are merged exactly (HdrHistogram's binary
//! form). The verdict turns the end-to-end latency at the configured
//! percentile, plus half a period of zero-order hold, into a pure delay,
//! and asks the linearised closed loop how much phase margin each loop
//! crossover keeps with it.

use crate::config::Config;
use crate::control_analysis::{self, Crossover};
use crate::process::chain::Role;
use crate::process::launch::{launch, LaunchOptions};
use crate::process::report::NodeReport;
use anyhow::{bail, Context};
use hdrhistogram::Histogram;
use rt_core::exec::clock::monotonic_ns;
use rt_core::exec::timing::{self, Percentiles};
use rt_core::param::{check_range, ParamError};
use rt_core::NodeKind;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// `[bench]`: what the verdict asks for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct BenchConfig {
    /// The percentile of end-to-end latency the verdict is taken at.
    pub percentile: f64,
    /// The phase margin every loop crossover must keep with that delay.
    pub min_phase_margin_deg: f64,
    /// The frequency the design is judged at (phase lag, bandwidth).
    pub requirement_hz: f64,
    /// Length of one round of each measurement; `--duration` is split
    /// into rounds of at most this.
    pub round_s: f64,
    /// The stack's end-to-end p99 may be at most this many times the bare
    /// chain's (the stack's own overhead must be small).
    pub max_overhead_ratio: f64,
}

impl Default for BenchConfig {
    fn default() -> Self {
        Self {
            percentile: 99.9,
            min_phase_margin_deg: 30.0,
            requirement_hz: 3.0,
            round_s: 10.0,
            max_overhead_ratio: 1.5,
        }
    }
}

impl BenchConfig {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |n: &str| format!("{prefix}.{n}");
        check_range(&k("percentile"), self.percentile, 50.0, 100.0)?;
        check_range(
            &k("min-phase-margin-deg"),
            self.min_phase_margin_deg,
            0.0,
            90.0,
        )?;
        check_range(&k("requirement-hz"), self.requirement_hz, 0.01, 100.0)?;
        check_range(&k("round-s"), self.round_s, 1.0, 3600.0)?;
        check_range(
            &k("max-overhead-ratio"),
            self.max_overhead_ratio,
            1.0,
            100.0,
        )?;
        Ok(())
    }
}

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
    /// The stack's end-to-end p99 over the bare chain's.
    pub overhead_ratio_p99: f64,
    /// `PASS` or `FAIL`.
    pub verdict: String,
    /// Why, in one line.
    pub reason: String,
    /// Per node: CPU share, peak RSS, misses, losses.
    pub nodes: BTreeMap<String, NodeUse>,
    /// Loop allocations and loans of the baselines' processes.
    pub baseline_loops: BTreeMap<String, serde_json::Value>,
}

/// What to bench.
pub struct BenchOptions {
    /// The config (loaded and validated).
    pub cfg: Config,
    /// Total measured time of the stack.
    pub duration_s: f64,
    /// Parent folder of the bench folder.
    pub out: PathBuf,
}

/// Histograms by name, merged over rounds.
#[derive(Default)]
struct Merged(BTreeMap<String, Histogram<u64>>);

impl Merged {
    fn add_dir(&mut self, timing_dir: &Path, tag: &str) -> anyhow::Result<()> {
        let Ok(entries) = std::fs::read_dir(timing_dir) else {
            return Ok(());
        };
        for e in entries.flatten() {
            let path = e.path();
            if path.extension().and_then(|x| x.to_str()) != Some("hdr") {
                continue;
            }
            let stem = path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or_default()
                .to_string();
            let h = timing::read_hdr(&path)?;
            let slot = self
                .0
                .entry(format!("{tag}{stem}"))
                .or_insert_with(timing::empty);
            slot.add(&h)
                .map_err(|e| anyhow::anyhow!("merging {}: {e:?}", path.display()))?;
        }
        Ok(())
    }
    fn get(&self, key: &str) -> Option<&Histogram<u64>> {
        self.0.get(key).filter(|h| !h.is_empty())
    }
}

/// The summary's names of the merged histograms: (summary name, merged key).
fn names(floors: &[(String, NodeKind)]) -> Vec<(String, String)> {
    let mut v: Vec<(String, String)> = [
        ("sensors -> controller", "stack/controller.hop"),
        ("controller -> actuators", "stack/actuators.hop"),
        ("actuators -> plant", "stack/plant.hop"),
        ("plant -> sensors", "stack/sensors.hop"),
        ("sensors -> supervisor", "stack/supervisor.hop"),
        ("end to end", "stack/actuators.end-to-end"),
        ("raw source -> relay", "raw/relay.hop"),
        ("raw relay -> sink", "raw/sink.hop"),
        ("raw end to end", "raw/sink.end-to-end"),
        ("raw source lateness", "raw/source.lateness"),
    ]
    .iter()
    .map(|(a, b)| (a.to_string(), b.to_string()))
    .collect();
    for k in NodeKind::ALL {
        for m in ["lateness", "step"] {
            v.push((
                format!("{} {m}", k.name()),
                format!("stack/{}.{m}", k.name()),
            ));
        }
    }
    for (name, _) in floors {
        v.push((format!("floor {name}"), format!("floor/{name}.lateness")));
    }
    v
}

const PERCENTILES: [(&str, f64); 6] = [
    ("p50", 0.5),
    ("p90", 0.9),
    ("p99", 0.99),
    ("p999", 0.999),
    ("p9999", 0.9999),
    ("max", 1.0),
];

fn at(h: &Histogram<u64>, q: f64) -> f64 {
    if q >= 1.0 {
        h.max() as f64 * 1e-3
    } else {
        h.value_at_quantile(q) as f64 * 1e-3
    }
}

/// The CPU sets the stack's nodes use, each with the node whose real-time
/// set-up its sleep loop takes (the highest priority on that set).
fn cpu_sets(cfg: &Config) -> Vec<(String, NodeKind)> {
    let mut sets: BTreeMap<Vec<usize>, NodeKind> = BTreeMap::new();
    for k in NodeKind::ALL {
        let rt = cfg.launch.rt(k);
        let e = sets.entry(rt.cpus.clone()).or_insert(k);
        if cfg.launch.rt(*e).priority < rt.priority {
            *e = k;
        }
    }
    sets.into_iter()
        .map(|(cpus, k)| {
            let name = if cpus.is_empty() {
                "any-cpu".to_string()
            } else {
                format!(
                    "cpu{}",
                    cpus.iter()
                        .map(|c| c.to_string())
                        .collect::<Vec<_>>()
                        .join("-")
                )
            };
            (name, k)
        })
        .collect()
}

fn floor_of(cfg: &Config, floors: &[(String, NodeKind)], k: NodeKind) -> Option<String> {
    let cpus = &cfg.launch.rt(k).cpus;
    floors
        .iter()
        .find(|(_, f)| &cfg.launch.rt(*f).cpus == cpus)
        .map(|(n, _)| n.clone())
}

/// Starts the baseline processes of one round in `dir` and waits for them
/// to end.
fn baseline_round(
    cfg_path: &Path,
    dir: &Path,
    procs: &[(Role, NodeKind, String)],
    duration_s: f64,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let exe = std::env::current_exe().context("finding the railsteer binary")?;
    let prefix = crate::process::launch::generated_prefix();
    // Ports come up within the lead; measuring starts after it.
    let start = monotonic_ns() + 500_000_000;
    let end = start + (duration_s * 1e9) as u64;
    let mut children = Vec::new();
    for (role, rt_of, name) in procs {
        let child = Command::new(&exe)
            .arg("bench-node")
            .arg(role.name())
            .arg("--config")
            .arg(cfg_path)
            .arg("--rt-of")
            .arg(rt_of.name())
            .arg("--prefix")
            .arg(&prefix)
            .arg("--dir")
            .arg(dir)
            .arg("--name")
            .arg(name)
            .arg("--start-ns")
            .arg(start.to_string())
            .arg("--end-ns")
            .arg(end.to_string())
            .arg("--parent-pid")
            .arg(std::process::id().to_string())
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("starting baseline `{name}`"))?;
        children.push((name.clone(), child));
    }
    let give_up = end + 10_000_000_000;
    let mut failed = Vec::new();
    for (name, mut child) in children {
        let status = loop {
            match child.try_wait() {
                Ok(Some(s)) => break Some(s),
                Ok(None) if monotonic_ns() > give_up => {
                    let _ = child.kill();
                    let _ = child.wait();
                    break None;
                }
                Ok(None) => rt_core::exec::clock::sleep_until(monotonic_ns() + 20_000_000),
                Err(_) => break None,
            }
        };
        match status {
            Some(s) if s.success() => {}
            Some(s) => failed.push(format!("`{name}` ended with {s}")),
            None => failed.push(format!("`{name}` did not end and was killed")),
        }
    }
    if !failed.is_empty() {
        bail!("baseline processes failed: {}", failed.join("; "));
    }
    Ok(())
}

fn new_bench_dir(out: &Path) -> anyhow::Result<PathBuf> {
    crate::runfolder::new_run_dir(out, "bench").map_err(|e| anyhow::anyhow!("{e}"))
}

/// Runs the bench and writes its folder; returns the folder and summary.
pub fn run(opts: BenchOptions) -> anyhow::Result<(PathBuf, BenchSummary)> {
    let cfg = opts.cfg;
    let b = cfg.bench.clone();
    if !(opts.duration_s.is_finite() && (1.0..=86_400.0).contains(&opts.duration_s)) {
        return Err(ParamError {
            key: "--duration".into(),
            value: opts.duration_s.to_string(),
            expected: "a number of seconds from 1 to 86400".into(),
        }
        .into());
    }
    let dir = new_bench_dir(&opts.out)?;
    let cfg_path = dir.join("config.toml");
    std::fs::write(&cfg_path, cfg.to_toml())
        .with_context(|| format!("writing {}", cfg_path.display()))?;
    let rounds = (opts.duration_s / b.round_s).ceil().max(1.0) as usize;
    let each = opts.duration_s / rounds as f64;
    let floors = cpu_sets(&cfg);
    let chain: Vec<(Role, NodeKind, String)> = vec![
        (Role::Sink, NodeKind::Actuators, "sink".into()),
        (Role::Relay, NodeKind::Controller, "relay".into()),
        (Role::Source, NodeKind::Sensors, "source".into()),
    ];
    let sleepers: Vec<(Role, NodeKind, String)> = floors
        .iter()
        .map(|(n, k)| (Role::Sleep, *k, n.clone()))
        .collect();
    let mut merged = Merged::default();
    let mut uses: BTreeMap<String, (f64, f64, NodeUse)> = BTreeMap::new();
    let mut conditions = Vec::new();
    if cfg.io.backend == crate::config::IoBackend::Udp {
        conditions.push(format!(
            "io: UDP link to {} ({}): end to end counts from the box's sample instant and \
             includes both UDP hops and the sensors' polling phase ({} µs after the box's tick); \
             the bare chain has neither, so its ratio is not the stack's overhead",
            cfg.io.box_sensors_addr,
            match cfg.io.peer {
                crate::config::IoPeer::HilPeer => "railsteer hil-peer",
                crate::config::IoPeer::External => "an external box",
            },
            cfg.launch.sensors_phase_us
        ));
    }
    let mut baseline_loops = BTreeMap::new();
    for r in 0..rounds {
        tracing::info!("round {} of {rounds}: the stack for {each:.1} s", r + 1);
        let mut round_cfg = cfg.clone();
        round_cfg.launch.prefix = String::new();
        let t0 = monotonic_ns();
        let ran = launch(LaunchOptions {
            cfg: round_cfg,
            duration_s: Some(each),
            out: dir.join("stack"),
            status: false,
            faults: None,
        })?;
        let wall_s = (monotonic_ns() - t0) as f64 * 1e-9;
        if !ran.clean {
            bail!(
                "round {}: the stack did not run cleanly (see {})",
                r + 1,
                ran.dir.display()
            );
        }
        merged.add_dir(&ran.dir.join("timing"), "stack/")?;
        for k in NodeKind::ALL {
            if k == NodeKind::Plant && cfg.io.backend == crate::config::IoBackend::Udp {
                // The vehicle is behind the link (`hil-peer`): no node.
                continue;
            }
            let path = ran.dir.join("nodes").join(format!("{}.json", k.name()));
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("reading {}", path.display()))?;
            let rep: NodeReport = serde_json::from_str(&text)
                .with_context(|| format!("reading {}", path.display()))?;
            if r == 0 {
                conditions.push(format!("{}: {}", k.name(), rep.attestation.describe()));
            }
            let e = uses.entry(k.name().into()).or_insert((
                0.0,
                0.0,
                NodeUse {
                    cpu_pct: 0.0,
                    rss_mib: 0.0,
                    deadline_misses: 0,
                    lost_samples: 0,
                    loop_allocations: 0,
                    loop_loans: 0,
                },
            ));
            e.0 += rep.cpu_s;
            e.1 += wall_s;
            e.2.rss_mib = e.2.rss_mib.max(rep.rss_mib);
            e.2.deadline_misses += rep.deadline_misses;
            e.2.lost_samples += rep.lost_samples;
            // Its own code's: the loans' one allocation each is iceoryx2's.
            e.2.loop_allocations += rep.loop_allocations.saturating_sub(rep.loop_loans);
            e.2.loop_loans += rep.loop_loans;
        }
        tracing::info!("round {} of {rounds}: the bare iceoryx2 chain", r + 1);
        let rd = dir.join("baselines").join(format!("round-{}", r + 1));
        baseline_round(&cfg_path, &rd.join("chain"), &chain, each)?;
        merged.add_dir(&rd.join("chain").join("timing"), "raw/")?;
        tracing::info!("round {} of {rounds}: the bare sleep loop", r + 1);
        baseline_round(&cfg_path, &rd.join("floor"), &sleepers, each)?;
        merged.add_dir(&rd.join("floor").join("timing"), "floor/")?;
        for (sub, procs) in [("chain", &chain), ("floor", &sleepers)] {
            for (_, _, name) in procs.iter() {
                let p = rd.join(sub).join(format!("{name}.json"));
                if let Ok(text) = std::fs::read_to_string(&p) {
                    if let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) {
                        baseline_loops.insert(format!("{sub}/{name} round {}", r + 1), v);
                    }
                }
            }
        }
    }

    // The merged histograms, written and summarised.
    let hgrm_dir = dir.join("hgrm");
    std::fs::create_dir_all(&hgrm_dir)
        .with_context(|| format!("creating {}", hgrm_dir.display()))?;
    let mut histograms = BTreeMap::new();
    for (name, key) in names(&floors) {
        let Some(h) = merged.get(&key) else {
            continue;
        };
        let stem = name.replace(" -> ", "-to-").replace(' ', "-");
        timing::write_both(&hgrm_dir, &stem, h)?;
        histograms.insert(
            name,
            Hist {
                pc: timing::percentiles(h),
                file: format!("hgrm/{stem}.hgrm"),
            },
        );
    }
    let e2e = merged
        .get("stack/actuators.end-to-end")
        .context("the stack recorded no end-to-end latency")?;
    let raw = merged
        .get("raw/sink.end-to-end")
        .context("the bare chain recorded no end-to-end latency")?;
    let ratio_vs_raw_iceoryx2: BTreeMap<String, f64> = PERCENTILES
        .iter()
        .map(|(n, q)| (n.to_string(), at(e2e, *q) / at(raw, *q).max(1e-3)))
        .collect();
    let mut ratio_vs_sleep_floor = BTreeMap::new();
    for k in [NodeKind::Plant, NodeKind::Sensors, NodeKind::Supervisor] {
        let (Some(node), Some(f)) = (
            merged.get(&format!("stack/{}.lateness", k.name())),
            floor_of(&cfg, &floors, k).and_then(|f| merged.get(&format!("floor/{f}.lateness"))),
        ) else {
            continue;
        };
        ratio_vs_sleep_floor.insert(
            k.name().to_string(),
            PERCENTILES
                .iter()
                .map(|(n, q)| (n.to_string(), at(node, *q) / at(f, *q).max(1e-3)))
                .collect(),
        );
    }

    // The verdict.
    let hold_s = cfg.run.tick_us as f64 * 1e-6 / 2.0;
    let lag = |lat_us: f64| 360.0 * b.requirement_hz * (lat_us * 1e-6 + hold_s);
    let phase_lag_deg_at_3hz: BTreeMap<String, f64> = PERCENTILES
        .iter()
        .map(|(n, q)| (n.to_string(), lag(at(e2e, *q))))
        .collect();
    let verdict_lat_us = at(e2e, b.percentile / 100.0);
    let delay_s = verdict_lat_us * 1e-6 + hold_s;
    let crossings = control_analysis::crossovers(&cfg, 20.0);
    let verdict = judge(&b, &crossings, verdict_lat_us, hold_s);
    // The closed loop's response for the Bode plot, and its bandwidth.
    let mut freqs = vec![0.01];
    while *freqs.last().expect("non-empty") < 100.0 {
        let f = freqs.last().expect("non-empty") * 1.05;
        freqs.push(f);
    }
    let (resp, bw, roll) =
        control_analysis::reference_response(&cfg, "curve", 20.0, delay_s, &freqs);
    let (bandwidth_check, bandwidth_reason) = match bw {
        Some(f) if f >= b.requirement_hz => (
            "PASS".to_string(),
            format!("the offset follows its reference to -3 dB up to {f:.2} Hz"),
        ),
        Some(f) => (
            "FAIL".to_string(),
            format!(
                "the offset falls 3 dB below its DC response at {f:.3} Hz, below {} Hz{}",
                b.requirement_hz,
                roll.map_or(String::new(), |r| format!(
                    " (after a shelf it rolls off for good at {r:.2} Hz)"
                ))
            ),
        ),
        None => (
            "FAIL".to_string(),
            "no -3 dB point found up to 100 Hz".to_string(),
        ),
    };
    let p99_ratio = at(e2e, 0.99) / at(raw, 0.99).max(1e-3);
    let nodes = uses
        .into_iter()
        .map(|(k, (cpu, wall, mut u))| {
            u.cpu_pct = 100.0 * cpu / wall.max(1e-9);
            (k, u)
        })
        .collect();
    let summary = BenchSummary {
        duration_s: opts.duration_s,
        rounds,
        conditions,
        histograms,
        ratio_vs_raw_iceoryx2,
        ratio_vs_sleep_floor,
        phase_lag_deg_at_3hz,
        requirement_hz: b.requirement_hz,
        percentile: b.percentile,
        delay_us: delay_s * 1e6,
        phase_margin_deg: crossings
            .iter()
            .map(|c| Margin {
                point: c.point.clone(),
                wheelset: c.wheelset,
                frequency_hz: c.frequency_hz,
                phase_margin_deg: c.phase_margin_deg,
                margin_left_deg: c.margin_with_delay_deg(delay_s),
            })
            .collect(),
        min_phase_margin_deg: b.min_phase_margin_deg,
        latency_budget_us: verdict.budget_us,
        bandwidth_hz: bw,
        rolloff_hz: roll,
        bandwidth_check,
        bandwidth_reason,
        overhead_ratio_p99: p99_ratio,
        verdict: if verdict.pass { "PASS" } else { "FAIL" }.into(),
        reason: verdict.reason,
        nodes,
        baseline_loops,
    };
    write_outputs(&dir, &summary, &merged, &floors, (&freqs, &resp))?;
    Ok((dir, summary))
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

fn format_percentile(p: f64) -> String {
    if p >= 100.0 {
        "max".into()
    } else {
        format!("p{p}")
    }
}

fn write_outputs(
    dir: &Path,
    s: &BenchSummary,
    merged: &Merged,
    floors: &[(String, NodeKind)],
    (freqs, resp): (&[f64], &[num_complex::Complex64]),
) -> anyhow::Result<()> {
    let path = dir.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(s)?)
        .with_context(|| format!("writing {}", path.display()))?;
    let path = dir.join("report.txt");
    std::fs::write(&path, report(s)).with_context(|| format!("writing {}", path.display()))?;

    // Latency by percentile, one curve per histogram, the budget a line.
    let curves = [
        "sensors -> controller",
        "controller -> actuators",
        "actuators -> plant",
        "end to end",
        "raw source -> relay",
        "raw relay -> sink",
        "raw end to end",
        "plant lateness",
        "sensors lateness",
        "supervisor lateness",
    ];
    let mut series = Vec::new();
    let names = names(floors);
    let key_of = |n: &str| names.iter().find(|(a, _)| a == n).map(|(_, k)| k.clone());
    let floor_names: Vec<String> = floors.iter().map(|(n, _)| format!("floor {n}")).collect();
    for (i, name) in curves
        .iter()
        .map(|s| s.to_string())
        .chain(floor_names)
        .enumerate()
    {
        let Some(h) = key_of(&name).and_then(|k| merged.get(&k)) else {
            continue;
        };
        let points: Vec<(f64, f64)> = h
            .iter_quantiles(2)
            .map(|v| {
                (
                    v.quantile_iterated_to(),
                    v.value_iterated_to() as f64 * 1e-3,
                )
            })
            .filter(|(q, _)| *q > 0.0 && *q < 1.0)
            .map(|(q, v)| (1.0 / (1.0 - q), v.max(1.0)))
            .collect();
        series.push(crate::plot::Series {
            label: name.clone(),
            points,
            dashed: name.starts_with("raw") || name.starts_with("floor"),
            colour: i,
        });
    }
    let budget = s.latency_budget_us.max(0.01);
    crate::plot::log_chart(
        &dir.join("latency.png"),
        &format!(
            "Latency by percentile ({} rounds, {:.0} s of each); budget {budget:.0} µs for {}° margin",
            s.rounds, s.duration_s, s.min_phase_margin_deg
        ),
        "1 / (1 - percentile)",
        "latency (µs)",
        &series,
        true,
        &[],
        &[(budget, "end-to-end budget".into())],
    )
    .map_err(|e| anyhow::anyhow!(e))?;

    // Bode plot of the closed loop: wheelset 1's offset against its
    // reference, in the curving state, with the verdict's delay.
    let mag: Vec<(f64, f64)> = freqs
        .iter()
        .zip(resp)
        .map(|(&f, z)| (f, 20.0 * z.norm().max(1e-9).log10()))
        .collect();
    let mut unwrapped = Vec::new();
    let mut prev = 0.0f64;
    let mut turns = 0.0;
    for (&f, z) in freqs.iter().zip(resp) {
        let mut p = z.arg().to_degrees() + turns;
        while p - prev > 180.0 {
            p -= 360.0;
            turns -= 360.0;
        }
        while p - prev < -180.0 {
            p += 360.0;
            turns += 360.0;
        }
        prev = p;
        unwrapped.push((f, p));
    }
    let req = vec![(s.requirement_hz, format!("{} Hz", s.requirement_hz))];
    crate::plot::log_chart(
        &dir.join("bode.png"),
        "Closed loop, wheelset 1: offset / reference, magnitude (curving, with the measured delay)",
        "frequency (Hz)",
        "|y / r| (dB)",
        &[crate::plot::Series {
            label: "|y / r|".into(),
            points: mag,
            dashed: false,
            colour: 0,
        }],
        false,
        &req,
        &[(-3.0 + 20.0 * resp[0].norm().log10(), "-3 dB of DC".into())],
    )
    .map_err(|e| anyhow::anyhow!(e))?;
    crate::plot::log_chart(
        &dir.join("bode-phase.png"),
        "Closed loop, wheelset 1: offset / reference, phase (curving, with the measured delay)",
        "frequency (Hz)",
        "phase (°)",
        &[crate::plot::Series {
            label: "arg y / r".into(),
            points: unwrapped,
            dashed: false,
            colour: 1,
        }],
        false,
        &req,
        &[],
    )
    .map_err(|e| anyhow::anyhow!(e))?;
    Ok(())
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
    let row = |m: &BTreeMap<String, f64>| {
        PERCENTILES
            .iter()
            .map(|(n, _)| format!("{n} {:.2}", m.get(*n).copied().unwrap_or(f64::NAN)))
            .collect::<Vec<_>>()
            .join("  ")
    };
    let _ = writeln!(
        o,
        "\nend to end / raw iceoryx2 chain: {}",
        row(&s.ratio_vs_raw_iceoryx2)
    );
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
        "\nstack overhead: end-to-end p99 {:.2}x the bare chain's",
        s.overhead_ratio_p99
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
