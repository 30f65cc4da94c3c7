//! `summary.json`: the figures of a run, computed from its time series.

use serde::Serialize;
use stack::config::Config;
use stack::record::Row;
use stack::simrun::SimOutcome;

/// Per-wheelset figures.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct WheelsetSummary {
    /// Wheelset number, 1 = front of the front bogie.
    pub wheelset: usize,
    /// Mean lateral offset over the window.
    pub lateral_offset_mm_mean: f64,
    /// Largest lateral offset (signed, towards the outer rail) in the window.
    pub lateral_offset_mm_max: f64,
    /// Mean angle of attack over the window.
    pub angle_of_attack_mrad_mean: f64,
    /// Whether the flange touched the rail at any time in the run.
    pub flange_contact: bool,
    /// Largest flange force in the run (the lateral force of the flange
    /// contact: its normal and creep forces together).
    pub flange_force_kn_max: f64,
    /// Largest derailment quotient |Y|/Q of the outer wheel in the run
    /// (Y and Q the resultants of tread and flange; no sliding mean).
    pub derailment_quotient_outer_max: f64,
    /// The same for the inner wheel.
    pub derailment_quotient_inner_max: f64,
    /// The larger of the two.
    pub derailment_quotient_max: f64,
    /// Nadal's limit for the flange angle and friction in use.
    pub nadal_limit: f64,
    /// 1 - `derailment_quotient_max` / `nadal_limit`.
    pub derailment_margin: f64,
    /// Largest wheel unloading ΔQ/Q0 of either wheel in the run (Q0 the
    /// static wheel load).
    pub wheel_unloading_max: f64,
    /// Its limit (`[limits] wheel-unloading`).
    pub wheel_unloading_limit: f64,
    /// 1 - max / limit.
    pub wheel_unloading_margin: f64,
    /// Largest track-shifting force |ΣY| = |Y_left + Y_right| in the run.
    pub track_shift_force_kn_max: f64,
    /// Prud'homme's limit, α (10 + P0/3) kN.
    pub prudhomme_limit_kn: f64,
    /// 1 - max / limit.
    pub track_shift_margin: f64,
    /// Mean wear index of the outer wheel over the window.
    pub wear_index_outer_mean: f64,
    /// Mean wear index of the inner wheel over the window.
    pub wear_index_inner_mean: f64,
    /// Largest actuator force magnitude in the run (active vehicle).
    pub actuator_force_kn_max: Option<f64>,
    /// Largest actuator stroke magnitude in the run (active vehicle).
    pub actuator_stroke_mm_max: Option<f64>,
    /// Mean of the controller's reference offset over the window (active
    /// vehicle): Eq. (7)'s offset, trimmed by the law's `reference-trim`.
    pub reference_offset_mm_mean: Option<f64>,
    /// RMS of offset minus the controller's reference over the window
    /// (active vehicle).
    pub tracking_error_mm_rms: Option<f64>,
    /// From the wheelset's entry into the first circular curve until its
    /// offset stays within 0.2 mm of its reference for the rest of that
    /// curve (active vehicle; `None` when it never does, or there is no
    /// circular curve or no reference).
    pub settling_s: Option<f64>,
}

/// The band the offset must stay in around its reference for
/// [`WheelsetSummary::settling_s`].
pub const SETTLING_BAND_M: f64 = 0.2e-3;

/// Where the body of the first circular curve lies along the track,
/// [start, end] in m, if there is one.
fn curve_body_m(cfg: &Config) -> Option<(f64, f64)> {
    let mut s = 0.0;
    for seg in &cfg.track.segment {
        let len = seg.length_m();
        if matches!(seg, plant::track::SegmentSpec::Curve { .. }) {
            return Some((s, s + len));
        }
        s += len;
    }
    None
}

/// Wheelset `i`'s settling time (see [`WheelsetSummary::settling_s`]).
fn settling_s(cfg: &Config, rows: &[Row], i: usize) -> Option<f64> {
    let (start, end) = curve_body_m(cfg)?;
    let v = &cfg.vehicle;
    let ahead = [
        v.bogie_half_distance_m + v.semi_wheelbase_m,
        v.bogie_half_distance_m - v.semi_wheelbase_m,
        -v.bogie_half_distance_m + v.semi_wheelbase_m,
        -v.bogie_half_distance_m - v.semi_wheelbase_m,
    ][i];
    let body: Vec<&Row> = rows
        .iter()
        .filter(|r| (start..end).contains(&(r.position_m + ahead)))
        .collect();
    let entered = body.first()?.t_s;
    let mut settled_at = Some(entered);
    for r in &body {
        let a = r.active?;
        let e = (r.wheelsets[i].lateral_m - a.wheelsets[i].reference_m).abs();
        // A NaN error (no reference known) is outside the band.
        let inside = e <= SETTLING_BAND_M;
        if !inside {
            settled_at = None;
        } else if settled_at.is_none() {
            settled_at = Some(r.t_s);
        }
    }
    settled_at.map(|t| t - entered)
}

/// A fault the supervisor latched.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct FaultSummary {
    /// The fault code's name.
    pub code: String,
    /// What it blames.
    pub target: String,
    /// The same as the supervisor numbers it (`supervisor::fault::source`).
    pub source: u16,
    /// Time of the newest sample that showed it.
    pub onset_s: f64,
    /// When the supervisor detected it.
    pub detected_s: f64,
    /// When the force of every actuator it withdrew fell below 1 % of the
    /// force limit (in the recorded rows; null if it never did).
    pub passive_s: Option<f64>,
}

impl std::fmt::Display for FaultSummary {
    /// `fault: <code> on <target> detected at <t> s, passive at <t> s`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "fault: {} on {} detected at {:.3} s, passive at ",
            self.code, self.target, self.detected_s
        )?;
        match self.passive_s {
            Some(t) => write!(f, "{t:.3} s"),
            None => write!(f, "never"),
        }
    }
}

/// The whole summary.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    /// `conventional` or `active`.
    pub vehicle: String,
    /// `sim` (simulation runtime) or `launch` (process mode).
    pub mode: String,
    /// Running speed.
    pub speed_kmh: f64,
    /// Eq. (7), a r0 / (λ R), in the sharpest curve for this vehicle's conicity.
    pub reference_offset_mm: f64,
    /// The analysis window.
    pub window_s: [f64; 2],
    /// Simulated duration.
    pub duration_s: f64,
    /// Simulated seconds per wall-clock second.
    pub realtime_factor: f64,
    /// SHA-256 of `timeseries.csv`.
    pub digest: String,
    /// Seed of the pseudo-random generators.
    pub seed: u64,
    /// How the wheelsets were steered: `passive` (primary suspension only)
    /// or `active` (sensors, controller, supervisor and actuators running).
    pub actuation: String,
    /// The control law that ran (`paper`, `feedforward`), or null.
    pub controller: Option<String>,
    /// The supervisor's mode at the end of the run, or null.
    pub supervisor_mode_final: Option<String>,
    /// Every fault the supervisor latched (empty when none fired).
    pub faults: Vec<FaultSummary>,
    /// The first recorded instant at which the vehicle model's state was
    /// not finite: the run diverged, and its figures mean nothing (null
    /// when it did not).
    pub diverged_s: Option<f64>,
    /// Whether the outer wheel is the left one.
    pub outer_wheel: String,
    /// Creep coefficients used (MN).
    pub creep_coefficients_mn: [f64; 2],
    /// Per wheelset, front to rear.
    pub wheelsets: Vec<WheelsetSummary>,
    /// Process mode only: the nodes' timing, counters and set-up.
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub launch: Option<LaunchSummary>,
}

/// How a node of a launch ended.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct NodeExit {
    /// The node kind.
    pub node: String,
    /// `exit code 0`, `killed by SIGKILL`, ...
    pub how: String,
    /// Exit code 0 after the orderly stop.
    pub clean: bool,
    /// Plant time when the launcher saw it end during the run (null: at
    /// the orderly stop).
    pub at_s: Option<f64>,
}

/// What a launch adds to the summary.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LaunchSummary {
    /// Deadlines missed per node.
    pub deadline_misses: std::collections::BTreeMap<String, u64>,
    /// Input samples lost per node (sequence gaps).
    pub lost_samples: std::collections::BTreeMap<String, u64>,
    /// What each node's real-time set-up really got.
    pub attestation: Vec<rt_core::exec::rt::Attestation>,
    /// Percentiles per node and metric (`lateness`, `step`, `hop`,
    /// `end-to-end`), microseconds.
    pub timing: std::collections::BTreeMap<
        String,
        std::collections::BTreeMap<String, rt_core::exec::timing::Percentiles>,
    >,
    /// The hop each node measures (its `hop` histogram).
    pub hops: std::collections::BTreeMap<String, String>,
    /// Allocations each node's 1 kHz loop made beyond the one iceoryx2
    /// 0.10 makes inside every sample loan (the rule: zero).
    pub loop_allocations_own: std::collections::BTreeMap<String, u64>,
    /// iceoryx2 sample loans per node's loop (one allocation each, inside
    /// iceoryx2).
    pub loop_loans: std::collections::BTreeMap<String, u64>,
    /// CPU time per node.
    pub cpu_s: std::collections::BTreeMap<String, f64>,
    /// Peak resident set size per node.
    pub rss_mib: std::collections::BTreeMap<String, f64>,
    /// How each node ended.
    pub node_exits: Vec<NodeExit>,
    /// Why and how the run stopped.
    pub stop: String,
    /// The sensors' and actuators' backend: `sim`, `udp` or `replay`.
    pub io: String,
    /// The UDP I/O link's counters per end (`sensors`, `actuators`, and
    /// the demands `hil-peer` received); empty without a link.
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub links: std::collections::BTreeMap<String, iolink::Counters>,
    /// With `io.backend = "replay"`: the commands of this run against the
    /// played recording's, matched by the frame they were computed from.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub replay: Option<ReplayComparison>,
    /// The host's stalls and steal time, and which latched fault each
    /// stall explains.
    pub host: crate::host::HostReport,
    /// The ordinary-priority load that ran beside the set (`launch
    /// --load`): its command line.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub load: Option<String>,
    /// The live view in Foxglove (`launch --live`): where it listened, what
    /// it served and dropped.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub live: Option<tape::live::LiveStats>,
    /// The Zenoh bridge (`[bridge]`): where it listened, what it was fed
    /// and dropped, how it ended (`nodes/bridge.json`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bridge: Option<crate::remote::BridgeStats>,
    /// What the recorder read and wrote (`nodes/recorder.json`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recorder: Option<tape::RecordStats>,
}

/// A launch on played frames against the recording the frames came from.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ReplayComparison {
    /// The recording played.
    pub recording: String,
    /// Its frames, and how many of them this run's frames carry.
    pub frames_recorded: usize,
    /// See `frames_recorded`.
    pub frames_played: usize,
    /// This run's commands computed from a recorded frame that a recorded
    /// command was computed from too.
    pub commands_compared: usize,
    /// Of those, equal in every force and reference.
    pub identical: usize,
    /// Largest |this run - recorded| reference offset, per wheelset (the
    /// reference depends on the frames alone).
    pub max_reference_diff_m: [f64; 4],
    /// Largest |this run - recorded| force demand, per wheelset (the force
    /// also depends on the live actuators' strokes and the live permits).
    pub max_force_diff_n: [f64; 4],
    /// The stretches of at least [`crate::host::STALL_MIN_MS`] without a
    /// frame in the played part of the recording, where this run's
    /// supervisor went without frames too (a fault in one is tied to it
    /// in `host.faults`).
    pub frame_holes: Vec<crate::host::PlayedHole>,
}

impl ReplayComparison {
    /// Compares `run`'s commands with `recorded`'s, frame by frame, and
    /// finds the holes in the frames played (`zero_ns` the run clock's
    /// plant time zero).
    pub fn new(
        recording: &std::path::Path,
        recorded: &stack::recording::Tape,
        run: &stack::recording::Tape,
        zero_ns: u64,
    ) -> Self {
        let by_frame: std::collections::HashMap<u64, &rt_core::msg::ControlCommand> =
            recorded.commands.iter().map(|c| (c.frame_seq, c)).collect();
        let recorded_frames: std::collections::HashSet<u64> =
            recorded.frames.iter().map(|f| f.header.seq).collect();
        let mut out = Self {
            recording: recording.display().to_string(),
            frames_recorded: recorded.frames.len(),
            frames_played: run
                .frames
                .iter()
                .filter(|f| recorded_frames.contains(&f.header.seq))
                .count(),
            commands_compared: 0,
            identical: 0,
            max_reference_diff_m: [0.0; 4],
            max_force_diff_n: [0.0; 4],
            frame_holes: crate::host::played_holes(&recorded.frames, &run.frames, zero_ns),
        };
        for c in &run.commands {
            let Some(r) = by_frame.get(&c.frame_seq) else {
                continue;
            };
            out.commands_compared += 1;
            let same = crate::replay::CommandDifference::of(c, r)
                .widen(&mut out.max_reference_diff_m, &mut out.max_force_diff_n);
            out.identical += usize::from(same);
        }
        out
    }
}

/// The largest of `f` over every row of the run, for wheelset `i` (0 if
/// none is larger).
fn run_max(rows: &[Row], i: usize, f: impl Fn(&stack::record::WheelsetRow) -> f64) -> f64 {
    rows.iter().map(|r| f(&r.wheelsets[i])).fold(0.0, f64::max)
}

/// |Y|/Q of a wheel (0 for a wheel with no load).
fn quotient(w: &stack::record::WheelRow) -> f64 {
    if w.q_n > 0.0 {
        w.y_n.abs() / w.q_n
    } else {
        0.0
    }
}

fn in_window(rows: &[Row], w: [f64; 2]) -> impl Iterator<Item = &Row> {
    // A small tolerance so rows at the window's ends count despite rounding.
    rows.iter()
        .filter(move |r| r.t_s >= w[0] - 1e-9 && r.t_s <= w[1] + 1e-9)
}

fn active_max(rows: &[Row], pick: impl Fn(&stack::record::ActiveRow) -> f64) -> Option<f64> {
    rows.first()?.active?;
    Some(
        rows.iter()
            .filter_map(|r| r.active.as_ref())
            .map(&pick)
            .fold(0.0, f64::max),
    )
}

fn mean(it: impl Iterator<Item = f64>) -> f64 {
    let (n, s) = it.fold((0usize, 0.0), |(n, s), v| (n + 1, s + v));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

impl Summary {
    /// The error of a run whose vehicle model diverged, naming when and
    /// where its folder is (`None` when it did not).
    pub fn diverged(&self, dir: &std::path::Path) -> Option<anyhow::Error> {
        let t = self.diverged_s?;
        Some(anyhow::anyhow!(
            "the {} vehicle's simulation diverged: its state is not finite from {t:.3} s on, so \
             the figures above mean nothing ({} holds the run). The step (`run.tick-us` / \
             `run.substeps`) cannot follow the model there: try more `run.substeps`, and \
             check the parameters changed from the defaults",
            self.vehicle,
            dir.display()
        ))
    }
}

/// Builds the summary of a run.
pub fn summarise(cfg: &Config, out: &SimOutcome, digest: &str, realtime_factor: f64) -> Summary {
    let w = cfg.run.window_s;
    // Towards the outer rail is +y for a right-hand curve, -y otherwise.
    let outward = if out.outer_is_left { 1.0 } else { -1.0 };
    let kappa = cfg.build_track().dominant_curvature_1pm().abs();
    let nadal = cfg.contact.nadal_limit();
    let q0 = cfg.vehicle.static_wheel_load_n(cfg.contact.gravity_mps2);
    let prudhomme_n = cfg.limits.prudhomme_limit_n(2.0 * q0);
    let wheelsets = (0..4)
        .map(|i| {
            let win = || in_window(&out.rows, w).map(move |r| &r.wheelsets[i]);
            let yq = run_max(&out.rows, i, |x| quotient(&x.outer).max(quotient(&x.inner)));
            let unloading = run_max(&out.rows, i, |x| {
                ((q0 - x.outer.q_n) / q0).max((q0 - x.inner.q_n) / q0)
            });
            let shift_n = run_max(&out.rows, i, |x| (x.outer.y_n + x.inner.y_n).abs());
            WheelsetSummary {
                wheelset: i + 1,
                lateral_offset_mm_mean: mean(win().map(|x| x.lateral_m * 1e3)),
                lateral_offset_mm_max: win()
                    .map(|x| outward * x.lateral_m * 1e3)
                    .fold(f64::NEG_INFINITY, f64::max)
                    * outward,
                angle_of_attack_mrad_mean: mean(win().map(|x| x.angle_of_attack_rad * 1e3)),
                flange_contact: out.rows.iter().any(|r| r.wheelsets[i].flange_n != 0.0),
                flange_force_kn_max: out
                    .rows
                    .iter()
                    .map(|r| r.wheelsets[i].flange_n.abs() * 1e-3)
                    .fold(0.0, f64::max),
                derailment_quotient_outer_max: run_max(&out.rows, i, |x| quotient(&x.outer)),
                derailment_quotient_inner_max: run_max(&out.rows, i, |x| quotient(&x.inner)),
                derailment_quotient_max: yq,
                nadal_limit: nadal,
                derailment_margin: 1.0 - yq / nadal,
                wheel_unloading_max: unloading,
                wheel_unloading_limit: cfg.limits.wheel_unloading,
                wheel_unloading_margin: 1.0 - unloading / cfg.limits.wheel_unloading,
                track_shift_force_kn_max: shift_n * 1e-3,
                prudhomme_limit_kn: prudhomme_n * 1e-3,
                track_shift_margin: 1.0 - shift_n / prudhomme_n,
                wear_index_outer_mean: mean(win().map(|x| x.outer.wear_index)),
                wear_index_inner_mean: mean(win().map(|x| x.inner.wear_index)),
                actuator_force_kn_max: active_max(&out.rows, |a| {
                    a.wheelsets[i].force_n.abs() * 1e-3
                }),
                actuator_stroke_mm_max: active_max(&out.rows, |a| {
                    a.wheelsets[i].stroke_m.abs() * 1e3
                }),
                settling_s: out
                    .rows
                    .first()
                    .and_then(|r| r.active)
                    .and_then(|_| settling_s(cfg, &out.rows, i)),
                reference_offset_mm_mean: out
                    .rows
                    .first()
                    .and_then(|r| r.active)
                    .map(|_| {
                        mean(
                            in_window(&out.rows, w)
                                .filter_map(|r| Some(r.active?.wheelsets[i].reference_m * 1e3)),
                        )
                    })
                    .filter(|m| m.is_finite()),
                tracking_error_mm_rms: out
                    .rows
                    .first()
                    .and_then(|r| r.active)
                    .map(|_| {
                        mean(in_window(&out.rows, w).filter_map(|r| {
                            let a = r.active?;
                            let e = (r.wheelsets[i].lateral_m - a.wheelsets[i].reference_m) * 1e3;
                            Some(e * e)
                        }))
                        .sqrt()
                    })
                    // Unknown references (a HIL run without its recording).
                    .filter(|e| e.is_finite()),
            }
        })
        .collect();
    let force_floor_n = 0.01 * cfg.actuators.force_limit_n;
    let faults = out
        .faults
        .iter()
        .map(|f| {
            let detected_s = f.detected_ns as f64 * 1e-9;
            let wheelsets: Vec<usize> = match supervisor::fault::source::bogie(f.source) {
                Some(b) => vec![2 * b, 2 * b + 1],
                None => (0..4).collect(),
            };
            let passive_s = out
                .rows
                .iter()
                .filter(|r| r.t_s >= detected_s - 1e-9)
                .find(|r| {
                    r.active.is_some_and(|a| {
                        wheelsets
                            .iter()
                            .all(|&w| a.wheelsets[w].force_n.abs() < force_floor_n)
                    })
                })
                .map(|r| r.t_s);
            FaultSummary {
                code: f.code.name().to_string(),
                target: supervisor::fault::source::describe(f.source),
                source: f.source,
                onset_s: f.evidence_ns as f64 * 1e-9,
                detected_s,
                passive_s,
            }
        })
        .collect();
    Summary {
        vehicle: out.variant.name().to_string(),
        mode: "sim".into(),
        speed_kmh: cfg.run.speed_kmh,
        reference_offset_mm: controller::pure_rolling_offset_m(
            cfg.vehicle.half_gauge_m,
            cfg.vehicle.wheel_radius_m,
            out.vehicle.conicity,
            kappa,
        ) * 1e3,
        window_s: w,
        duration_s: cfg.run.duration_s,
        realtime_factor,
        digest: digest.to_string(),
        seed: cfg.run.seed,
        actuation: if out.controller.is_some() {
            "active"
        } else {
            "passive"
        }
        .into(),
        controller: out.controller.map(|k| k.name().to_string()),
        supervisor_mode_final: out.final_mode.map(|m| m.name().to_string()),
        faults,
        diverged_s: out
            .rows
            .iter()
            .find(|r| !r.vehicle_is_finite())
            .map(|r| r.t_s),
        outer_wheel: if out.outer_is_left { "left" } else { "right" }.into(),
        creep_coefficients_mn: [
            out.vehicle.creep.f11_n * 1e-6,
            out.vehicle.creep.f22_n * 1e-6,
        ],
        wheelsets,
        launch: None,
    }
}
