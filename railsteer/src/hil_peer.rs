//! `railsteer hil-peer`: the vehicle behind a UDP I/O link, as a HIL
//! simulator presents it. It is not part of the iceoryx2 set: the sensors
//! and actuators nodes (`io.backend = "udp"`) talk to it over real sockets
//! exactly as they would to a real-time I/O box (`docs/io-datagram.md`).
//!
//! Inside, the same parts as simulation mode, on the real clock at 1 kHz:
//! the plant, the simulated sensors (their noise and sampling), and the
//! actuators' force servos with the box's own watchdog. Each tick:
//!
//! 1. the newest valid demand (force and permit per actuator) is read;
//! 2. the servos step towards it; a permit not renewed by a demand within
//!    `actuators.permit-timeout-ms` is no permit, so the forces ramp to
//!    zero by themselves when the vehicle side falls silent;
//! 3. the plant publishes its state and integrates one tick with those
//!    forces (a force computed from the sample of tick k acts from tick
//!    k + 1, as in simulation mode);
//! 4. the sensors measure the state the plant published, stamped with
//!    its plant time's instant: one measurement datagram per tick of
//!    plant time (after a late wake-up, one for each tick caught up);
//! 5. the servos' stroke and force: one feedback datagram.
//!
//! The car is held at its start until the first demand arrives (the
//! vehicle side sends them once its run begins). The peer ends on SIGINT or
//! SIGTERM, or when demands have stopped for `io.peer-quiet-s`, and writes
//! its own run folder: the time series, plots and summary of the physics,
//! and `peer.json` with the link's counters.

use anyhow::Context;
use iolink::{Counters, Demand, Feedback, Link, Measurement};
use plant::node::PlantNode;
use rt_core::exec::clock::{monotonic_ns, RunClock};
use rt_core::exec::rt::{self, Attestation};
use rt_core::msg::{ActuatorState, ControlCommand, Header, Mode, Permit, SensorFrame};
use rt_core::node::Node;
use rt_core::port::{Publisher, SendError, Subscriber};
use sensors::SensorsNode;
use serde::{Deserialize, Serialize};
use stack::config::Config;
use stack::graph::{self, LocalTransport, Transport};
use stack::node::report::PlantReport;
use stack::parts::build_plant;
use stack::record::{ActiveRow, TimeSeries};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// How the peer runs.
pub struct PeerOptions {
    /// The config: the scenario, the sensors' and servos' models, `[io]`.
    pub cfg: Config,
    /// The run folder to write (it exists).
    pub dir: PathBuf,
    /// The run's zero on `CLOCK_MONOTONIC` (a launch passes its own, so the
    /// peer's times compare with the nodes').
    pub epoch_ns: u64,
    /// Raised by a signal: stop.
    pub stop: Arc<AtomicBool>,
}

/// What the peer reports (`peer.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct PeerReport {
    /// Why it ended.
    pub ended: String,
    /// Ticks simulated (the car moving).
    pub ticks: u64,
    /// Allocations the 1 kHz loop made once the car moved (the rule:
    /// none).
    pub loop_allocations: u64,
    /// Ticks held at the start, waiting for the first demand.
    pub held_ticks: u64,
    /// Periods that passed while the peer was late (caught up, with the
    /// forces last received).
    pub deadline_misses: u64,
    /// Run time of the first simulated tick, ns.
    pub run_start_ns: u64,
    /// Periods (those a late wake-up missed included) in which the box's
    /// watchdog had withdrawn the permit of an actuator the last demand had
    /// permitted.
    pub watchdog_ticks: u64,
    /// The demand link (received from the actuators node; feedback sent).
    pub demands: Counters,
    /// The measurement link (sent to the sensors node).
    pub measurements: Counters,
    /// What the peer's real-time set-up got (`[launch.plant]`).
    pub attestation: Attestation,
}

/// The sensors' output, sent as measurement datagrams.
struct MeasurementOut {
    link: Link<(), Measurement>,
    epoch_ns: u64,
}

impl Publisher<SensorFrame> for MeasurementOut {
    fn send(&mut self, f: &SensorFrame) -> Result<(), SendError> {
        let m = Measurement {
            offset_a_m: f.offset_a_m,
            offset_b_m: f.offset_b_m,
            yaw_rate_radps: f.bogie_yaw_rate_radps,
            speed_mps: f.speed_mps,
            position_m: f.odometer_m,
            valid: f.valid,
        };
        let now = monotonic_ns();
        self.link.send(&m, f.header.origin_ns + self.epoch_ns, now);
        Ok(())
    }
}

/// Runs the peer until it is stopped; writes its run folder.
pub fn run(opts: PeerOptions) -> anyhow::Result<PeerReport> {
    let cfg = &opts.cfg;
    let io = &cfg.io;
    let clock = RunClock::new(opts.epoch_ns);
    let tick_ns = cfg.run.tick_us * 1000;
    let ticks_planned = (cfg.run.duration_s * 1e9 / tick_ns as f64).round() as u64;
    let every = cfg.run.record_interval_ms * 1_000_000 / tick_ns;

    let measurement_link: Link<(), Measurement> = stack::node::io::bind(
        "io.box-sensors-addr",
        io.box_sensors_addr,
        io.sensors_addr,
        0,
    )?;
    let mut demand_link: Link<Demand, Feedback> = stack::node::io::bind(
        "io.box-actuators-addr",
        io.box_actuators_addr,
        io.actuators_addr,
        io.max_age_ns(),
    )?;

    // The box's side of the graph: the plant, its sensors (sending
    // measurement datagrams instead of frames) and the actuators' servos,
    // fed by the demand link, on in-process topics.
    let mut x = LocalTransport::new(None);
    let wired = "the peer's graph has one publisher per topic";
    let mut plant = graph::plant(cfg, &mut x, plant::Variant::Active)?;
    let outer_is_left = plant.plant().track().dominant_curvature_1pm() >= 0.0;
    let backend = graph::sim_actuators(cfg, &mut x)?;
    let mut servos = graph::actuators(cfg, &mut x, backend)?;
    let mut command_tx = x.publisher::<ControlCommand>().expect(wired);
    let mut permit_tx = x.publisher::<Permit>().expect(wired);
    let mut feedback_rx = x.observer::<ActuatorState>();
    let mut sensors = SensorsNode::new(
        graph::sim_sensors(cfg, &mut x)?,
        MeasurementOut {
            link: measurement_link,
            epoch_ns: opts.epoch_ns,
        },
    );
    let mut recorder = TimeSeries::new(outer_is_left, (ticks_planned / every + 2) as usize);

    let (attestation, hold) = rt::apply("hil-peer", &cfg.launch.plant, cfg.launch.dma_latency);
    if !attestation.complete() {
        tracing::warn!(refused = ?attestation.refused, "hil-peer: real-time set-up refused");
    }

    let timeout_ns = (cfg.actuators.permit_timeout_ms * 1e6) as u64;
    let quiet_ns = (io.peer_quiet_s * 1e9) as u64;
    let mut demand = Demand::default();
    let mut last_demand_ns: Option<u64> = None;
    let mut run_start_ns = None;
    let (mut tick, mut held, mut misses, mut watchdog_ticks) = (0u64, 0u64, 0u64, 0u64);
    let mut feedback = ActuatorState::default();
    let observe = |recorder: &mut TimeSeries, plant: &PlantNode<_, _>, a: &ActuatorState| {
        // The box knows permits, not the supervisor's mode, nor the
        // controller's references (a launch fills both in).
        let mode = if a.enabled.iter().any(|&e| e != 0) {
            Mode::Active
        } else {
            Mode::Passive
        };
        recorder.record(
            plant.plant(),
            Some(ActiveRow::of(mode as u8, None, Some(a))),
        )
    };
    observe(&mut recorder, &plant, &feedback);
    let mut k = clock.now() / tick_ns + 1;
    // Counted from the first demand on (the hold is start-up).
    let mut counting = None;
    let ended = loop {
        let release = k * tick_ns;
        clock.sleep_until(release);
        let now = clock.now();
        if opts.stop.load(Ordering::Relaxed) {
            break None;
        }
        let behind = now.saturating_sub(release) / tick_ns;
        misses += behind;
        k += behind + 1;
        let mono = now + opts.epoch_ns;
        // 1. The newest valid demand.
        if let Some(d) = demand_link.poll(mono) {
            demand = d.payload;
            last_demand_ns = Some(now);
            let header = Header {
                seq: d.seq,
                stamp_ns: now,
                origin_ns: d.sample_ns.saturating_sub(opts.epoch_ns),
            };
            let _ = command_tx.send(&ControlCommand {
                header,
                force_n: demand.force_n,
                ..ControlCommand::default()
            });
            let _ = permit_tx.send(&Permit {
                header,
                permit: demand.permit,
                ..Permit::default()
            });
        }
        if let Some(at) = last_demand_ns {
            if now.saturating_sub(at) > quiet_ns {
                break Some(io.peer_quiet_s);
            }
            if now.saturating_sub(at) >= timeout_ns && demand.permit.iter().any(|&p| p != 0) {
                // Every period of the quiet time, the ones a late wake-up
                // missed too: the watchdog held the servos through them.
                watchdog_ticks += 1 + behind;
            }
        }
        // 2. The servos (their permit watchdog inside).
        servos.step(now);
        // 3. The plant: held until the first demand, then on the clock; a
        //    late wake-up catches up the periods it missed (bounded).
        // 4. The measurements: one per tick of plant time, of the state
        //    the plant published at that tick, stamped with that tick's
        //    instant however late this wake-up. So samples are never
        //    closer than a tick, and none is skipped (a box samples every
        //    period; the sensors' noise runs as in simulation mode).
        if last_demand_ns.is_none() {
            plant.hold(now);
            held += 1;
            sensors.step(now);
        } else {
            if counting.is_none() {
                counting = Some(rt_core::exec::alloc::LoopGuard::enter());
            }
            let start = *run_start_ns.get_or_insert(now);
            for _ in 0..=behind.min(20) {
                // The truth of each tick carries that tick's instant, and
                // the sensors sample it there.
                let at = start + tick * tick_ns;
                plant.step(at);
                sensors.step(at);
                tick += 1;
                if let Some(a) = feedback_rx.peek() {
                    feedback = a;
                }
                if tick <= ticks_planned && tick.is_multiple_of(every) {
                    observe(&mut recorder, &plant, &feedback);
                }
            }
        }
        // 5. The feedback.
        if let Some(a) = feedback_rx.latest() {
            feedback = a;
            demand_link.send(
                &Feedback {
                    stroke_m: a.stroke_m,
                    force_n: a.force_n,
                },
                mono,
                monotonic_ns(),
            );
        }
    };
    drop(counting);
    let ended = match ended {
        None => "stopped by a signal".to_string(),
        Some(s) => format!("no demand for {s} s"),
    };
    drop(hold);
    // The time series covers the scenario: a peer stopped before its end
    // adds the state at the stop; one that ran on past it (the vehicle
    // side stops after the scenario, then the peer) keeps the scenario's
    // rows, not the passive drift after the withdrawal.
    if tick < ticks_planned && !tick.is_multiple_of(every) {
        observe(&mut recorder, &plant, &feedback);
    }
    let report = PeerReport {
        ended,
        ticks: tick,
        loop_allocations: rt_core::exec::alloc::loop_allocations(),
        held_ticks: held,
        deadline_misses: misses,
        run_start_ns: run_start_ns.unwrap_or(0),
        watchdog_ticks,
        demands: demand_link.counters(),
        measurements: sensors_counters(&sensors),
        attestation,
    };
    let rows = recorder.into_rows();
    write_folder(
        &opts.dir,
        cfg,
        &report,
        rows,
        outer_is_left,
        tick.min(ticks_planned),
    )?;
    Ok(report)
}

fn sensors_counters<B: sensors::Backend>(s: &SensorsNode<B, MeasurementOut>) -> Counters {
    s.publisher().link.counters()
}

/// The peer's run folder: config, `plant-rows.json` (what a launch
/// gathers), `peer.json`, and the time series, plots and summary.
fn write_folder(
    dir: &Path,
    cfg: &Config,
    report: &PeerReport,
    rows: Vec<stack::record::Row>,
    outer_is_left: bool,
    ticks: u64,
) -> anyhow::Result<()> {
    let write = |name: &str, text: String| {
        let p = dir.join(name);
        std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
    };
    write("peer.json", serde_json::to_string_pretty(report)? + "\n")?;
    let plant_report = PlantReport {
        rows,
        outer_is_left,
        ticks,
        run_start_ns: report.run_start_ns,
    };
    write("plant-rows.json", serde_json::to_string(&plant_report)?)?;
    let outcome = stack::simrun::SimOutcome {
        variant: plant::Variant::Active,
        rows: plant_report.rows,
        outer_is_left,
        ticks,
        vehicle: build_plant(cfg, plant::Variant::Active).vehicle().clone(),
        controller: None,
        final_mode: None,
        faults: Vec::new(),
        final_point: None,
        final_stroke_held: [false; rt_core::msg::WHEELSETS],
    };
    let mut summary = crate::runfolder::write_sim_run(dir, cfg, &outcome, 1.0)?;
    // Forces came from outside: the actuation was active, and the box does
    // not know the references the tracking error needs.
    summary.mode = "hil-peer".into();
    summary.actuation = "active".into();
    for w in &mut summary.wheelsets {
        w.tracking_error_mm_rms = None;
        w.reference_offset_mm_mean = None;
    }
    write(
        "summary.json",
        serde_json::to_string_pretty(&summary)? + "\n",
    )?;
    Ok(())
}
