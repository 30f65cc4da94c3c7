//! Fault plans: what goes wrong, where and when, and how a simulation run
//! applies it, exactly and in ticks.
//!
//! A plan is TOML, a list of `[[fault]]` tables:
//!
//! ```toml
//! [[fault]]
//! kind = "nan"          # see FaultKind
//! target = "ws3-b"      # ws1-a .. ws4-b, gyro1, gyro2, a node, actuator1..4
//! at-s = 20.0           # or at-m = 480.0 (track position of the car body)
//! duration-s = 0.5      # optional; without it the fault stays
//! value = 0.001         # kind-specific size (see FaultKind)
//! ```
//!
//! Three kinds push the vehicle instead of merely stopping its steering:
//! `actuator-runaway` (a drive at its force limit whatever it is told),
//! `command-inverted` (the controller's output with the wrong sign) and
//! `controller-oscillation` (its output in a limit cycle through the force
//! limit near the bogie modes). None of them outlasts the passive state: a
//! drive without its permit is de-energised whatever its electronics want.

use crate::config::ConfigError;
use crate::graph::Hooks;
use actuators::{ActuatorParams, ForceServo};
use plant::Plant;
use rt_core::msg::{ActuatorState, ControlCommand, SensorFrame, BOGIES, WHEELSETS};
use rt_core::param::ParamError;
use rt_core::NodeKind;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What goes wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// A laser channel freezes at its last value.
    Stuck,
    /// A laser channel reads NaN.
    Nan,
    /// A laser channel's bias steps by `value` m (default 2 mm).
    BiasStep,
    /// A laser channel drifts at `value` m/s (default 5 mm/s).
    Drift,
    /// A laser channel's noise grows by `value` m rms (default 1 mm).
    NoiseBurst,
    /// The sensor frames stop arriving (the link drops them).
    Dropout,
    /// A gyro's reading steps by `value` rad/s (default 0.1).
    Gyro,
    /// A node stops publishing (it runs, says nothing).
    StopsPublishing,
    /// A node is killed (SIGKILL in process mode).
    Killed,
    /// A node is frozen for `duration-s` (SIGSTOP, then SIGCONT).
    Frozen,
    /// A node takes `value` ms longer per step (default 20 ms): it misses
    /// the steps in between.
    Late,
    /// An actuator's rod is jammed at its present stroke.
    ActuatorJammed,
    /// An actuator's force is lost (it pushes nothing, and its load cell
    /// says so).
    ActuatorForceLost,
    /// The supervisor is killed.
    SupervisorKilled,
    /// The position the controller looks the track map up at is off by
    /// `value` m (default 20 m): a map that is wrong by that much, or an
    /// odometer that slipped. Target `odometer` (or none).
    MapOffset,
    /// An actuator drives to its force limit whatever its command says
    /// (a servo valve stuck open, a drive's current loop lost): `value`'s
    /// sign says which way (default +1). It pushes through its own
    /// electronics' end-stop cut-off, onto the mechanical stop; only the
    /// loss of its permit (the power cut) ends it, at its rate limit.
    ActuatorRunaway,
    /// The controller's output with the wrong sign: every command
    /// (target `controller`) or one actuator's (`actuator1`..`4`, a sign
    /// error in one channel).
    CommandInverted,
    /// The controller's output in a limit cycle at `value` Hz (default 30,
    /// the bogie modes the D term of the paper's law excites), through the
    /// force limit either way: every command (target `controller`) or one
    /// actuator's.
    ControllerOscillation,
}

impl FaultKind {
    /// Every kind, in report order.
    pub const ALL: [FaultKind; 18] = [
        FaultKind::Stuck,
        FaultKind::Nan,
        FaultKind::BiasStep,
        FaultKind::Drift,
        FaultKind::NoiseBurst,
        FaultKind::Dropout,
        FaultKind::Gyro,
        FaultKind::StopsPublishing,
        FaultKind::Killed,
        FaultKind::Frozen,
        FaultKind::Late,
        FaultKind::ActuatorJammed,
        FaultKind::ActuatorForceLost,
        FaultKind::SupervisorKilled,
        FaultKind::MapOffset,
        FaultKind::ActuatorRunaway,
        FaultKind::CommandInverted,
        FaultKind::ControllerOscillation,
    ];

    /// The kebab-case name.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Stuck => "stuck",
            FaultKind::Nan => "nan",
            FaultKind::BiasStep => "bias-step",
            FaultKind::Drift => "drift",
            FaultKind::NoiseBurst => "noise-burst",
            FaultKind::Dropout => "dropout",
            FaultKind::Gyro => "gyro",
            FaultKind::StopsPublishing => "stops-publishing",
            FaultKind::Killed => "killed",
            FaultKind::Frozen => "frozen",
            FaultKind::Late => "late",
            FaultKind::ActuatorJammed => "actuator-jammed",
            FaultKind::ActuatorForceLost => "actuator-force-lost",
            FaultKind::SupervisorKilled => "supervisor-killed",
            FaultKind::MapOffset => "map-offset",
            FaultKind::ActuatorRunaway => "actuator-runaway",
            FaultKind::CommandInverted => "command-inverted",
            FaultKind::ControllerOscillation => "controller-oscillation",
        }
    }

    /// Whether the kind has a size (`value`): the others take none.
    pub fn takes_value(self) -> bool {
        matches!(
            self,
            FaultKind::BiasStep
                | FaultKind::Drift
                | FaultKind::NoiseBurst
                | FaultKind::Gyro
                | FaultKind::Late
                | FaultKind::MapOffset
                | FaultKind::ActuatorRunaway
                | FaultKind::ControllerOscillation
        )
    }

    /// The size used when a plan gives none.
    pub fn default_value(self) -> f64 {
        match self {
            FaultKind::BiasStep => 2e-3,
            FaultKind::Drift => 5e-3,
            FaultKind::NoiseBurst => 1e-3,
            FaultKind::Gyro => 0.1,
            FaultKind::Late => 20.0,
            FaultKind::MapOffset => 20.0,
            FaultKind::ActuatorRunaway => 1.0,
            FaultKind::ControllerOscillation => 30.0,
            _ => 0.0,
        }
    }
}

/// Where a fault strikes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Target {
    /// Wheelset `w`'s laser channel A (`b = false`) or B.
    Channel {
        /// Wheelset, 0..4.
        w: usize,
        /// Channel B.
        b: bool,
    },
    /// Bogie `b`'s gyro, 0..2.
    Gyro(usize),
    /// A node of the process set.
    Node(NodeKind),
    /// Wheelset `w`'s actuator, 0..4.
    Actuator(usize),
    /// The odometer (the track position in the sensor frame).
    Odometer,
}

impl Target {
    /// Parses `ws1-a`, `gyro2`, `controller`, `actuator3`, ...
    pub fn parse(s: &str) -> Option<Self> {
        if let Some(rest) = s.strip_prefix("ws") {
            let (n, ch) = rest.split_once('-')?;
            let w: usize = n.parse().ok()?;
            let b = match ch {
                "a" => false,
                "b" => true,
                _ => return None,
            };
            return (1..=WHEELSETS)
                .contains(&w)
                .then_some(Target::Channel { w: w - 1, b });
        }
        if let Some(n) = s.strip_prefix("gyro") {
            let b: usize = n.parse().ok()?;
            return (1..=BOGIES).contains(&b).then_some(Target::Gyro(b - 1));
        }
        if s == "odometer" {
            return Some(Target::Odometer);
        }
        if let Some(n) = s.strip_prefix("actuator") {
            let w: usize = n.parse().ok()?;
            return (1..=WHEELSETS)
                .contains(&w)
                .then_some(Target::Actuator(w - 1));
        }
        NodeKind::ALL
            .iter()
            .find(|k| k.name() == s)
            .map(|&k| Target::Node(k))
    }

    /// The name as written in a plan.
    pub fn name(self) -> String {
        match self {
            Target::Channel { w, b } => format!("ws{}-{}", w + 1, if b { "b" } else { "a" }),
            Target::Gyro(b) => format!("gyro{}", b + 1),
            Target::Node(k) => k.name().to_string(),
            Target::Actuator(w) => format!("actuator{}", w + 1),
            Target::Odometer => "odometer".to_string(),
        }
    }

    /// The wheelset it concerns, if one.
    pub fn wheelset(self) -> Option<usize> {
        match self {
            Target::Channel { w, .. } | Target::Actuator(w) => Some(w),
            _ => None,
        }
    }
}

/// One `[[fault]]` as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct FaultSpec {
    /// What.
    pub kind: FaultKind,
    /// Where (`ws1-a`, `gyro2`, `controller`, `actuator3`, ...); the
    /// supervisor kill needs none.
    #[serde(default)]
    pub target: Option<String>,
    /// Onset in simulated seconds.
    #[serde(default)]
    pub at_s: Option<f64>,
    /// Onset by track position of the car body centre, m.
    #[serde(default)]
    pub at_m: Option<f64>,
    /// How long it lasts; without it, it stays.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// Its size (see [`FaultKind`]); the kind's default without it.
    #[serde(default)]
    pub value: Option<f64>,
}

/// A plan as read from its file.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct FaultPlan {
    /// The faults.
    #[serde(default)]
    pub fault: Vec<FaultSpec>,
}

/// When a fault starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Onset {
    /// At a simulated time, s.
    Time(f64),
    /// When the car body centre reaches a track position, m.
    Position(f64),
}

/// One fault, checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// What.
    pub kind: FaultKind,
    /// Where.
    pub target: Target,
    /// When it starts.
    pub onset: Onset,
    /// How long it lasts, s.
    pub duration_s: Option<f64>,
    /// Its size.
    pub value: f64,
}

fn bad(path: &Path, key: String, value: String, expected: &str) -> ConfigError {
    ConfigError::Range {
        path: path.to_path_buf(),
        error: ParamError {
            key,
            value,
            expected: expected.into(),
        },
    }
}

impl FaultPlan {
    /// Reads and checks a plan file.
    pub fn load(path: &Path) -> Result<Vec<Fault>, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            what: "fault plan",
            path: path.to_path_buf(),
            error,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and checks plan text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Vec<Fault>, ConfigError> {
        let de = toml::Deserializer::parse(text).map_err(|e| ConfigError::Syntax {
            path: path.to_path_buf(),
            message: e.to_string().trim().to_string(),
        })?;
        let plan: FaultPlan =
            serde_path_to_error::deserialize(de).map_err(|e| ConfigError::Parse {
                path: path.to_path_buf(),
                key: e.path().to_string(),
                message: e.into_inner().to_string().trim().to_string(),
            })?;
        plan.fault
            .iter()
            .enumerate()
            .map(|(i, f)| f.check(path, i))
            .collect()
    }
}

impl FaultSpec {
    fn check(&self, path: &Path, i: usize) -> Result<Fault, ConfigError> {
        let key = |k: &str| format!("fault[{i}].{k}");
        let target = match (&self.target, self.kind) {
            (None, FaultKind::SupervisorKilled) => Target::Node(NodeKind::Supervisor),
            (None, FaultKind::MapOffset) => Target::Odometer,
            (None, _) => {
                return Err(bad(path, key("target"), "(missing)".into(), "a target"));
            }
            (Some(t), _) => Target::parse(t).ok_or_else(|| {
                bad(
                    path,
                    key("target"),
                    format!("{t:?}"),
                    "ws1-a .. ws4-b, gyro1, gyro2, plant, sensors, supervisor, actuators, \
                     controller, actuator1 .. actuator4, odometer",
                )
            })?,
        };
        let fits = match self.kind {
            FaultKind::Stuck
            | FaultKind::Nan
            | FaultKind::BiasStep
            | FaultKind::Drift
            | FaultKind::NoiseBurst => matches!(target, Target::Channel { .. }),
            FaultKind::Gyro => matches!(target, Target::Gyro(_)),
            FaultKind::Dropout => target == Target::Node(NodeKind::Sensors),
            FaultKind::StopsPublishing
            | FaultKind::Killed
            | FaultKind::Frozen
            | FaultKind::Late => matches!(target, Target::Node(_)),
            FaultKind::ActuatorJammed | FaultKind::ActuatorForceLost => {
                matches!(target, Target::Actuator(_))
            }
            FaultKind::SupervisorKilled => target == Target::Node(NodeKind::Supervisor),
            FaultKind::MapOffset => target == Target::Odometer,
            FaultKind::ActuatorRunaway => matches!(target, Target::Actuator(_)),
            FaultKind::CommandInverted | FaultKind::ControllerOscillation => matches!(
                target,
                Target::Actuator(_) | Target::Node(NodeKind::Controller)
            ),
        };
        if !fits {
            let expected = match self.kind {
                FaultKind::Gyro => "gyro1 or gyro2",
                FaultKind::Dropout => "sensors",
                FaultKind::ActuatorJammed
                | FaultKind::ActuatorForceLost
                | FaultKind::ActuatorRunaway => "actuator1 .. actuator4",
                FaultKind::CommandInverted | FaultKind::ControllerOscillation => {
                    "controller (every command) or actuator1 .. actuator4 (one)"
                }
                FaultKind::SupervisorKilled => "supervisor (or no target)",
                FaultKind::MapOffset => "odometer (or no target)",
                FaultKind::StopsPublishing
                | FaultKind::Killed
                | FaultKind::Frozen
                | FaultKind::Late => "a node: plant, sensors, supervisor, actuators, controller",
                _ => "a laser channel, ws1-a .. ws4-b",
            };
            return Err(bad(
                path,
                key("target"),
                format!("{:?} for kind {}", target.name(), self.kind.name()),
                expected,
            ));
        }
        let onset = match (self.at_s, self.at_m) {
            (Some(t), None) if t.is_finite() && t >= 0.0 => Onset::Time(t),
            (None, Some(x)) if x.is_finite() => Onset::Position(x),
            (Some(t), None) => {
                return Err(bad(
                    path,
                    key("at-s"),
                    format!("{t:?}"),
                    "seconds, 0 or more",
                ));
            }
            (None, Some(x)) => {
                return Err(bad(
                    path,
                    key("at-m"),
                    format!("{x:?}"),
                    "a finite position",
                ));
            }
            _ => {
                return Err(bad(
                    path,
                    key("at-s"),
                    "(both or neither of at-s, at-m)".into(),
                    "exactly one of at-s and at-m",
                ));
            }
        };
        if let Some(d) = self.duration_s {
            if !(d.is_finite() && d > 0.0) {
                return Err(bad(
                    path,
                    key("duration-s"),
                    format!("{d:?}"),
                    "seconds, more than 0",
                ));
            }
        }
        if self.kind == FaultKind::Frozen && self.duration_s.is_none() {
            return Err(bad(
                path,
                key("duration-s"),
                "(missing)".into(),
                "how long the node stays frozen",
            ));
        }
        if let (false, Some(v)) = (self.kind.takes_value(), self.value) {
            // A size the fault would ignore: better said than dropped.
            return Err(bad(
                path,
                key("value"),
                format!("{v:?}"),
                &format!("no `value` at all: `{}` has no size", self.kind.name()),
            ));
        }
        let value = self.value.unwrap_or(self.kind.default_value());
        let (fits, expected) = match self.kind {
            FaultKind::Late => (
                (1.0..=10_000.0).contains(&value),
                "a delay of 1 to 10000 ms",
            ),
            FaultKind::ActuatorRunaway => (
                value == 1.0 || value == -1.0,
                "the direction of the runaway, 1 or -1",
            ),
            FaultKind::ControllerOscillation => (
                (0.5..=200.0).contains(&value),
                "the limit cycle's frequency, 0.5 to 200 Hz",
            ),
            _ => (value.is_finite(), "a finite size"),
        };
        if !fits {
            return Err(bad(path, key("value"), format!("{value:?}"), expected));
        }
        Ok(Fault {
            kind: self.kind,
            target,
            onset,
            duration_s: self.duration_s,
            value,
        })
    }
}

/// Where one fault of a plan stands in a simulation run.
#[derive(Debug, Clone, Copy)]
struct Active {
    fault: Fault,
    /// The tick it started, once it has.
    from: Option<u64>,
    /// The channel value held since the onset.
    held: f64,
    /// An oscillation's start on the command's clock, s.
    cycle_from_s: Option<f64>,
}

/// Applies a plan to a simulation run, in ticks.
pub struct Injector {
    faults: Vec<Active>,
    tick_s: f64,
    /// A small, seeded generator for noise bursts (xorshift64*).
    rng: u64,
    /// The tick at which each fault started (for the report).
    pub started: Vec<Option<u64>>,
    actuators: ActuatorParams,
    /// Per fault, a runaway's drive: the force servo pushing to its limit.
    runaways: Vec<Option<ForceServo>>,
}

impl Injector {
    /// An injector for `faults` at ticks of `tick_s`; `seed` feeds the
    /// noise bursts; `actuators` are the drives a runaway takes over (a
    /// jammed mechanism holds with their linkage's locked stiffness).
    pub fn new(faults: &[Fault], tick_s: f64, seed: u64, actuators: &ActuatorParams) -> Self {
        Self {
            faults: faults
                .iter()
                .map(|&fault| Active {
                    fault,
                    from: None,
                    held: 0.0,
                    cycle_from_s: None,
                })
                .collect(),
            tick_s,
            rng: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
            started: vec![None; faults.len()],
            actuators: actuators.clone(),
            runaways: vec![None; faults.len()],
        }
    }

    /// Whether a command fault on `target` acts on wheelset `w`'s command.
    fn commands(target: Target, w: usize) -> bool {
        match target {
            Target::Actuator(t) => t == w,
            Target::Node(NodeKind::Controller) => true,
            _ => false,
        }
    }

    fn gauss(&mut self) -> f64 {
        let mut u = || {
            self.rng ^= self.rng >> 12;
            self.rng ^= self.rng << 25;
            self.rng ^= self.rng >> 27;
            (self.rng.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
        };
        let (a, b) = (u().max(1e-300), u());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }

    /// Starts the faults whose onset has come at plant tick `tick`, with
    /// the car body at `position_m`. Process mode calls it with the plant
    /// time a node knows; simulation mode before every tick.
    pub fn advance(&mut self, tick: u64, position_m: f64) {
        let t = tick as f64 * self.tick_s;
        for (i, a) in self.faults.iter_mut().enumerate() {
            if a.from.is_none() {
                let due = match a.fault.onset {
                    Onset::Time(at) => t + 1e-9 >= at,
                    Onset::Position(at) => position_m >= at,
                };
                if due {
                    a.from = Some(tick);
                    self.started[i] = Some(tick);
                }
            }
        }
    }

    /// The faults that act at `tick`.
    pub fn acting_now(&self, tick: u64) -> impl Iterator<Item = &Fault> {
        self.faults
            .iter()
            .filter(move |a| self.acting(a, tick))
            .map(|a| &a.fault)
    }

    /// Whether fault `a` acts at `tick`.
    fn acting(&self, a: &Active, tick: u64) -> bool {
        match a.from {
            Some(from) if tick >= from => a
                .fault
                .duration_s
                .is_none_or(|d| ((tick - from) as f64) < (d / self.tick_s).round()),
            _ => false,
        }
    }
}

impl Hooks for Injector {
    fn before_tick(&mut self, tick: u64, plant: &mut Plant) {
        self.advance(tick, plant.position_m());
        // Jams: the mechanism locks where it stands at the onset.
        for idx in 0..self.faults.len() {
            let a = self.faults[idx];
            if a.fault.kind != FaultKind::ActuatorJammed {
                continue;
            }
            let Target::Actuator(w) = a.fault.target else {
                continue;
            };
            let on = self.acting(&a, tick);
            let jam = &mut plant.vehicle_mut().jammed[w];
            if on && jam.is_none() {
                let angle = plant.truth(0, 0).wheelsets[w].yaw_rel_bogie_rad;
                let stiffness = self.actuators.linkage.locked_yaw_stiffness_n_m_per_rad;
                plant.vehicle_mut().jammed[w] = Some((angle, stiffness));
            } else if !on && jam.is_some() {
                *jam = None;
            }
        }
    }

    fn keep_frame(&mut self, tick: u64) -> bool {
        !self
            .faults
            .iter()
            .any(|a| a.fault.kind == FaultKind::Dropout && self.acting(a, tick))
    }

    fn on_frame(&mut self, tick: u64, f: &mut SensorFrame) {
        for idx in 0..self.faults.len() {
            let a = self.faults[idx];
            if !self.acting(&a, tick) {
                continue;
            }
            let since_s = (tick - a.from.unwrap_or(tick)) as f64 * self.tick_s;
            match a.fault.target {
                Target::Channel { w, b } => {
                    let v = if b {
                        &mut f.offset_b_m[w]
                    } else {
                        &mut f.offset_a_m[w]
                    };
                    match a.fault.kind {
                        FaultKind::Stuck => {
                            if tick == a.from.unwrap_or(tick) {
                                self.faults[idx].held = *v;
                            }
                            *v = self.faults[idx].held;
                        }
                        FaultKind::Nan => *v = f64::NAN,
                        FaultKind::BiasStep => *v += a.fault.value,
                        FaultKind::Drift => *v += a.fault.value * since_s,
                        FaultKind::NoiseBurst => {
                            let n = self.gauss();
                            let v = if b {
                                &mut f.offset_b_m[w]
                            } else {
                                &mut f.offset_a_m[w]
                            };
                            *v += a.fault.value * n;
                        }
                        _ => {}
                    }
                }
                Target::Gyro(b) if a.fault.kind == FaultKind::Gyro => {
                    f.bogie_yaw_rate_radps[b] += a.fault.value;
                }
                Target::Odometer if a.fault.kind == FaultKind::MapOffset => {
                    f.odometer_m += a.fault.value;
                }
                _ => {}
            }
        }
    }

    fn runs(&self, tick: u64, kind: NodeKind) -> bool {
        !self.faults.iter().any(|a| {
            a.fault.target == Target::Node(kind)
                && self.acting(a, tick)
                && match a.fault.kind {
                    FaultKind::StopsPublishing
                    | FaultKind::Killed
                    | FaultKind::Frozen
                    | FaultKind::SupervisorKilled => true,
                    // A step takes `value` ms more: it runs once, then
                    // misses the ticks until it is done.
                    FaultKind::Late => {
                        let every = (a.fault.value * 1e-3 / self.tick_s).round() as u64 + 1;
                        !(tick - a.from.unwrap_or(tick)).is_multiple_of(every)
                    }
                    _ => false,
                }
        })
    }

    fn on_actuator_state(&mut self, tick: u64, s: &mut ActuatorState) {
        let dt_s = self.tick_s;
        for idx in 0..self.faults.len() {
            let a = self.faults[idx];
            let Target::Actuator(w) = a.fault.target else {
                continue;
            };
            if !self.acting(&a, tick) {
                // A runaway that ends hands the drive back.
                self.runaways[idx] = None;
                continue;
            }
            match a.fault.kind {
                FaultKind::ActuatorForceLost => s.force_n[w] = 0.0,
                FaultKind::ActuatorRunaway => {
                    let limit = self.actuators.force_limit_n;
                    let demand = a.fault.value.signum() * limit;
                    // The drive takes over from the force it had; its end
                    // stops are the mechanism's (stroke 0: it does not
                    // stop at its own cut-off), its permit still powers it.
                    let servo = self.runaways[idx].get_or_insert_with(|| {
                        ForceServo::new(self.actuators.clone(), f64::INFINITY, dt_s)
                            .starting_at(s.force_n[w])
                    });
                    s.force_n[w] = servo.step(demand, s.enabled[w] != 0, 0.0);
                }
                _ => {}
            }
        }
    }

    fn on_command(&mut self, tick: u64, c: &mut ControlCommand) {
        let limit = self.actuators.force_limit_n;
        for idx in 0..self.faults.len() {
            let a = self.faults[idx];
            if !self.acting(&a, tick) {
                continue;
            }
            match a.fault.kind {
                FaultKind::CommandInverted => {
                    for w in 0..WHEELSETS {
                        if Self::commands(a.fault.target, w) {
                            c.force_n[w] = -c.force_n[w];
                        }
                    }
                }
                FaultKind::ControllerOscillation => {
                    // The phase runs on the command's own stamps, so the
                    // cycle is smooth whatever the node knows of plant
                    // time.
                    let t_s = c.header.stamp_ns as f64 * 1e-9;
                    let from_s = *self.faults[idx].cycle_from_s.get_or_insert(t_s);
                    let phase = std::f64::consts::TAU * a.fault.value * (t_s - from_s);
                    for w in 0..WHEELSETS {
                        if Self::commands(a.fault.target, w) {
                            c.force_n[w] =
                                (c.force_n[w] + limit * phase.sin()).clamp(-limit, limit);
                        }
                    }
                }
                _ => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Vec<Fault>, ConfigError> {
        FaultPlan::parse(text, Path::new("plan.toml"))
    }

    #[test]
    fn a_plan_reads_every_kind_with_its_target_and_onset() {
        let f = parse(
            "[[fault]]\nkind = \"nan\"\ntarget = \"ws3-b\"\nat-s = 20.0\n\
             [[fault]]\nkind = \"frozen\"\ntarget = \"controller\"\nat-m = 480.0\nduration-s = 0.2\n\
             [[fault]]\nkind = \"supervisor-killed\"\nat-s = 1.0\n\
             [[fault]]\nkind = \"map-offset\"\nat-m = 300.0\nvalue = -15.0\n",
        )
        .unwrap();
        assert_eq!(f[3].target, Target::Odometer);
        assert_eq!(f[3].value, -15.0);
        assert_eq!(f[0].target, Target::Channel { w: 2, b: true });
        assert_eq!(f[0].onset, Onset::Time(20.0));
        assert_eq!(f[1].onset, Onset::Position(480.0));
        assert_eq!(f[1].duration_s, Some(0.2));
        assert_eq!(f[2].target, Target::Node(NodeKind::Supervisor));
        for k in FaultKind::ALL {
            let t = serde_json::to_string(&k).unwrap();
            assert_eq!(t, format!("\"{}\"", k.name()));
        }
    }

    #[test]
    fn the_faults_that_push_read_with_their_targets_and_sizes() {
        let f = parse(
            "[[fault]]\nkind = \"actuator-runaway\"\ntarget = \"actuator2\"\nat-s = 1.0\nvalue = -1.0\n\
             [[fault]]\nkind = \"command-inverted\"\ntarget = \"controller\"\nat-s = 1.0\n\
             [[fault]]\nkind = \"controller-oscillation\"\ntarget = \"actuator3\"\nat-s = 1.0\n",
        )
        .unwrap();
        assert_eq!((f[0].target, f[0].value), (Target::Actuator(1), -1.0));
        assert_eq!(f[1].target, Target::Node(NodeKind::Controller));
        assert_eq!((f[2].target, f[2].value), (Target::Actuator(2), 30.0));
        let bad = |kind: &str, target: &str, value: &str| {
            parse(&format!(
                "[[fault]]\nkind = \"{kind}\"\ntarget = \"{target}\"\nat-s = 1.0\n{value}"
            ))
            .unwrap_err()
            .to_string()
        };
        let e = bad("actuator-runaway", "actuator1", "value = 0.5\n");
        assert!(e.contains("fault[0].value") && e.contains("1 or -1"), "{e}");
        let e = bad("controller-oscillation", "controller", "value = 500.0\n");
        assert!(e.contains("0.5 to 200 Hz"), "{e}");
        let e = bad("command-inverted", "ws1-a", "");
        assert!(e.contains("controller (every command)"), "{e}");
        let e = bad("actuator-runaway", "controller", "");
        assert!(e.contains("actuator1 .. actuator4"), "{e}");
    }

    /// A size given to a kind that has none would be ignored: it is
    /// refused, naming the fault and the kind.
    #[test]
    fn a_value_for_a_kind_without_a_size_is_refused() {
        for (kind, target) in [
            ("stuck", "ws1-a"),
            ("nan", "ws2-b"),
            ("killed", "controller"),
            ("actuator-jammed", "actuator1"),
            ("command-inverted", "controller"),
        ] {
            let e = parse(&format!(
                "[[fault]]\nkind = \"{kind}\"\ntarget = \"{target}\"\nat-s = 1.0\nvalue = 5.0\n"
            ))
            .unwrap_err()
            .to_string();
            assert!(
                e.contains("fault[0].value") && e.contains(&format!("`{kind}` has no size")),
                "{e}"
            );
            // Without it, the same fault reads.
            parse(&format!(
                "[[fault]]\nkind = \"{kind}\"\ntarget = \"{target}\"\nat-s = 1.0\n"
            ))
            .unwrap();
        }
        assert!(FaultKind::BiasStep.takes_value() && !FaultKind::Stuck.takes_value());
    }

    fn injector(plan: &str) -> Injector {
        Injector::new(&parse(plan).unwrap(), 1e-3, 1, &ActuatorParams::default())
    }

    #[test]
    fn a_runaway_drives_to_its_limit_whatever_it_is_told_until_its_permit_goes() {
        let mut inj = injector(
            "[[fault]]\nkind = \"actuator-runaway\"\ntarget = \"actuator2\"\nat-s = 0.01\nvalue = -1.0\n",
        );
        let limit = ActuatorParams::default().force_limit_n;
        let mut s = ActuatorState {
            enabled: [1; WHEELSETS],
            ..ActuatorState::default()
        };
        let mut last = 0.0;
        for tick in 0..40u64 {
            inj.advance(tick, 0.0);
            // The healthy servo holds 3 kN; the runaway takes over from it.
            s.force_n = [3e3; WHEELSETS];
            inj.on_actuator_state(tick, &mut s);
            let f = s.force_n[1];
            if tick < 10 {
                assert_eq!(f, 3e3, "before the onset");
            } else {
                // Down at the rate limit, 2 kN per tick at most.
                assert!(
                    f <= last + 1e-9 && last - f <= 2e3 + 1e-9,
                    "tick {tick}: {f}"
                );
            }
            assert_eq!(s.force_n[0], 3e3, "the others follow their commands");
            last = f;
        }
        // The servo's lag closes on the limit the other way.
        assert!((last + limit).abs() < 1.0, "{last}");
        // Its permit withdrawn, it comes off at the rate limit and stays off.
        s.enabled = [0; WHEELSETS];
        for tick in 40..60u64 {
            s.force_n = [0.0; WHEELSETS];
            inj.on_actuator_state(tick, &mut s);
        }
        assert_eq!(s.force_n[1], 0.0);
    }

    #[test]
    fn command_faults_invert_or_swing_the_commands_they_strike() {
        let command = |tick: u64| ControlCommand {
            force_n: [1e3, 2e3, 3e3, 4e3],
            header: rt_core::msg::Header {
                seq: tick + 1,
                stamp_ns: tick * 1_000_000,
                origin_ns: 0,
            },
            ..ControlCommand::default()
        };
        let mut one = injector(
            "[[fault]]\nkind = \"command-inverted\"\ntarget = \"actuator4\"\nat-s = 0.0\n",
        );
        let mut all = injector(
            "[[fault]]\nkind = \"command-inverted\"\ntarget = \"controller\"\nat-s = 0.0\n",
        );
        let (mut a, mut b) = (command(0), command(0));
        one.advance(0, 0.0);
        all.advance(0, 0.0);
        one.on_command(0, &mut a);
        all.on_command(0, &mut b);
        assert_eq!(a.force_n, [1e3, 2e3, 3e3, -4e3]);
        assert_eq!(b.force_n, [-1e3, -2e3, -3e3, -4e3]);
        // A 25 Hz limit cycle on actuator 1: through the limit both ways
        // in every period of 40 ms, the others untouched.
        let mut osc = injector(
            "[[fault]]\nkind = \"controller-oscillation\"\ntarget = \"actuator1\"\nat-s = 0.0\nvalue = 25.0\n",
        );
        let limit = ActuatorParams::default().force_limit_n;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for tick in 0..40u64 {
            osc.advance(tick, 0.0);
            let mut c = command(tick);
            osc.on_command(tick, &mut c);
            lo = lo.min(c.force_n[0]);
            hi = hi.max(c.force_n[0]);
            assert_eq!(&c.force_n[1..], &[2e3, 3e3, 4e3]);
        }
        assert_eq!((lo, hi), (-limit + 1e3, limit));
    }

    #[test]
    fn a_bad_plan_names_the_fault_and_the_key() {
        let e = parse("[[fault]]\nkind = \"nan\"\ntarget = \"ws5-a\"\nat-s = 1.0\n").unwrap_err();
        assert!(e.to_string().contains("fault[0].target"), "{e}");
        let e = parse("[[fault]]\nkind = \"gyro\"\ntarget = \"ws1-a\"\nat-s = 1.0\n").unwrap_err();
        assert!(e.to_string().contains("gyro1 or gyro2"), "{e}");
        let e = parse("[[fault]]\nkind = \"nan\"\ntarget = \"ws1-a\"\n").unwrap_err();
        assert!(
            e.to_string().contains("exactly one of at-s and at-m"),
            "{e}"
        );
        let e =
            parse("[[fault]]\nkind = \"frozen\"\ntarget = \"plant\"\nat-s = 1.0\n").unwrap_err();
        assert!(e.to_string().contains("fault[0].duration-s"), "{e}");
        let e = parse("[[fault]]\nkind = \"melted\"\n").unwrap_err();
        assert!(e.to_string().contains("fault[0].kind"), "{e}");
        let e = parse("[[fault]]\nkind = \"nan\"\ntarget = \"ws1-a\"\nat-s = 1.0\nsize = 2\n")
            .unwrap_err();
        assert!(e.to_string().contains("size"), "{e}");
    }
}
