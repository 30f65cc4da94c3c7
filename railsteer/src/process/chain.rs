//! The benchmark's baselines, with nothing of railsteer around them:
//!
//! - a bare iceoryx2 chain with the stack's hops (source → relay → sink,
//!   like sensors → controller → actuators), its payloads (a
//!   [`SensorFrame`], then a [`ControlCommand`]), its wake-up scheme (the
//!   source on an absolute 1 kHz timer at the sensors' phase, relay and
//!   sink woken by an iceoryx2 event) and its real-time set-up; each hop
//!   only copies the stamps, and times its iceoryx2 calls as the nodes
//!   time theirs (`ipc-receive`, `ipc-send`);
//! - a bare 1 kHz absolute-time sleep loop, the machine's scheduling floor
//!   (what cyclictest measures), on each CPU set the stack uses.
//!
//! Each role is a process, `railsteer bench-node <role>`, started by
//! `railsteer bench`. The loops are written against iceoryx2's own API
//! (not `rt_core::ipc`), so what they measure is iceoryx2 and the kernel,
//! and they record into the same off-path timing queue as the nodes.

use anyhow::{bail, Context};
use iceoryx2::prelude::*;
use rt_core::exec::alloc::LoopGuard;
use rt_core::exec::clock::monotonic_ns;
use rt_core::exec::timing::{self, Metric};
use rt_core::msg::{ControlCommand, Header, SensorFrame};
use stack::config::Config;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Duration;

/// What a baseline process does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Role {
    /// Publishes a frame every millisecond at the sensors' phase.
    Source,
    /// Woken by the source, publishes a command carrying the frame's origin.
    Relay,
    /// Woken by the relay: the end of the chain.
    Sink,
    /// A bare absolute-time 1 kHz sleep loop.
    Sleep,
}

impl Role {
    /// The name in file names.
    pub fn name(self) -> &'static str {
        match self {
            Role::Source => "source",
            Role::Relay => "relay",
            Role::Sink => "sink",
            Role::Sleep => "sleep",
        }
    }
}

/// The arguments of one baseline process.
#[derive(Debug, Clone)]
pub struct ChainArgs {
    /// What it does.
    pub role: Role,
    /// The run's config (real-time set-up and phases).
    pub cfg: Config,
    /// Whose `[launch.<node>]` real-time set-up it takes.
    pub rt_of: rt_core::NodeKind,
    /// The iceoryx2 prefix of this round.
    pub prefix: String,
    /// Where its histograms go (`timing/<name>.<metric>.hdr`).
    pub dir: PathBuf,
    /// The file name stem.
    pub name: String,
    /// When to start measuring and when to stop (monotonic ns).
    pub start_ns: u64,
    /// See `start_ns`.
    pub end_ns: u64,
    /// The bench's pid: the process exits when its parent is another one.
    pub parent_pid: u32,
}

const FRAME: &str = "chain/frame";

/// Samples this process loaned from iceoryx2 in its loop (iceoryx2 0.10
/// allocates once in each loan).
static LOANS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
const COMMAND: &str = "chain/command";

fn iox_config(prefix: &str) -> anyhow::Result<iceoryx2::config::Config> {
    let mut config = iceoryx2::config::Config::default();
    config.global.prefix = FileName::new(prefix.as_bytes())
        .map_err(|e| anyhow::anyhow!("iceoryx2 prefix `{prefix}`: {e:?}"))?;
    Ok(config)
}

/// Runs one baseline process; returns its exit code.
pub fn run(args: &ChainArgs) -> anyhow::Result<i32> {
    nix::sys::prctl::set_pdeathsig(nix::sys::signal::Signal::SIGTERM)
        .context("setting the parent-death signal")?;
    if nix::unistd::getppid().as_raw() as u32 != args.parent_pid {
        bail!("the bench (pid {}) is gone", args.parent_pid);
    }
    let lease = if args.role == Role::Sleep {
        None
    } else {
        Some(rt_core::exec::domain::DomainLease::join(
            &args.dir,
            &args.prefix,
            Some(args.parent_pid),
        )?)
    };
    let result = run_inner(args);
    if let Some(l) = lease {
        l.leave();
    }
    result
}

fn run_inner(args: &ChainArgs) -> anyhow::Result<i32> {
    let stop = rt_core::exec::stop_flag()?;
    let recorder = timing::Histograms::start().context("starting the timing thread")?;
    let probe = recorder.probe();
    let l = &args.cfg.launch;
    match args.role {
        Role::Sleep => {
            let (att, hold) = rt_core::exec::rt::apply(&args.name, l.rt(args.rt_of), l.dma_latency);
            let _hold = hold;
            write_attestation(args, &att)?;
            let guard = LoopGuard::enter();
            every_period(args, 0, &probe, &stop, |_| {});
            drop(guard);
        }
        role => {
            let config = iox_config(&args.prefix)?;
            let node_name = NodeName::new(&args.name)
                .map_err(|e| anyhow::anyhow!("node name `{}`: {e:?}", args.name))?;
            let node = NodeBuilder::new()
                .name(&node_name)
                .config(&config)
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc::Service>()
                .map_err(|e| anyhow::anyhow!("creating the iceoryx2 node: {e:?}"))?;
            chain_role(&node, role, args, &probe, &stop)?;
        }
    }
    let timing::Drained {
        histograms: hist,
        interval_logs,
        dropped,
        ..
    } = recorder.finish();
    let counts = serde_json::json!({
        "loop_allocations": rt_core::exec::alloc::loop_allocations(),
        "loop_loans": LOANS.load(Ordering::Relaxed),
        "timing_dropped": dropped,
    });
    let path = args.dir.join(format!("{}.json", args.name));
    std::fs::write(&path, serde_json::to_string_pretty(&counts)?)
        .with_context(|| format!("writing {}", path.display()))?;
    let timing_dir = args.dir.join("timing");
    std::fs::create_dir_all(&timing_dir)
        .with_context(|| format!("creating {}", timing_dir.display()))?;
    for (metric, h) in &hist {
        timing::write_both(&timing_dir, &format!("{}.{metric}", args.name), h)?;
    }
    for (metric, log) in &interval_logs {
        timing::write_hlog(&timing_dir, &format!("{}.{metric}", args.name), log)?;
    }
    if dropped > 0 {
        tracing::warn!(name = args.name, dropped, "timing samples dropped");
    }
    Ok(0)
}

/// Wakes on the absolute 1 kHz period at `phase_ns` from `start_ns` to
/// `end_ns` (or a stop signal), records each wake-up's lateness and runs
/// `body` with the wake-up time; a late wake-up skips the releases it
/// missed, as the nodes do.
fn every_period(
    args: &ChainArgs,
    phase_ns: u64,
    probe: &timing::Probe,
    stop: &std::sync::atomic::AtomicBool,
    mut body: impl FnMut(u64),
) {
    let period = args.cfg.run.tick_us * 1000;
    let mut k = args.start_ns.saturating_sub(phase_ns) / period + 1;
    while !stop.load(Ordering::Relaxed) {
        let release = k * period + phase_ns;
        if release >= args.end_ns {
            break;
        }
        rt_core::exec::clock::sleep_until(release);
        let woke = monotonic_ns();
        let late = woke.saturating_sub(release);
        probe.record(Metric::Lateness, late);
        body(woke);
        k += late / period + 1;
    }
}

fn write_attestation(args: &ChainArgs, att: &rt_core::exec::rt::Attestation) -> anyhow::Result<()> {
    let path = args.dir.join(format!("{}.attestation.json", args.name));
    std::fs::write(&path, serde_json::to_string_pretty(att)?)
        .with_context(|| format!("writing {}", path.display()))
}

macro_rules! iox {
    ($what:expr, $e:expr) => {
        $e.map_err(|e| anyhow::anyhow!("{}: {e:?}", $what))?
    };
}

fn pubsub<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    node: &Node<ipc::Service>,
    topic: &str,
) -> anyhow::Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
> {
    let name = iox!(topic, ServiceName::new(topic));
    Ok(iox!(
        format!("service `{topic}`"),
        node.service_builder(&name)
            .publish_subscribe::<T>()
            .subscriber_max_buffer_size(64)
            .open_or_create()
    ))
}

fn event(
    node: &Node<ipc::Service>,
    topic: &str,
) -> anyhow::Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>> {
    let name = iox!(topic, ServiceName::new(topic));
    Ok(iox!(
        format!("event `{topic}`"),
        node.service_builder(&name).event().open_or_create()
    ))
}

fn chain_role(
    node: &Node<ipc::Service>,
    role: Role,
    args: &ChainArgs,
    probe: &timing::Probe,
    stop: &std::sync::atomic::AtomicBool,
) -> anyhow::Result<()> {
    let l = &args.cfg.launch;
    // Ports first (allocation allowed), then the real-time set-up, then
    // the loop.
    match role {
        Role::Source => {
            let publisher = iox!(
                "frame publisher",
                pubsub::<SensorFrame>(node, FRAME)?
                    .publisher_builder()
                    .create()
            );
            let notifier = iox!(
                "frame notifier",
                event(node, FRAME)?.notifier_builder().create()
            );
            let (att, _hold) =
                rt_core::exec::rt::apply(&args.name, l.rt(args.rt_of), l.dma_latency);
            write_attestation(args, &att)?;
            let phase = l.sensors_phase_us * 1000;
            let tick_ns = args.cfg.run.tick_us * 1000;
            // Counted from the second step on: the first connects the
            // ports of the other processes, which iceoryx2 allocates for.
            let mut guard = None;
            let mut seq = 0;
            every_period(args, phase, probe, stop, |woke| {
                seq += 1;
                let frame = SensorFrame {
                    header: Header {
                        seq,
                        stamp_ns: woke,
                        // As the stack's sensors do: the origin is the
                        // instant of the plant tick the sample belongs to
                        // (its release on the period grid, the sensors'
                        // phase before this wake-up), so both end-to-end
                        // histograms start from the same instant.
                        origin_ns: woke.saturating_sub(phase) / tick_ns * tick_ns,
                    },
                    ..SensorFrame::default()
                };
                probe.time(Metric::Send, || {
                    send(&publisher, frame, guard.is_some());
                    let _ = notifier.notify();
                });
                guard.get_or_insert_with(LoopGuard::enter);
            });
            drop(guard);
        }
        Role::Relay | Role::Sink => {
            let subscriber = iox!(
                "subscriber",
                if role == Role::Relay {
                    pubsub::<SensorFrame>(node, FRAME)?
                        .subscriber_builder()
                        .create()
                        .map(Either::Frame)
                } else {
                    pubsub::<ControlCommand>(node, COMMAND)?
                        .subscriber_builder()
                        .create()
                        .map(Either::Command)
                }
            );
            let listener = iox!(
                "listener",
                event(node, if role == Role::Relay { FRAME } else { COMMAND })?
                    .listener_builder()
                    .create()
            );
            let out = if role == Role::Relay {
                Some((
                    iox!(
                        "command publisher",
                        pubsub::<ControlCommand>(node, COMMAND)?
                            .publisher_builder()
                            .create()
                    ),
                    iox!(
                        "command notifier",
                        event(node, COMMAND)?.notifier_builder().create()
                    ),
                ))
            } else {
                None
            };
            let (att, _hold) =
                rt_core::exec::rt::apply(&args.name, l.rt(args.rt_of), l.dma_latency);
            write_attestation(args, &att)?;
            // Counted from the second sample on (see the source).
            let mut guard = None;
            let mut seq = 0;
            while !stop.load(Ordering::Relaxed) && monotonic_ns() < args.end_ns {
                let mut woken = false;
                let _ = listener.timed_wait(|_| woken = true, Duration::from_millis(5));
                if !woken {
                    continue;
                }
                let now = monotonic_ns();
                // The newest sample's stamps (the stack's subscribers keep
                // the newest too).
                let mut newest: Option<Header> = None;
                probe.time(Metric::Receive, || match &subscriber {
                    Either::Frame(s) => {
                        while let Ok(Some(x)) = s.receive() {
                            newest = Some(x.header);
                        }
                    }
                    Either::Command(s) => {
                        while let Ok(Some(x)) = s.receive() {
                            newest = Some(x.header);
                        }
                    }
                });
                let Some(h) = newest else {
                    continue;
                };
                probe.record(Metric::Hop, now.saturating_sub(h.stamp_ns));
                if let Some((publisher, notifier)) = &out {
                    seq += 1;
                    let stamp = monotonic_ns();
                    let c = ControlCommand {
                        header: Header {
                            seq,
                            stamp_ns: stamp,
                            origin_ns: h.origin_ns,
                        },
                        ..ControlCommand::default()
                    };
                    probe.time(Metric::Send, || {
                        send(publisher, c, guard.is_some());
                        let _ = notifier.notify();
                    });
                } else {
                    probe.record(Metric::EndToEnd, monotonic_ns().saturating_sub(h.origin_ns));
                }
                guard.get_or_insert_with(LoopGuard::enter);
            }
            drop(guard);
        }
        // The sleep loop has no ports; `run_inner` runs it.
        Role::Sleep => {}
    }
    Ok(())
}

/// Loans a sample, writes `value` and sends it, counting the loan when
/// the loop's allocations are being counted (`counted`).
fn send<T: std::fmt::Debug + ZeroCopySend + Copy + 'static>(
    publisher: &iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    value: T,
    counted: bool,
) {
    if counted {
        LOANS.fetch_add(1, Ordering::Relaxed);
    }
    if let Ok(slot) = publisher.loan_uninit() {
        let _ = slot.write_payload(value).send();
    }
}

enum Either {
    Frame(iceoryx2::port::subscriber::Subscriber<ipc::Service, SensorFrame, ()>),
    Command(iceoryx2::port::subscriber::Subscriber<ipc::Service, ControlCommand, ()>),
}

/// Where a round's baseline processes keep their files.
pub fn timing_file(dir: &Path, name: &str, metric: &str) -> PathBuf {
    dir.join("timing").join(format!("{name}.{metric}.hdr"))
}
