//! The simulation campaign: every case run in the simulation runtime,
//! with a probe on the published samples that times detection, the
//! passive state and the actuators' force against the plan's onset.

use super::hazard::{Hazard, HazardKind, HazardWatch};
use super::rule::{self, passive_wheelsets};
use super::{matrix_cases, report, CampaignConfig, CampaignReport, CaseReport, CaseSpec};
use crate::sweep::{self, Shard};
use plant::{Plant, Variant};
use rt_core::msg::{ActuatorState, Mode, Permit, SensorFrame, BOGIES, WHEELSETS};
use rt_core::NodeKind;
use stack::config::Config;
use stack::faults::{Fault, FaultKind, Injector, Onset, Target};
use stack::simrun::{self, Hooks};
use std::sync::{Arc, Mutex, OnceLock, PoisonError};

/// The actuators' permit timeout in a run without any reaction: they keep
/// the last permit for longer than such a run lasts.
const NO_REACTION_PERMIT_TIMEOUT_MS: f64 = 10_000.0;

/// Watches a case tick by tick around the injector.
struct Probe {
    inner: Injector,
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
    /// The first hazard after the onset.
    hazard: HazardWatch,
    /// The forces applied in every tick from the onset's on: what the
    /// drives must bring to zero, at best, to be passive.
    applied_since_onset_n: Vec<[f64; WHEELSETS]>,
    /// The supervisor's reaction taken out: from the onset every permit
    /// grants every actuator, whatever the supervisor found.
    no_reaction: bool,
}

impl Hooks for Probe {
    fn observe(&mut self, tick: u64, s: &stack::simrun::Samples) {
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
            let contacts = plant.contacts();
            for (w, c) in contacts.iter().enumerate() {
                let y = plant.state()[plant::model::wheelset_dof(w)];
                self.max_offset_m = self.max_offset_m.max(y.abs());
                if c.flange_n != 0.0 {
                    self.flange = true;
                }
            }
            self.hazard.check(tick, plant);
        }
    }
    fn on_command(&mut self, tick: u64, c: &mut rt_core::msg::ControlCommand) {
        let before = c.force_n;
        self.inner.on_command(tick, c);
        // A command fault matters from the first command it changed (an
        // inverted zero is zero).
        let changed = (0..WHEELSETS).any(|w| (c.force_n[w] - before[w]).abs() > self.floor_n);
        if changed && self.effect_tick.is_none() {
            self.effect_tick = Some(tick);
        }
    }
    fn on_permit(&mut self, tick: u64, p: &mut Permit) {
        if self.no_reaction && tick >= self.onset_tick {
            p.mode = Mode::Active as u8;
            p.permit = [1; WHEELSETS];
            p.fault_code = 0;
            p.fault_source = 0;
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
    fn applied(&mut self, tick: u64, forces_n: &[f64; WHEELSETS]) {
        self.applied_n = *forces_n;
        if tick >= self.onset_tick {
            self.applied_since_onset_n.push(*forces_n);
        }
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
pub(super) fn passive_reference(base: &Config, onset_s: f64, after_s: f64) -> (f64, bool) {
    let never = Fault {
        kind: FaultKind::Killed,
        target: Target::Node(NodeKind::Controller),
        onset: Onset::Time(0.0),
        duration_s: None,
        value: 0.0,
    };
    let (_, probe, _) = probe_run(base, never, onset_s, after_s, (false, &[]));
    (probe.max_offset_m, probe.flange)
}

/// The fault tolerance time of `fault` from `onset_s`: the run with no
/// reaction at all (every permit granted from the onset, the actuators'
/// own permit watchdog out of the way), watched for `horizon_s` for the
/// first hazard. Returns the hazard and its time after the onset (or
/// the fault's first effect), ms, and when the fault first changed
/// anything, s after the onset (`None`: not within the horizon): until a
/// supervisor can see the fault, the run with a reaction is this one.
pub(super) fn fault_tolerance(
    base: &Config,
    c: &CampaignConfig,
    fault: Fault,
    onset_s: f64,
) -> (Option<(Hazard, f64)>, Option<f64>) {
    let (cfg, probe, _) = probe_run(base, fault, onset_s, c.ftti_horizon_s, (true, &c.hazards));
    let tick_s = cfg.run.tick_us as f64 * 1e-6;
    let effect_s = probe
        .effect_tick
        .map(|t| t.saturating_sub(probe.onset_tick) as f64 * tick_s);
    let hazard = probe.hazard.first().map(|h| {
        let ticks = h.tick.saturating_sub(probe.counted_from(fault.kind));
        (h.clone(), ticks as f64 * tick_s * 1e3)
    });
    (hazard, effect_s)
}

impl Probe {
    /// Where a case's times count from: the onset, or for a fault that
    /// changes nothing at first, its first effect (a map offset where the
    /// map starts to differ, a command fault on its first changed
    /// command: an inverted zero is zero).
    fn counted_from(&self, kind: FaultKind) -> u64 {
        if counts_from_first_effect(kind) {
            self.effect_tick.unwrap_or(self.onset_tick)
        } else {
            self.onset_tick
        }
    }
}

/// Whether a fault of `kind` may change nothing at first, so that its
/// times count from its first effect: a map offset where the map starts to
/// differ, a command fault on its first changed command.
fn counts_from_first_effect(kind: FaultKind) -> bool {
    matches!(
        kind,
        FaultKind::MapOffset | FaultKind::CommandInverted | FaultKind::ControllerOscillation
    )
}

/// A run of `fault` from `onset_s` for `after_s`, watched for the
/// `hazards`, with the supervisor's reaction or (`no_reaction`) without.
fn probe_run(
    base: &Config,
    fault: Fault,
    onset_s: f64,
    after_s: f64,
    (no_reaction, hazards): (bool, &[HazardKind]),
) -> (Config, Probe, simrun::SimOutcome) {
    let mut cfg = base.clone();
    if no_reaction {
        cfg.actuators.permit_timeout_ms = NO_REACTION_PERMIT_TIMEOUT_MS;
    }
    cfg.run.duration_s = onset_s + after_s;
    cfg.run.window_s = [0.0, cfg.run.duration_s];
    let tick_s = cfg.run.tick_us as f64 * 1e-6;
    let onset_tick = (onset_s / tick_s).round() as u64;
    let mut probe = Probe {
        inner: Injector::new(&[fault], tick_s, cfg.run.seed, &cfg.actuators),
        onset_tick,
        watchdog_tick: None,
        passive_tick: [None; WHEELSETS],
        withdrawn_tick: [None; WHEELSETS],
        pushed_again: false,
        demanded: false,
        jam_threshold_n: (fault.kind == FaultKind::ActuatorJammed)
            .then_some(cfg.supervisor.jam_force_change_n),
        onset_force_n: None,
        floor_n: super::passive_floor_n(&cfg.actuators),
        max_offset_m: 0.0,
        flange: false,
        target: fault.target,
        applied_n: [0.0; WHEELSETS],
        true_curvature_1pm: [0.0; BOGIES],
        bogie_half_distance_m: cfg.vehicle.bogie_half_distance_m,
        max_curvature_error_1pm: 0.0,
        curvature_tolerance_1pm: cfg.supervisor.curvature_disagreement_1pm,
        effect_tick: None,
        hazard: HazardWatch::new(&cfg, hazards),
        applied_since_onset_n: Vec::new(),
        no_reaction,
    };
    let out = simrun::run_with(&cfg, Variant::Active, &mut probe);
    (cfg, probe, out)
}

/// The passive bogie's largest offset and flange contact over a stretch
/// (onset, how long), each stretch run once, by whichever case needs it
/// first (the others on it wait for that run, not run it again).
#[derive(Default)]
struct References(Mutex<Vec<((f64, f64), Reference)>>);

/// One stretch's largest offset and flange contact, once its run is done.
type Reference = Arc<OnceLock<(f64, bool)>>;

impl References {
    fn over(&self, cfg: &Config, onset_s: f64, after_s: f64) -> (f64, bool) {
        let key = (onset_s, after_s);
        let cell = {
            let mut known = self.0.lock().unwrap_or_else(PoisonError::into_inner);
            match known.iter().find(|(k, _)| *k == key) {
                Some((_, cell)) => Arc::clone(cell),
                None => {
                    let cell = Arc::new(OnceLock::new());
                    known.push((key, Arc::clone(&cell)));
                    cell
                }
            }
        };
        *cell.get_or_init(|| passive_reference(cfg, onset_s, after_s))
    }
}

/// How long a case of `kind` from `onset_s` runs after its onset: its
/// kind's time to be caught, and past the hazard the same fault reaches
/// without a reaction (`ftti`), to show what the reaction made of it. A
/// fault that shows late (a map offset on straight track, where the map's
/// transition comes; a command fault there, where the law rests until the
/// curve) runs until its budget from its first effect (`effect_s` after
/// the onset, from the run without a reaction: until a supervisor can see
/// the fault, the two runs are one) has passed.
pub(super) fn case_after_s(
    base: &Config,
    c: &CampaignConfig,
    kind: FaultKind,
    onset_s: f64,
    (ftti, effect_s): (Option<&(Hazard, f64)>, Option<f64>),
) -> f64 {
    let speed_kmh = base.run.speed_kmh;
    let late_s = match effect_s {
        Some(e) if counts_from_first_effect(kind) => e + c.budget_ms(kind, speed_kmh) * 1e-3 + 0.5,
        _ => 0.0,
    };
    let past_hazard_s = ftti.map_or(0.0, |(h, _)| h.at_s(base) - onset_s + 0.5);
    c.run_after_s(kind, speed_kmh)
        .max(late_s)
        .max(past_hazard_s)
}

/// Runs one case, against the passive bogie over the same stretch.
fn run_case(
    base: &Config,
    c: &CampaignConfig,
    spec: CaseSpec,
    (onset_label, onset_s): (&str, f64),
    references: &References,
) -> CaseReport {
    let (kind, target) = (spec.kind, spec.target);
    let fault = spec.fault(onset_s);
    // Without a reaction first: the case then runs until past the hazard it
    // would have reached, to show what the reaction made of it.
    let (ftti, effect_s) = fault_tolerance(base, c, fault, onset_s);
    let budget_ms = c.budget_ms(kind, base.run.speed_kmh);
    let after_s = case_after_s(base, c, kind, onset_s, (ftti.as_ref(), effect_s));
    let (cfg, probe, out) = probe_run(base, fault, onset_s, after_s, (false, &c.hazards));
    let tick_s = cfg.run.tick_us as f64 * 1e-6;
    let onset_ns = probe.onset_tick * cfg.run.tick_us * 1000;
    let first_after_onset =
        |o: &simrun::SimOutcome| o.faults.iter().find(|f| f.detected_ns >= onset_ns).copied();
    let reference = references.over(base, onset_s, after_s);
    let fault_found = first_after_onset(&out);
    let (detected_tick, code, source): (Option<u64>, Option<String>, Option<u16>) =
        match (fault_found, kind) {
            (Some(f), _) => (
                Some(f.detected_ns / (cfg.run.tick_us * 1000)),
                Some(f.code.name().to_string()),
                Some(f.source),
            ),
            (None, FaultKind::SupervisorKilled) => (
                probe.watchdog_tick,
                probe
                    .watchdog_tick
                    .map(|_| rule::PERMIT_TIMEOUT.to_string()),
                None,
            ),
            (None, _) => (None, None, None),
        };
    let wheelsets = passive_wheelsets(target, source);
    let from_tick = probe.counted_from(kind);
    let detection_ms = detected_tick.map(|t| (t.saturating_sub(from_tick)) as f64 * tick_s * 1e3);
    let passive_tick = detected_tick.and_then(|d| {
        wheelsets
            .iter()
            .map(|&w| probe.passive_tick[w].map(|p| p.max(d)))
            .try_fold(d, |acc, x| x.map(|x| acc.max(x)))
    });
    let ms = |ticks: u64| ticks as f64 * tick_s * 1e3;
    let passive_ms = passive_tick.zip(detected_tick).map(|(p, d)| ms(p - d));
    let reaction_ms = passive_tick.map(|p| ms(p.saturating_sub(from_tick)));
    // The soonest any reaction could make them passive, from the forces
    // of the sample that shows the fault.
    let seen = (from_tick + 1 - probe.onset_tick) as usize;
    let seen_n = probe.applied_since_onset_n.get(seen).map_or(0.0, |f| {
        wheelsets.iter().map(|&w| f[w].abs()).fold(0.0, f64::max)
    });
    let reaction_floor_ms = super::reaction_floor_ms(&cfg.actuators, tick_s, seen_n);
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
            FaultKind::CommandInverted | FaultKind::ControllerOscillation => {
                probe.effect_tick.is_none()
            }
            _ => false,
        };
    let flange_by_reaction = rule::flange_by_reaction(probe.flange, probe.max_offset_m, reference);
    let observed = rule::Observed {
        detection: detection_ms.map(|after_ms| rule::Detection {
            code: code.clone().unwrap_or_default(),
            source,
            after_ms,
        }),
        passive_ms,
        reaction_ms,
        reaction_floor_ms,
        ftti,
        hazard_reached: probe.hazard.first().map(|h| h.to_string()),
        pushed_again: probe.pushed_again,
        latent,
        flange_by_reaction,
        budget_ms,
    };
    let (pass, failures) = rule::judge(c, kind, target, &observed);
    CaseReport {
        kind: kind.name().into(),
        target: target.name(),
        value: spec.value,
        onset: onset_label.into(),
        onset_s,
        detected: detected_tick.is_some(),
        code,
        detection_ms,
        budget_ms,
        passive_ms,
        reaction_ms,
        reaction_floor_ms,
        infeasible: observed.infeasible(),
        ftti_ms: observed.ftti.as_ref().map(|f| f.1),
        hazard: observed.ftti.as_ref().map(|f| f.0.to_string()),
        ftti_margin_ms: observed.ftti_margin_ms(),
        hazard_reached: observed.hazard_reached.clone(),
        actuation_while_latched: probe.pushed_again,
        failures,
        max_offset_mm: probe.max_offset_m * 1e3,
        flange_contact: probe.flange,
        passive_max_offset_mm: reference.0 * 1e3,
        flange_by_reaction,
        final_mode: out.final_mode.unwrap_or(Mode::Passive).name().into(),
        latent,
        pass,
        spoiled: Vec::new(),
        inconclusive: false,
    }
}

/// The campaign's cases in report order: each matrix case at each onset.
fn items(c: &CampaignConfig) -> Vec<(CaseSpec, (&'static str, f64))> {
    matrix_cases()
        .flat_map(|spec| {
            CampaignConfig::ONSET_LABELS
                .iter()
                .zip(c.onsets_s)
                .map(move |(&label, onset)| (spec, (label, onset)))
        })
        .collect()
}

/// How many cases the campaign has.
pub fn case_count(c: &CampaignConfig) -> usize {
    items(c).len()
}

/// Runs the cases of the matrix that `shard` picks (all of them without
/// one) on `cfg`'s vehicle and track, on every core of the current rayon
/// pool, in report order.
pub fn run_cases(cfg: &Config, c: &CampaignConfig, shard: Option<Shard>) -> Vec<CaseReport> {
    let picked: Vec<_> = items(c)
        .into_iter()
        .enumerate()
        .filter(|(k, _)| shard.is_none_or(|s| s.picks(*k)))
        .map(|(_, item)| item)
        .collect();
    let references = References::default();
    sweep::par_map("campaign", &picked, |&(spec, onset)| {
        run_case(cfg, c, spec, onset, &references)
    })
}

/// Runs the whole matrix on `cfg`'s vehicle and track.
pub fn run(cfg: &Config, c: &CampaignConfig) -> CampaignReport {
    report("sim", run_cases(cfg, c, None))
}
