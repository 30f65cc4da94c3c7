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

pub mod config;
pub mod interval;
mod output;
mod summary;

pub use config::BenchConfig;
pub use summary::{
    bandwidth_check, judge, report, BenchSummary, Hist, Margin, NodeUse, Verdict, WorstInterval,
};

use crate::process::chain::Role;
use crate::process::launch::{launch, LaunchOptions};
use anyhow::{bail, Context};
use hdrhistogram::Histogram;
use output::write_outputs;
use rand::seq::SliceRandom as _;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rt_core::exec::clock::monotonic_ns;
use rt_core::exec::timing;
use rt_core::param::ParamError;
use rt_core::NodeKind;
use stack::config::Config;
use stack::control_analysis;
use stack::node::report::NodeReport;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// What to bench.
pub struct BenchOptions {
    /// The stack's config (loaded and validated).
    pub cfg: Config,
    /// The verdict's (`[bench]`).
    pub bench: BenchConfig,
    /// Total measured time of the stack.
    pub duration_s: f64,
    /// Parent folder of the bench folder.
    pub out: PathBuf,
}

/// Histograms by name, merged over rounds, and the worst interval of each
/// (from the rounds' interval logs).
#[derive(Default)]
struct Merged(BTreeMap<String, Histogram<u64>>, BTreeMap<String, Worst>);

/// The interval of an `.hlog` with the largest value.
struct Worst {
    log: PathBuf,
    start_s: f64,
    histogram: Histogram<u64>,
}

impl Merged {
    fn add_dir(&mut self, timing_dir: &Path, tag: &str) -> anyhow::Result<()> {
        let Ok(entries) = std::fs::read_dir(timing_dir) else {
            return Ok(());
        };
        for e in entries.flatten() {
            let path = e.path();
            let ext = path.extension().and_then(|x| x.to_str());
            let stem = path
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or_default()
                .to_string();
            let key = format!("{tag}{stem}");
            match ext {
                Some("hdr") => {
                    let h = timing::read_hdr(&path)?;
                    let slot = self.0.entry(key).or_insert_with(timing::empty);
                    slot.add(&h)
                        .map_err(|e| anyhow::anyhow!("merging {}: {e:?}", path.display()))?;
                }
                Some("hlog") => {
                    let Some(iv) = timing::read_hlog(&path)?
                        .into_iter()
                        .max_by_key(|iv| iv.histogram.max())
                    else {
                        continue;
                    };
                    let worse = self
                        .1
                        .get(&key)
                        .is_none_or(|w| iv.histogram.max() > w.histogram.max());
                    if worse {
                        self.1.insert(
                            key,
                            Worst {
                                log: path.clone(),
                                start_s: iv.start_s,
                                histogram: iv.histogram,
                            },
                        );
                    }
                }
                _ => {}
            }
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
        // One iceoryx2 call each (a subscriber's drain, a publish).
        for (m, what) in [("ipc-receive", "receive"), ("ipc-send", "send")] {
            v.push((
                format!("{} {what}", k.name()),
                format!("stack/{}.{m}", k.name()),
            ));
        }
    }
    for role in ["source", "relay", "sink"] {
        for (m, what) in [("ipc-receive", "receive"), ("ipc-send", "send")] {
            v.push((format!("raw {role} {what}"), format!("raw/{role}.{m}")));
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
        let child = rt_core::exec::domain::without_inherited_fds(&mut Command::new(&exe))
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

/// What the rounds measured: the merged histograms, each node's use, the
/// conditions of the run and the baselines' loop counts.
struct Measured {
    merged: Merged,
    uses: BTreeMap<String, (f64, f64, NodeUse)>,
    conditions: Vec<String>,
    baseline_loops: BTreeMap<String, serde_json::Value>,
    paired: Paired,
}

/// Runs `rounds` rounds of `each` seconds of the stack, the bare chain and
/// the sleep loops on `floors`, into `dir`.
fn measure(
    (cfg, bench): (&Config, &BenchConfig),
    dir: &Path,
    cfg_path: &Path,
    (rounds, each): (usize, f64),
    floors: &[(String, NodeKind)],
) -> anyhow::Result<Measured> {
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
    if cfg.io.backend == stack::config::IoBackend::Udp {
        conditions.push(format!(
            "io: UDP link to {} ({}): end to end counts from the box's sample instant and \
             includes both UDP hops and the sensors' polling phase ({} µs after the box's tick); \
             the bare chain has neither, so its ratio is not the stack's overhead",
            cfg.io.box_sensors_addr,
            match cfg.io.peer {
                stack::config::IoPeer::HilPeer => "railsteer hil-peer",
                stack::config::IoPeer::External => "an external box",
            },
            cfg.launch.sensors_phase_us
        ));
    }
    let mut baseline_loops = BTreeMap::new();
    let mut paired = Paired::default();
    let mut rng = ChaCha8Rng::seed_from_u64(bench.seed);
    for r in 0..rounds {
        // The three in a shuffled order: no one of them always follows the
        // same one (a launch's exit, say, and what it leaves behind).
        let mut order = [Part::Stack, Part::Chain, Part::Floor];
        order.shuffle(&mut rng);
        let rd = dir.join("baselines").join(format!("round-{}", r + 1));
        for part in order {
            match part {
                Part::Stack => {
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
                        load: false,
                    })?;
                    let wall_s = (monotonic_ns() - t0) as f64 * 1e-9;
                    if !ran.clean {
                        bail!(
                            "round {}: the stack did not run cleanly (see {})",
                            r + 1,
                            ran.dir.display()
                        );
                    }
                    let timing_dir = ran.dir.join("timing");
                    merged.add_dir(&timing_dir, "stack/")?;
                    paired
                        .stack
                        .push(round_hist(&timing_dir, "actuators.end-to-end")?);
                    add_uses(cfg, &ran.dir, r, wall_s, &mut uses, &mut conditions)?;
                }
                Part::Chain => {
                    tracing::info!("round {} of {rounds}: the bare iceoryx2 chain", r + 1);
                    baseline_round(cfg_path, &rd.join("chain"), &chain, each)?;
                    let timing_dir = rd.join("chain").join("timing");
                    merged.add_dir(&timing_dir, "raw/")?;
                    paired.raw.push(round_hist(&timing_dir, "sink.end-to-end")?);
                }
                Part::Floor => {
                    tracing::info!("round {} of {rounds}: the bare sleep loop", r + 1);
                    baseline_round(cfg_path, &rd.join("floor"), &sleepers, each)?;
                    merged.add_dir(&rd.join("floor").join("timing"), "floor/")?;
                }
            }
        }
        paired.order.push(order.map(Part::name).join(", "));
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

    Ok(Measured {
        merged,
        uses,
        conditions,
        baseline_loops,
        paired,
    })
}

/// The three measurements of a round.
#[derive(Debug, Clone, Copy)]
enum Part {
    Stack,
    Chain,
    Floor,
}

impl Part {
    fn name(self) -> &'static str {
        match self {
            Part::Stack => "stack",
            Part::Chain => "chain",
            Part::Floor => "floor",
        }
    }
}

/// Each round's end-to-end histogram of the stack and of the bare chain,
/// and the order the round ran its parts in.
#[derive(Default)]
struct Paired {
    stack: Vec<Histogram<u64>>,
    raw: Vec<Histogram<u64>>,
    order: Vec<String>,
}

/// A round's histogram `stem` from its timing folder.
fn round_hist(timing_dir: &Path, stem: &str) -> anyhow::Result<Histogram<u64>> {
    let path = timing_dir.join(format!("{stem}.hdr"));
    timing::read_hdr(&path).with_context(|| format!("reading {}", path.display()))
}

/// Adds a stack round's node reports (CPU, memory, misses) to `uses`; the
/// first round's also give the conditions (each node's real-time set-up).
fn add_uses(
    cfg: &Config,
    run_dir: &Path,
    r: usize,
    wall_s: f64,
    uses: &mut BTreeMap<String, (f64, f64, NodeUse)>,
    conditions: &mut Vec<String>,
) -> anyhow::Result<()> {
    for k in NodeKind::ALL {
        if k == NodeKind::Plant && cfg.io.backend == stack::config::IoBackend::Udp {
            // The vehicle is behind the link (`hil-peer`): no node.
            continue;
        }
        let path = run_dir.join("nodes").join(format!("{}.json", k.name()));
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let rep: NodeReport =
            serde_json::from_str(&text).with_context(|| format!("reading {}", path.display()))?;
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
    Ok(())
}

/// The merged histograms of `names`, written to `dir`/hgrm and summarised.
fn write_histograms(
    dir: &Path,
    floors: &[(String, NodeKind)],
    merged: &Merged,
) -> anyhow::Result<BTreeMap<String, Hist>> {
    let hgrm_dir = dir.join("hgrm");
    std::fs::create_dir_all(&hgrm_dir)
        .with_context(|| format!("creating {}", hgrm_dir.display()))?;
    let mut histograms = BTreeMap::new();
    for (name, key) in names(floors) {
        let Some(h) = merged.get(&key) else {
            continue;
        };
        let stem = name.replace(" -> ", "-to-").replace(' ', "-");
        timing::write_both(&hgrm_dir, &stem, h)?;
        let worst_interval = merged.1.get(&key).map(|w| {
            let p = timing::percentiles(&w.histogram);
            WorstInterval {
                log: w
                    .log
                    .strip_prefix(dir)
                    .unwrap_or(&w.log)
                    .display()
                    .to_string(),
                start_s: w.start_s,
                max_us: p.max_us,
                p99_us: p.p99_us,
                count: p.count,
            }
        });
        histograms.insert(
            name,
            Hist {
                pc: timing::percentiles(h),
                file: format!("hgrm/{stem}.hgrm"),
                worst_interval,
            },
        );
    }
    Ok(histograms)
}

/// Runs the bench and writes its folder; returns the folder and summary.
pub fn run(opts: BenchOptions) -> anyhow::Result<(PathBuf, BenchSummary)> {
    let cfg = opts.cfg;
    let b = opts.bench.clone();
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
    let Measured {
        merged,
        uses,
        conditions,
        baseline_loops,
        paired,
    } = measure((&cfg, &b), &dir, &cfg_path, (rounds, each), &floors)?;
    let histograms = write_histograms(&dir, &floors, &merged)?;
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
    let (bandwidth_check, bandwidth_reason) = bandwidth_check(b.requirement_hz, bw, roll);
    let p99_ratio = at(e2e, 0.99) / at(raw, 0.99).max(1e-3);
    let quantiles: Vec<f64> = PERCENTILES.iter().map(|(_, q)| *q).collect();
    let intervals = interval::ratio_intervals(
        &paired.stack,
        &paired.raw,
        &quantiles,
        (b.bootstrap_resamples, b.confidence, b.seed),
        at,
    );
    let ratio_interval_vs_raw_iceoryx2: BTreeMap<String, interval::RatioInterval> = PERCENTILES
        .iter()
        .zip(intervals)
        .map(|((n, _), iv)| (n.to_string(), iv))
        .collect();
    let p99_high = ratio_interval_vs_raw_iceoryx2["p99"].high;
    let overhead_pass = p99_high <= b.max_overhead_ratio;
    let overhead_reason = format!(
        "end-to-end p99 {p99_ratio:.2}x the bare iceoryx2 chain's, {:.0} % interval [{:.2}, \
         {p99_high:.2}] over {rounds} rounds: its upper bound is {} the {:.2}x allowed",
        100.0 * b.confidence,
        ratio_interval_vs_raw_iceoryx2["p99"].low,
        if overhead_pass { "within" } else { "beyond" },
        b.max_overhead_ratio
    );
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
        round_order: paired.order,
        ratio_interval_vs_raw_iceoryx2,
        confidence: b.confidence,
        overhead_ratio_p99: p99_ratio,
        overhead_ratio_p99_high: p99_high,
        overhead_check: if overhead_pass { "PASS" } else { "FAIL" }.into(),
        verdict: if verdict.pass && overhead_pass {
            "PASS"
        } else {
            "FAIL"
        }
        .into(),
        reason: if overhead_pass {
            verdict.reason
        } else {
            format!(
                "{}; and the stack's overhead: {overhead_reason}",
                verdict.reason
            )
        },
        overhead_reason,
        nodes,
        baseline_loops,
    };
    write_outputs(&dir, &summary, &merged, &floors, (&freqs, &resp))?;
    Ok((dir, summary))
}
