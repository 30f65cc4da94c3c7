//! Fault campaigns in simulation mode: every fault kind, at an onset on
//! straight track, in the entry transition and in the circular curve, on a
//! front and a rear target, each case measured in ticks against its budget.

use crate::config::Config;
use crate::faults::{Fault, FaultKind, Onset, SimInjector, Target};
use crate::simrun::{self, Hooks};
use plant::{Plant, Variant};
use rt_core::msg::{bogie_of, ActuatorState, Mode, Permit, SensorFrame, BOGIES, WHEELSETS};
use rt_core::param::{check_range, ParamError};
use rt_core::NodeKind;
use serde::{Deserialize, Serialize};

/// Budgets and the matrix's onsets (`[campaign]` in the config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct CampaignConfig {
    /// Detection budget of plausibility faults visible in one sample (NaN,
    /// a bias step, a noise burst).
    pub detect_sample_ms: f64,
    /// Detection budget for the loss of data or of a node.
    pub detect_loss_ms: f64,
    /// Detection budget of faults that take time to show (a stuck channel,
    /// a drift, a gyro off, an actuator that stops following).
    pub detect_developing_ms: f64,
    /// After detection, the force of every withdrawn actuator is below 1 %
    /// of its limit within this.
    pub passive_ms: f64,
    /// Onsets: on straight track (after arming), in the entry transition,
    /// in the circular curve (simulated seconds on the baseline track).
    pub onsets_s: [f64; 3],
    /// How long each case runs after its onset.
    pub after_s: f64,
}

impl Default for CampaignConfig {
    fn default() -> Self {
        Self {
            detect_sample_ms: 10.0,
            detect_loss_ms: 20.0,
            detect_developing_ms: 250.0,
            passive_ms: 50.0,
            onsets_s: [1.5, 4.5, 20.0],
            after_s: 1.0,
        }
    }
}

impl CampaignConfig {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |n: &str| format!("{prefix}.{n}");
        check_range(&k("detect-sample-ms"), self.detect_sample_ms, 1.0, 10_000.0)?;
        check_range(&k("detect-loss-ms"), self.detect_loss_ms, 1.0, 10_000.0)?;
        check_range(
            &k("detect-developing-ms"),
            self.detect_developing_ms,
            1.0,
            60_000.0,
        )?;
        check_range(&k("passive-ms"), self.passive_ms, 1.0, 10_000.0)?;
        for (i, t) in self.onsets_s.iter().enumerate() {
            check_range(&format!("{}[{i}]", k("onsets-s")), *t, 0.0, 86_400.0)?;
        }
        check_range(&k("after-s"), self.after_s, 0.05, 600.0)?;
        Ok(())
    }

    /// The detection budget of a kind.
    pub fn budget_ms(&self, kind: FaultKind) -> f64 {
        match class(kind) {
            Class::Sample => self.detect_sample_ms,
            Class::Loss => self.detect_loss_ms,
            Class::Developing => self.detect_developing_ms,
        }
    }
}

enum Class {
    Sample,
    Loss,
    Developing,
}

fn class(kind: FaultKind) -> Class {
    match kind {
        FaultKind::Nan | FaultKind::BiasStep | FaultKind::NoiseBurst => Class::Sample,
        FaultKind::Dropout
        | FaultKind::StopsPublishing
        | FaultKind::Killed
        | FaultKind::Frozen
        | FaultKind::Late
        | FaultKind::SupervisorKilled => Class::Loss,
        _ => Class::Developing,
    }
}

/// The kinds of the matrix: every kind.
pub fn matrix_kinds() -> impl Iterator<Item = FaultKind> {
    FaultKind::ALL.into_iter()
}

/// The targets of a kind: a front and a rear one where the kind has them.
fn targets(kind: FaultKind) -> Vec<Target> {
    match kind {
        FaultKind::Stuck
        | FaultKind::Nan
        | FaultKind::BiasStep
        | FaultKind::Drift
        | FaultKind::NoiseBurst => vec![
            Target::Channel { w: 0, b: false },
            Target::Channel { w: 3, b: true },
        ],
        FaultKind::Gyro => vec![Target::Gyro(0), Target::Gyro(1)],
        FaultKind::Dropout => vec![Target::Node(NodeKind::Sensors)],
        FaultKind::StopsPublishing | FaultKind::Killed | FaultKind::Frozen | FaultKind::Late => {
            vec![
                Target::Node(NodeKind::Sensors),
                Target::Node(NodeKind::Controller),
                Target::Node(NodeKind::Actuators),
            ]
        }
        FaultKind::ActuatorJammed | FaultKind::ActuatorForceLost => {
            vec![Target::Actuator(0), Target::Actuator(3)]
        }
        FaultKind::SupervisorKilled => vec![Target::Node(NodeKind::Supervisor)],
        FaultKind::MapOffset => vec![Target::Odometer],
    }
}

/// One case's result.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CaseReport {
    /// The fault kind.
    pub kind: String,
    /// Its target.
    pub target: String,
    /// `straight`, `transition` or `curve`.
    pub onset: String,
    /// Onset, simulated seconds.
    pub onset_s: f64,
    /// Whether the fault was detected (by the supervisor, or, with the
    /// supervisor dead, by the actuators' own permit timeout).
    pub detected: bool,
    /// The fault code (`permit-timeout` for the actuators' watchdog).
    pub code: Option<String>,
    /// Detection latency.
    pub detection_ms: Option<f64>,
    /// Its budget.
    pub budget_ms: f64,
    /// From detection until every withdrawn actuator's force is below 1 %
    /// of its limit.
    pub passive_ms: Option<f64>,
    /// A withdrawn actuator pushed again after it was passive.
    pub actuation_while_latched: bool,
    /// Largest lateral offset of any wheelset after the onset.
    pub max_offset_mm: f64,
    /// Flange contact of any wheelset after the onset.
    pub flange_contact: bool,
    /// The passive bogie's largest offset over the same stretch.
    pub passive_max_offset_mm: f64,
    /// Flange contact the passive bogie would not have had (or 0.5 mm
    /// further out than it): caused by the fault reaction.
    pub flange_by_reaction: bool,
    /// The supervisor's mode at the end.
    pub final_mode: String,
    /// The fault could have no effect and nothing could see it: no
    /// actuation was asked of the faulty part.
    pub latent: bool,
    /// Within budget (latent cases pass).
    pub pass: bool,
}

/// The whole campaign.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CampaignReport {
    /// `sim`.
    pub mode: String,
    /// Every case.
    pub cases: Vec<CaseReport>,
    /// Cases that failed.
    pub failed: usize,
    /// Per kind: the worst detection and passive times.
    pub worst: Vec<WorstReport>,
}

/// The worst case of one kind.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct WorstReport {
    /// The kind.
    pub kind: String,
    /// Worst detection latency over its cases.
    pub detection_ms: Option<f64>,
    /// Worst time to passive after detection.
    pub passive_ms: Option<f64>,
}

/// Watches a case tick by tick around the injector.
struct Probe {
    inner: SimInjector,
    onset_tick: u64,
    watchdog_tick: Option<u64>,
    /// Per wheelset: the first tick its force was below the floor after
    /// its permit was withdrawn, and whether it pushed again after that.
    passive_tick: [Option<u64>; WHEELSETS],
    withdrawn_tick: [Option<u64>; WHEELSETS],
    pushed_again: bool,
    demanded: bool,
    /// For a jam: the force change that would have moved a free stroke
    /// (the supervisor's `jam-force-change-n`), and the force at onset.
    jam_threshold_n: Option<f64>,
    onset_force_n: Option<f64>,
    floor_n: f64,
    max_offset_m: f64,
    flange: bool,
    target: Target,
    applied_n: [f64; WHEELSETS],
    /// The track's curvature at each bogie centre this tick, and the
    /// largest difference from the one the controller steered by after the
    /// onset (what a map offset did to the steering).
    true_curvature_1pm: [f64; BOGIES],
    bogie_half_distance_m: f64,
    max_curvature_error_1pm: f64,
    /// The first tick the steering curvature was off by more than the
    /// supervisor's tolerance: when a map offset starts to matter.
    curvature_tolerance_1pm: f64,
    effect_tick: Option<u64>,
}

impl Hooks for Probe {
    fn observe(&mut self, tick: u64, s: &crate::simrun::Samples) {
        if let (true, Some(c)) = (tick >= self.onset_tick, &s.command) {
            for b in 0..BOGIES {
                let e = (c.curvature_1pm[b] - self.true_curvature_1pm[b]).abs();
                self.max_curvature_error_1pm = self.max_curvature_error_1pm.max(e);
                if e > self.curvature_tolerance_1pm && self.effect_tick.is_none() {
                    self.effect_tick = Some(tick);
                }
            }
        }
    }

    fn before_tick(&mut self, tick: u64, plant: &mut Plant) {
        self.inner.before_tick(tick, plant);
        let s = plant.position_m();
        for b in 0..BOGIES {
            let ahead = if b == 0 { 1.0 } else { -1.0 } * self.bogie_half_distance_m;
            self.true_curvature_1pm[b] = plant.track().at(s + ahead).curvature_1pm;
        }
        if tick >= self.onset_tick {
            for w in 0..WHEELSETS {
                let y = plant.state()[plant::model::wheelset_dof(w)];
                self.max_offset_m = self.max_offset_m.max(y.abs());
                if plant.contacts()[w].flange_n != 0.0 {
                    self.flange = true;
                }
            }
        }
    }
    fn keep_frame(&mut self, tick: u64) -> bool {
        self.inner.keep_frame(tick)
    }
    fn on_frame(&mut self, tick: u64, f: &mut SensorFrame) {
        self.inner.on_frame(tick, f);
    }
    fn runs(&self, tick: u64, kind: NodeKind) -> bool {
        self.inner.runs(tick, kind)
    }
    fn on_actuator_state(&mut self, tick: u64, s: &mut ActuatorState) {
        if tick >= self.onset_tick {
            if let Target::Actuator(w) = self.target {
                let f = s.force_n[w];
                match self.jam_threshold_n {
                    // A jam matters once the force has to change.
                    Some(dn) => {
                        let f0 = *self.onset_force_n.get_or_insert(f);
                        if (f - f0).abs() > dn {
                            self.demanded = true;
                        }
                    }
                    // What the actuator pushes, before the fault takes it
                    // away.
                    None if f.abs() > self.floor_n => self.demanded = true,
                    None => {}
                }
            }
        }
        self.inner.on_actuator_state(tick, s);
    }
    fn applied(&mut self, _tick: u64, forces_n: &[f64; WHEELSETS]) {
        self.applied_n = *forces_n;
    }
    fn after_tick(&mut self, tick: u64, permit: Option<&Permit>, a: Option<&ActuatorState>) {
        let Some(a) = a else {
            return;
        };
        if tick < self.onset_tick {
            return;
        }
        if self.watchdog_tick.is_none() && a.enabled.iter().all(|&e| e == 0) {
            self.watchdog_tick = Some(tick);
        }
        for w in 0..WHEELSETS {
            let withdrawn = permit.is_some_and(|p| p.permit[w] == 0) || a.enabled[w] == 0;
            if withdrawn && self.withdrawn_tick[w].is_none() {
                self.withdrawn_tick[w] = Some(tick);
            }
            if self.withdrawn_tick[w].is_some() {
                // The force the plant applies: what reaches the wheelset,
                // whatever a dead driver last reported.
                let quiet = self.applied_n[w].abs() < self.floor_n;
                match self.passive_tick[w] {
                    None if quiet => self.passive_tick[w] = Some(tick),
                    Some(_) if !quiet => self.pushed_again = true,
                    _ => {}
                }
            }
        }
    }
}

/// The passive bogie over the same stretch: the controller never runs, so
/// no actuator ever pushes. Returns the largest offset and whether a
/// flange touched after `onset_s`.
fn passive_reference(base: &Config, c: &CampaignConfig, onset_s: f64) -> (f64, bool) {
    let never = Fault {
        kind: FaultKind::Killed,
        target: Target::Node(NodeKind::Controller),
        onset: Onset::Time(0.0),
        duration_s: None,
        value: 0.0,
    };
    let (_, probe, _) = probe_run(base, c, never, onset_s);
    (probe.max_offset_m, probe.flange)
}

fn probe_run(
    base: &Config,
    c: &CampaignConfig,
    fault: Fault,
    onset_s: f64,
) -> (Config, Probe, simrun::SimOutcome) {
    let mut cfg = base.clone();
    cfg.run.duration_s = onset_s + c.after_s;
    cfg.run.window_s = [0.0, cfg.run.duration_s];
    let tick_s = cfg.run.tick_us as f64 * 1e-6;
    let onset_tick = (onset_s / tick_s).round() as u64;
    let mut probe = Probe {
        inner: SimInjector::new(
            &[fault],
            tick_s,
            cfg.run.seed,
            cfg.actuators.linkage.locked_yaw_stiffness_n_m_per_rad,
        ),
        onset_tick,
        watchdog_tick: None,
        passive_tick: [None; WHEELSETS],
        withdrawn_tick: [None; WHEELSETS],
        pushed_again: false,
        demanded: false,
        jam_threshold_n: (fault.kind == FaultKind::ActuatorJammed)
            .then_some(cfg.supervisor.jam_force_change_n),
        onset_force_n: None,
        floor_n: 0.01 * cfg.actuators.force_limit_n,
        max_offset_m: 0.0,
        flange: false,
        target: fault.target,
        applied_n: [0.0; WHEELSETS],
        true_curvature_1pm: [0.0; BOGIES],
        bogie_half_distance_m: cfg.vehicle.bogie_half_distance_m,
        max_curvature_error_1pm: 0.0,
        curvature_tolerance_1pm: cfg.supervisor.curvature_disagreement_1pm,
        effect_tick: None,
    };
    let out = simrun::run_with(&cfg, Variant::Active, &mut probe);
    (cfg, probe, out)
}

/// Runs one case; `reference` is the passive bogie's largest offset and
/// flange contact over the same stretch.
fn run_case(
    base: &Config,
    c: &CampaignConfig,
    kind: FaultKind,
    target: Target,
    (onset_label, onset_s): (&str, f64),
    reference: (f64, bool),
) -> CaseReport {
    let fault = Fault {
        kind,
        target,
        onset: Onset::Time(onset_s),
        duration_s: match kind {
            FaultKind::Frozen => Some(0.2),
            _ => None,
        },
        value: kind.default_value(),
    };
    let (cfg, probe, out) = probe_run(base, c, fault, onset_s);
    let tick_s = cfg.run.tick_us as f64 * 1e-6;
    let onset_tick = probe.onset_tick;
    let onset_ns = onset_tick * cfg.run.tick_us * 1000;
    let fault_found = out.faults.iter().find(|f| f.detected_ns >= onset_ns);
    let (detected_tick, code, wheelsets): (Option<u64>, Option<String>, Vec<usize>) =
        match (fault_found, kind) {
            (Some(f), _) => (
                Some(f.detected_ns / (cfg.run.tick_us * 1000)),
                Some(f.code.name().to_string()),
                match supervisor::fault::source::bogie(f.source) {
                    Some(b) => (0..WHEELSETS).filter(|&w| bogie_of(w) == b).collect(),
                    None => (0..WHEELSETS).collect(),
                },
            ),
            (None, FaultKind::SupervisorKilled) => (
                probe.watchdog_tick,
                probe.watchdog_tick.map(|_| "permit-timeout".to_string()),
                (0..WHEELSETS).collect(),
            ),
            (None, _) => (None, None, Vec::new()),
        };
    // A map offset matters only where the map differs a few metres on: its
    // detection counts from when the steering's curvature first went wrong.
    let from_tick = match kind {
        FaultKind::MapOffset => probe.effect_tick.unwrap_or(onset_tick),
        _ => onset_tick,
    };
    let detection_ms = detected_tick.map(|t| (t.saturating_sub(from_tick)) as f64 * tick_s * 1e3);
    let passive_ms = detected_tick.and_then(|d| {
        wheelsets
            .iter()
            .map(|&w| probe.passive_tick[w].map(|p| p.saturating_sub(d) as f64 * tick_s * 1e3))
            .try_fold(0.0f64, |acc, x| x.map(|x| acc.max(x)))
    });
    // Latent: a broken actuator nothing was asked of, or a map offset that
    // moved the steering's curvature by less than the supervisor's check
    // tolerates (on straight track or in the body of a curve the map is
    // the same a few metres on).
    let latent = detected_tick.is_none()
        && match kind {
            FaultKind::ActuatorForceLost | FaultKind::ActuatorJammed => !probe.demanded,
            FaultKind::MapOffset => {
                probe.max_curvature_error_1pm <= cfg.supervisor.curvature_disagreement_1pm
            }
            _ => false,
        };
    let budget_ms = c.budget_ms(kind);
    // The passive bogie may touch a flange in this curve by itself; the
    // reaction is to blame only for contact the passive bogie would not
    // have, or for running half a millimetre further out than it.
    let (ref_offset_m, ref_flange) = reference;
    let flange_by_reaction =
        probe.flange && (!ref_flange || probe.max_offset_m > ref_offset_m + 0.5e-3);
    let pass = latent
        || (detection_ms.is_some_and(|d| d <= budget_ms)
            && passive_ms.is_some_and(|p| p <= c.passive_ms)
            && !probe.pushed_again
            && !flange_by_reaction);
    CaseReport {
        kind: kind.name().into(),
        target: target.name(),
        onset: onset_label.into(),
        onset_s,
        detected: detected_tick.is_some(),
        code,
        detection_ms,
        budget_ms,
        passive_ms,
        actuation_while_latched: probe.pushed_again,
        max_offset_mm: probe.max_offset_m * 1e3,
        flange_contact: probe.flange,
        passive_max_offset_mm: ref_offset_m * 1e3,
        flange_by_reaction,
        final_mode: out.final_mode.unwrap_or(Mode::Passive).name().into(),
        latent,
        pass,
    }
}

/// Runs the whole matrix on `cfg`'s vehicle and track.
pub fn run(cfg: &Config) -> CampaignReport {
    let c = &cfg.campaign;
    let labels = ["straight", "transition", "curve"];
    let references: Vec<(f64, bool)> = c
        .onsets_s
        .iter()
        .map(|&t| passive_reference(cfg, c, t))
        .collect();
    let mut cases = Vec::new();
    for kind in matrix_kinds() {
        for target in targets(kind) {
            for ((label, &onset), &reference) in
                labels.iter().zip(c.onsets_s.iter()).zip(references.iter())
            {
                cases.push(run_case(cfg, c, kind, target, (label, onset), reference));
            }
        }
    }
    report("sim", cases)
}

/// The report of a set of cases: the failures counted, the worst times per
/// kind.
fn report(mode: &str, cases: Vec<CaseReport>) -> CampaignReport {
    let worst = matrix_kinds()
        .map(|k| {
            let of = || cases.iter().filter(|r| r.kind == k.name());
            WorstReport {
                kind: k.name().into(),
                detection_ms: of().filter_map(|r| r.detection_ms).reduce(f64::max),
                passive_ms: of().filter_map(|r| r.passive_ms).reduce(f64::max),
            }
        })
        .collect();
    CampaignReport {
        mode: mode.into(),
        failed: cases.iter().filter(|r| !r.pass).count(),
        cases,
        worst,
    }
}

/// The report as a plain-text table.
pub fn table(r: &CampaignReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<20} {:<11} {:<10} {:<24} {:>6} {:>6} {:>7} {:>6} {:>7} {:>6} {:<8} result",
        "kind",
        "target",
        "onset",
        "code",
        "det ms",
        "budget",
        "pass ms",
        "max mm",
        "passive",
        "flange",
        "final"
    );
    let ms = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.0}"));
    for c in &r.cases {
        let _ = writeln!(
            s,
            "{:<20} {:<11} {:<10} {:<24} {:>6} {:>6.0} {:>7} {:>6.2} {:>7.2} {:>6} {:<8} {}",
            c.kind,
            c.target,
            c.onset,
            c.code.as_deref().unwrap_or("UNDETECTED"),
            ms(c.detection_ms),
            c.budget_ms,
            ms(c.passive_ms),
            c.max_offset_mm,
            c.passive_max_offset_mm,
            match (c.flange_contact, c.flange_by_reaction) {
                (_, true) => "CAUSED",
                (true, false) => "yes",
                _ => "no",
            },
            c.final_mode,
            if c.latent && c.kind == FaultKind::MapOffset.name() {
                "latent (the map is the same there)"
            } else if c.latent {
                "latent (nothing asked of it)"
            } else if c.pass {
                "ok"
            } else {
                "FAIL"
            }
        );
    }
    let _ = writeln!(s, "\nworst per kind: detection / to passive (ms)");
    for w in &r.worst {
        let _ = writeln!(
            s,
            "{:<20} {:>6} / {:>6}",
            w.kind,
            ms(w.detection_ms),
            ms(w.passive_ms)
        );
    }
    let _ = writeln!(s, "\n{} cases, {} failed", r.cases.len(), r.failed);
    s
}

/// The process-mode campaign: each kind once, on its first target, with
/// its onset in the entry transition, through the real process set (a
/// launch per case, about 6 s each). Times come from the recorded rows at
/// 1 ms. Signal faults count from the plant time the launcher sent the
/// signal (it looks at plant time every 5 ms).
pub fn run_launch(cfg: &Config, out: &std::path::Path) -> anyhow::Result<CampaignReport> {
    use crate::process::launch::{launch, LaunchOptions};
    use crate::process::report::{read_json, PlantReport};
    if cfg.io.backend != crate::config::IoBackend::Sim {
        return Err(crate::config::ConfigError::Range {
            path: "--mode launch".into(),
            error: rt_core::param::ParamError {
                key: "io.backend".into(),
                value: cfg.io.backend.name().into(),
                expected: "`sim` for the process-mode campaign (it jams the mechanism and reads \
                           the plant's rows); behind a UDP link run single plans with \
                           `launch --faults`"
                    .into(),
            },
        }
        .into());
    }
    let c = &cfg.campaign;
    let onset_s = c.onsets_s[1];
    let reference = passive_reference(cfg, c, onset_s);
    let mut cases = Vec::new();
    for kind in matrix_kinds() {
        let target = targets(kind)[0];
        let mut case_cfg = cfg.clone();
        case_cfg.run.duration_s = onset_s + c.after_s;
        case_cfg.run.window_s = [0.0, case_cfg.run.duration_s];
        case_cfg.run.record_interval_ms = 1;
        case_cfg.launch.prefix = String::new();
        let plan = out.join(format!("{}-{}.toml", kind.name(), target.name()));
        let duration = if kind == FaultKind::Frozen {
            "duration-s = 0.2\n"
        } else {
            ""
        };
        std::fs::write(
            &plan,
            format!(
                "[[fault]]\nkind = \"{}\"\ntarget = \"{}\"\nat-s = {onset_s}\n{duration}",
                kind.name(),
                target.name()
            ),
        )?;
        let run = launch(LaunchOptions {
            cfg: case_cfg.clone(),
            duration_s: None,
            out: out.join("cases"),
            status: false,
            faults: Some(plan),
        })?;
        let rows: PlantReport = read_json(&run.dir.join("nodes").join("plant-rows.json"))?;
        // A signal fault starts when the launcher sent the signal (it looks
        // at plant time every 5 ms); a data fault at its plan time.
        let sent: Vec<Option<f64>> =
            read_json(&run.dir.join("nodes").join("signals.json")).unwrap_or_default();
        let onset_s = sent.first().copied().flatten().unwrap_or(onset_s);
        let s = &run.summary;
        let floor_n = 0.01 * cfg.actuators.force_limit_n;
        let first = s.faults.iter().find(|f| f.detected_s >= onset_s - 1e-3);
        let after: Vec<&crate::record::Row> = rows
            .rows
            .iter()
            .filter(|r| r.t_s >= onset_s - 1e-9)
            .collect();
        let watchdog = after
            .iter()
            .find(|r| {
                r.active
                    .is_some_and(|a| a.wheelsets.iter().all(|w| !w.enabled))
            })
            .map(|r| r.t_s);
        let (detected_s, code, wheelsets): (Option<f64>, Option<String>, Vec<usize>) =
            match (first, kind) {
                (Some(f), _) => (
                    Some(f.detected_s),
                    Some(f.code.clone()),
                    if f.target.starts_with("wheelset") {
                        let w: usize = f.target[9..10].parse().unwrap_or(1) - 1;
                        (0..WHEELSETS)
                            .filter(|&x| bogie_of(x) == bogie_of(w))
                            .collect()
                    } else {
                        (0..WHEELSETS).collect()
                    },
                ),
                (None, FaultKind::SupervisorKilled) => (
                    watchdog,
                    watchdog.map(|_| "permit-timeout".to_string()),
                    (0..WHEELSETS).collect(),
                ),
                (None, _) => (None, None, Vec::new()),
            };
        let passive_s = detected_s.and_then(|d| {
            after
                .iter()
                .filter(|r| r.t_s >= d - 1e-9)
                .find(|r| {
                    r.active.is_some_and(|a| {
                        wheelsets
                            .iter()
                            .all(|&w| a.wheelsets[w].force_n.abs() < floor_n)
                    })
                })
                .map(|r| r.t_s)
        });
        let pushed_again = passive_s.is_some_and(|p| {
            after.iter().filter(|r| r.t_s > p).any(|r| {
                r.active.is_some_and(|a| {
                    wheelsets
                        .iter()
                        .any(|&w| a.wheelsets[w].force_n.abs() >= floor_n)
                })
            })
        });
        let max_offset_m = after
            .iter()
            .flat_map(|r| r.wheelsets.iter().map(|w| w.lateral_m.abs()))
            .fold(0.0, f64::max);
        let flange = after
            .iter()
            .any(|r| r.wheelsets.iter().any(|w| w.flange_n != 0.0));
        let demanded = match (target, kind) {
            // A jam matters once the force has to change.
            (Target::Actuator(w), FaultKind::ActuatorJammed) => {
                let mut forces = after
                    .iter()
                    .filter_map(|r| r.active.map(|a| a.wheelsets[w].force_n));
                let f0 = forces.next().unwrap_or(0.0);
                forces.any(|f| (f - f0).abs() > cfg.supervisor.jam_force_change_n)
            }
            (Target::Actuator(w), _) => after.iter().any(|r| {
                r.active
                    .is_some_and(|a| a.wheelsets[w].reference_m.abs() > 0.0)
            }),
            _ => true,
        };
        let detection_ms = detected_s.map(|d| ((d - onset_s) * 1e3).max(0.0));
        let passive_ms = match (passive_s, detected_s) {
            (Some(p), Some(d)) => Some(((p - d) * 1e3).max(0.0)),
            _ => None,
        };
        let latent = detected_s.is_none()
            && matches!(
                kind,
                FaultKind::ActuatorForceLost | FaultKind::ActuatorJammed
            )
            && !demanded;
        let budget_ms = c.budget_ms(kind);
        let flange_by_reaction = flange && (!reference.1 || max_offset_m > reference.0 + 0.5e-3);
        let pass = latent
            || (detection_ms.is_some_and(|d| d <= budget_ms)
                && passive_ms.is_some_and(|p| p <= c.passive_ms)
                && !pushed_again
                && !flange_by_reaction);
        cases.push(CaseReport {
            kind: kind.name().into(),
            target: target.name(),
            onset: "transition".into(),
            onset_s,
            detected: detected_s.is_some(),
            code,
            detection_ms,
            budget_ms,
            passive_ms,
            actuation_while_latched: pushed_again,
            max_offset_mm: max_offset_m * 1e3,
            flange_contact: flange,
            passive_max_offset_mm: reference.0 * 1e3,
            flange_by_reaction,
            final_mode: s
                .supervisor_mode_final
                .clone()
                .unwrap_or_else(|| "-".into()),
            latent,
            pass,
        });
    }
    Ok(report("launch", cases))
}
