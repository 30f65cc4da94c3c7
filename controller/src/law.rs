//! The steering control law of one car: four independent wheelset loops.

use crate::model::SteeringModel;
use crate::pid::{Pid, PidGains};
use crate::reference::{pure_rolling_offset_m, CurvatureEstimator};
use crate::stroke_hold::{StrokeHold, StrokeHoldParams, StrokeNow};
use crate::two_dof::{TwoDofLoop, TwoDofParams};
use rt_core::msg::{bogie_of, BOGIES, WHEELSETS};
use rt_core::param::{check_range, ParamError};
use serde::{Deserialize, Serialize};

/// Which control law runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// The paper's PID exactly as published: P 1e7, I 2e6, D 4.3e6 (N m of
    /// wheelset yaw torque per m, per m s, per m/s of offset error).
    Paper,
    /// The paper's P and I plus a feed-forward of the steady curving torque
    /// (the torque that holds the wheelset radial against the primary yaw
    /// stiffness, k_ψ l κ, from the estimated curvature), so the integral
    /// has only the remainder to build up.
    Feedforward,
    /// The designed default: a reference model, a feed-forward through the
    /// inverse of the speed-scheduled plant model and a rolled-off PID on
    /// the error to the model's response (see [`crate::two_dof`]).
    TwoDof,
}

impl ControllerKind {
    /// The kebab-case name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Paper => "paper",
            ControllerKind::Feedforward => "feedforward",
            ControllerKind::TwoDof => "two-dof",
        }
    }
}

/// Where the controller's curvature (and so its reference and its
/// feed-forward) comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CurvatureSource {
    /// The bogie's yaw rate over speed, low-passed: needs nothing but the
    /// sensors, lags the track by the filter and sees the bogie, not each
    /// wheelset.
    Gyro,
    /// The line's track map looked up at each wheelset's position by the
    /// odometer (plus `preview-m`): exact where the map and the odometer
    /// are right. Without a valid odometer reading the gyro estimate is
    /// used.
    TrackMap,
    /// The track map, as `track-map`, checked against the gyros: the
    /// command says so, and the supervisor latches `curvature-disagreement`
    /// when the map's curvature at a bogie and the bogie's yaw rate over
    /// speed disagree for too long (a wrong map or odometer).
    Fused,
}

impl CurvatureSource {
    /// The kebab-case name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            CurvatureSource::Gyro => "gyro",
            CurvatureSource::TrackMap => "track-map",
            CurvatureSource::Fused => "fused",
        }
    }
}

/// The controller's configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ControllerParams {
    /// Which law.
    pub kind: ControllerKind,
    /// Gains of the paper's PID.
    pub paper: PidGains,
    /// Gains of the feed-forward controller's PI part. A partial table
    /// keeps this law's own defaults for the keys it leaves out (its
    /// derivative gain is 0, not the paper's).
    #[serde(deserialize_with = "feedforward_gains")]
    pub feedforward: PidGains,
    /// The two-degree-of-freedom law's reference model, feed-forward and
    /// feedback.
    pub two_dof: TwoDofParams,
    /// The two-dof law's hold of each actuator short of its end stop (see
    /// [`crate::stroke_hold`]).
    pub stroke_hold: StrokeHoldParams,
    /// Scale of the radial-steering torque k_ψ l κ that the feed-forward
    /// and two-dof laws add (1: all of it).
    pub feedforward_gain: f64,
    /// Time constant of the curvature estimate's low-pass filter.
    pub curvature_filter_s: f64,
    /// Below this speed the curvature estimate, and so the reference, is zero.
    pub min_speed_mps: f64,
    /// Below this estimated curvature the track counts as straight and the
    /// loop is off (the paper: "in a straight line, controller is turned
    /// off"); 1/3000 m is a radius of 3 km.
    pub min_curvature_1pm: f64,
    /// When the loop is switched on, its output is faded in over this time.
    pub soft_start_s: f64,
    /// Where the curvature comes from.
    pub curvature_source: CurvatureSource,
    /// With the track map: how far ahead of each wheelset the law looks up
    /// the curvature it steers to, so the steering leads the curvature by
    /// the wheelset's own response time. (The two-dof law also looks ahead
    /// by its reference model's lag, speed × 2ζ/ω, on top.) The reference
    /// the law publishes is the one at the wheelset itself.
    pub preview_m: f64,
    /// The reference offset stays this far inside the flangeway clearance:
    /// where Eq. (7) asks for more (a tight curve at low conicity), no
    /// offset inside the clearance rolls purely, and steering the wheelset
    /// onto its flange would only add the flange's wear to the creep's.
    pub flange_margin_m: f64,
    /// A sine added to one wheelset's reference, to sweep the loop.
    pub excitation: Excitation,
}

/// `[controller.excitation]`: a sine on one wheelset's reference offset, from
/// a time on (the law's own time, its samples counted), for sweeping the
/// closed loop through the whole stack: in simulation, on a HIL rig, or on
/// the vehicle at standstill on rollers. Both the reference the law steers
/// to and the one it publishes carry it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct Excitation {
    /// Which wheelset (1-4); 0: none.
    pub wheelset: usize,
    /// Amplitude, m.
    pub amplitude_m: f64,
    /// Frequency, Hz.
    pub frequency_hz: f64,
    /// Law time at which the sine starts (at phase 0).
    pub start_s: f64,
}

impl Default for Excitation {
    fn default() -> Self {
        Self {
            wheelset: 0,
            amplitude_m: 0.5e-3,
            frequency_hz: 1.0,
            start_s: 1.0,
        }
    }
}

impl Excitation {
    /// The offset added to wheelset `w`'s (0-based) reference at law time
    /// `t_s`.
    pub fn at(&self, w: usize, t_s: f64) -> f64 {
        if self.wheelset != w + 1 || t_s < self.start_s {
            return 0.0;
        }
        self.amplitude_m * (std::f64::consts::TAU * self.frequency_hz * (t_s - self.start_s)).sin()
    }
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            kind: ControllerKind::TwoDof,
            paper: PidGains::default(),
            feedforward: feedforward_default_gains(),
            two_dof: TwoDofParams::default(),
            stroke_hold: StrokeHoldParams::default(),
            feedforward_gain: 1.0,
            curvature_filter_s: 0.2,
            min_speed_mps: 2.0,
            min_curvature_1pm: 1.0 / 3000.0,
            soft_start_s: 0.2,
            curvature_source: CurvatureSource::Fused,
            preview_m: 0.0,
            flange_margin_m: 1e-3,
            excitation: Excitation::default(),
        }
    }
}

/// The feed-forward law's default gains: the paper's P and I, no D.
pub fn feedforward_default_gains() -> PidGains {
    PidGains {
        d: 0.0,
        ..PidGains::default()
    }
}

/// `[controller.feedforward]`: the keys given, over the feed-forward law's
/// own defaults (serde's container default would fill them from
/// `PidGains::default`, the paper's, with its D of 4.3e6).
fn feedforward_gains<'de, D: serde::Deserializer<'de>>(d: D) -> Result<PidGains, D::Error> {
    #[derive(Deserialize)]
    #[serde(rename_all = "kebab-case", deny_unknown_fields)]
    struct Given {
        p: Option<f64>,
        i: Option<f64>,
        d: Option<f64>,
        derivative_filter_s: Option<f64>,
        output_limit: Option<f64>,
        derivative_on_measurement: Option<bool>,
    }
    let g = Given::deserialize(d)?;
    let base = feedforward_default_gains();
    Ok(PidGains {
        p: g.p.unwrap_or(base.p),
        i: g.i.unwrap_or(base.i),
        d: g.d.unwrap_or(base.d),
        derivative_filter_s: g.derivative_filter_s.unwrap_or(base.derivative_filter_s),
        output_limit: g.output_limit.unwrap_or(base.output_limit),
        derivative_on_measurement: g
            .derivative_on_measurement
            .unwrap_or(base.derivative_on_measurement),
    })
}

impl ControllerParams {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |n: &str| format!("{prefix}.{n}");
        for (name, g) in [("paper", &self.paper), ("feedforward", &self.feedforward)] {
            let kk = |n: &str| format!("{prefix}.{name}.{n}");
            check_range(&kk("p"), g.p, 0.0, 1e10)?;
            check_range(&kk("i"), g.i, 0.0, 1e10)?;
            check_range(&kk("d"), g.d, 0.0, 1e10)?;
            check_range(&kk("derivative-filter-s"), g.derivative_filter_s, 0.0, 1.0)?;
            check_range(&kk("output-limit"), g.output_limit, 0.0, 1e7)?;
        }
        self.two_dof.validate(&k("two-dof"))?;
        self.stroke_hold.validate(&k("stroke-hold"))?;
        check_range(&k("feedforward-gain"), self.feedforward_gain, 0.0, 2.0)?;
        check_range(&k("curvature-filter-s"), self.curvature_filter_s, 0.0, 10.0)?;
        check_range(&k("min-speed-mps"), self.min_speed_mps, 0.1, 50.0)?;
        check_range(&k("min-curvature-1pm"), self.min_curvature_1pm, 0.0, 0.05)?;
        check_range(&k("soft-start-s"), self.soft_start_s, 0.0, 10.0)?;
        check_range(&k("preview-m"), self.preview_m, -50.0, 50.0)?;
        check_range(&k("flange-margin-m"), self.flange_margin_m, 0.0, 0.02)?;
        let e = |n: &str| format!("{prefix}.excitation.{n}");
        check_range(
            &e("wheelset"),
            self.excitation.wheelset as f64,
            0.0,
            WHEELSETS as f64,
        )?;
        check_range(&e("amplitude-m"), self.excitation.amplitude_m, 0.0, 0.01)?;
        check_range(&e("frequency-hz"), self.excitation.frequency_hz, 0.0, 200.0)?;
        check_range(&e("start-s"), self.excitation.start_s, 0.0, 1e6)?;
        Ok(())
    }
}

/// What the controller knows of the vehicle: design data, not simulator
/// state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleDesign {
    /// Half gauge a of Eq. (7).
    pub half_gauge_m: f64,
    /// Nominal wheel radius r0.
    pub wheel_radius_m: f64,
    /// Conicity λ of the active bogie's wheels.
    pub conicity: f64,
    /// Primary yaw stiffness per wheelset.
    pub primary_yaw_n_m_per_rad: f64,
    /// Semi-wheelbase l.
    pub semi_wheelbase_m: f64,
    /// Half the distance between the bogie centres.
    pub bogie_half_distance_m: f64,
    /// The lateral offset at which the flange touches the rail.
    pub flange_clearance_m: f64,
    /// The actuators' force limit (the node turns it into a torque
    /// capacity through the linkage at the stroke).
    pub actuator_force_limit_n: f64,
    /// The actuators' stroke limit either side of nominal, where the
    /// linkage meets its end stops.
    pub stroke_limit_m: f64,
    /// Each wheelset's offset response to its torque, scheduled on speed
    /// (the two-dof law's plant model).
    pub steering: SteeringModel,
}

impl VehicleDesign {
    /// How far wheelset `w` is ahead of the car body centre.
    pub fn wheelset_ahead_m(&self, w: usize) -> f64 {
        let bogie = if w < 2 { 1.0 } else { -1.0 };
        let axle = if w.is_multiple_of(2) { 1.0 } else { -1.0 };
        bogie * self.bogie_half_distance_m + axle * self.semi_wheelbase_m
    }
}

/// One tick's inputs: the measured offsets (already fused from A and B),
/// the gyros, the speed, which loops may push, and how much each actuator
/// can push.
#[derive(Debug, Clone, Copy)]
pub struct LawInputs {
    /// Measured lateral offset per wheelset.
    pub offset_m: [f64; WHEELSETS],
    /// Bogie yaw rates.
    pub yaw_rate_radps: [f64; BOGIES],
    /// Vehicle speed.
    pub speed_mps: f64,
    /// The car body centre's track position by the odometer (NaN: none).
    pub odometer_m: f64,
    /// Which wheelsets hold a permit.
    pub permitted: [bool; WHEELSETS],
    /// The yaw torque each actuator can give at its stroke (its force
    /// limit through the linkage), N m; infinite: not known.
    pub torque_capacity_n_m: [f64; WHEELSETS],
    /// Each actuator's reported stroke, m (NaN: not known).
    pub stroke_m: [f64; WHEELSETS],
    /// The wheelset's steering angle at that stroke, by the linkage, rad.
    pub steering_rad: [f64; WHEELSETS],
}

impl Default for LawInputs {
    fn default() -> Self {
        Self {
            offset_m: [0.0; WHEELSETS],
            yaw_rate_radps: [0.0; BOGIES],
            speed_mps: 0.0,
            odometer_m: f64::NAN,
            permitted: [false; WHEELSETS],
            torque_capacity_n_m: [f64::INFINITY; WHEELSETS],
            stroke_m: [f64::NAN; WHEELSETS],
            steering_rad: [f64::NAN; WHEELSETS],
        }
    }
}

impl LawInputs {
    /// The measurements a fraction `x` (0..1) of the way from `self` to
    /// `next`, linearly, with `next`'s permits.
    pub fn towards(&self, next: &LawInputs, x: f64) -> LawInputs {
        let lerp = |a: f64, b: f64| a + (b - a) * x;
        LawInputs {
            offset_m: std::array::from_fn(|w| lerp(self.offset_m[w], next.offset_m[w])),
            yaw_rate_radps: std::array::from_fn(|b| {
                lerp(self.yaw_rate_radps[b], next.yaw_rate_radps[b])
            }),
            speed_mps: lerp(self.speed_mps, next.speed_mps),
            odometer_m: lerp(self.odometer_m, next.odometer_m),
            permitted: next.permitted,
            torque_capacity_n_m: next.torque_capacity_n_m,
            stroke_m: next.stroke_m,
            steering_rad: next.steering_rad,
        }
    }
}

/// One tick's outputs.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LawOutputs {
    /// Yaw torque demand per wheelset.
    pub torque_n_m: [f64; WHEELSETS],
    /// Reference offset per wheelset.
    pub reference_m: [f64; WHEELSETS],
    /// The curvature per bogie (at its centre) the law worked with.
    pub curvature_1pm: [f64; BOGIES],
    /// Where it came from (`rt_core::msg::curvature_source`).
    pub curvature_source: u8,
    /// Which actuators the stroke hold is holding short of their end stop.
    pub stroke_held: [bool; WHEELSETS],
}

/// The four wheelset loops.
#[derive(Debug, Clone)]
pub struct SteeringLaw {
    p: ControllerParams,
    design: VehicleDesign,
    dt_s: f64,
    pids: [Pid; WHEELSETS],
    loops: [TwoDofLoop; WHEELSETS],
    holds: [StrokeHold; WHEELSETS],
    curvature: [CurvatureEstimator; BOGIES],
    on_for_s: [f64; WHEELSETS],
    map: crate::map::TrackMap,
    /// Samples taken since the law was built (its own time).
    samples: u64,
}

impl SteeringLaw {
    /// The law sampled every `dt_s`.
    pub fn new(p: ControllerParams, design: VehicleDesign, dt_s: f64) -> Self {
        let gains = match p.kind {
            ControllerKind::Paper => p.paper.clone(),
            ControllerKind::Feedforward | ControllerKind::TwoDof => p.feedforward.clone(),
        };
        Self {
            pids: std::array::from_fn(|_| Pid::new(gains.clone(), dt_s)),
            loops: Default::default(),
            holds: Default::default(),
            curvature: std::array::from_fn(|_| {
                CurvatureEstimator::new(p.curvature_filter_s, dt_s, p.min_speed_mps)
            }),
            on_for_s: [0.0; WHEELSETS],
            map: crate::map::TrackMap::default(),
            samples: 0,
            p,
            design,
            dt_s,
        }
    }

    /// The law with the line's track map (used when the curvature source
    /// is `track-map`).
    pub fn with_map(mut self, map: crate::map::TrackMap) -> Self {
        self.map = map;
        self
    }

    /// The curvature source in use this tick: the map needs a map and a
    /// valid odometer reading, else the gyro estimate stands in.
    fn map_in_use(&self, i: &LawInputs) -> bool {
        self.p.curvature_source != CurvatureSource::Gyro
            && !self.map.is_empty()
            && i.odometer_m.is_finite()
    }

    /// The design data the law was built with.
    pub fn design(&self) -> &VehicleDesign {
        &self.design
    }

    /// Which law runs.
    pub fn kind(&self) -> ControllerKind {
        self.p.kind
    }

    /// The sample period each [`SteeringLaw::update`] advances the law by.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// One tick.
    pub fn update(&mut self, i: &LawInputs) -> LawOutputs {
        let mut out = LawOutputs::default();
        let t_s = self.samples as f64 * self.dt_s;
        self.samples += 1;
        // The gyro estimates run always: they stand in when the map cannot.
        for b in 0..BOGIES {
            out.curvature_1pm[b] = self.curvature[b].update(i.yaw_rate_radps[b], i.speed_mps);
        }
        let d = &self.design;
        let map = self.map_in_use(i);
        out.curvature_source = match (map, self.p.curvature_source) {
            (false, _) => rt_core::msg::curvature_source::GYRO,
            (true, CurvatureSource::Fused) => rt_core::msg::curvature_source::FUSED,
            (true, _) => rt_core::msg::curvature_source::MAP,
        };
        if map {
            for b in 0..BOGIES {
                let ahead = if b == 0 { 1.0 } else { -1.0 } * d.bogie_half_distance_m;
                out.curvature_1pm[b] = self.map.curvature_at(i.odometer_m + ahead);
            }
        }
        let lead_m = match self.p.kind {
            ControllerKind::TwoDof => i.speed_mps.max(0.0) * self.p.two_dof.reference_lag_s(),
            _ => 0.0,
        };
        let reachable_m = (d.flange_clearance_m - self.p.flange_margin_m).max(0.0);
        let mut feedback_n_m = [0.0; WHEELSETS];
        let mut fades = [0.0; WHEELSETS];
        for w in 0..WHEELSETS {
            // The curvature under the wheelset (its published reference) and
            // the one ahead it steers to.
            let (kappa, kappa_ahead) = if map {
                let at = i.odometer_m + d.wheelset_ahead_m(w);
                (
                    self.map.curvature_at(at),
                    self.map.curvature_at(at + self.p.preview_m + lead_m),
                )
            } else {
                let k = out.curvature_1pm[bogie_of(w)];
                (k, k)
            };
            // Eq. (7), trimmed for the two-dof law, inside the flangeway.
            let trim = match self.p.kind {
                ControllerKind::TwoDof => 1.0 + self.p.two_dof.reference_trim[w],
                _ => 1.0,
            };
            let offset_for = |k: f64| {
                (trim * pure_rolling_offset_m(d.half_gauge_m, d.wheel_radius_m, d.conicity, k))
                    .clamp(-reachable_m, reachable_m)
            };
            let excitation = self.p.excitation.at(w, t_s);
            out.reference_m[w] = offset_for(kappa) + excitation;
            let curving_reference = offset_for(kappa_ahead);
            let reference = curving_reference + excitation;
            let in_curve = kappa_ahead.abs() >= self.p.min_curvature_1pm;
            let model = d.steering.at(w, i.speed_mps);
            let usable = self.p.kind != ControllerKind::TwoDof || model.is_valid();
            if !(i.permitted[w] && in_curve && i.offset_m[w].is_finite() && usable) {
                // Off: forget the past so the next start is bumpless.
                self.pids[w].reset(0.0);
                self.loops[w].reset();
                self.holds[w].reset();
                self.on_for_s[w] = 0.0;
                continue;
            }
            // Front wheelsets (0, 2) are held radial by a clockwise torque in
            // a right-hand curve, rear ones by a counter-clockwise one.
            let sign = if w % 2 == 0 { -1.0 } else { 1.0 };
            let radial =
                sign * self.p.feedforward_gain * d.primary_yaw_n_m_per_rad * d.semi_wheelbase_m;
            let u = match self.p.kind {
                ControllerKind::TwoDof => {
                    let o = self.loops[w].update(
                        &self.p.two_dof,
                        &model,
                        self.dt_s,
                        curving_reference,
                        excitation,
                        i.offset_m[w],
                        radial * kappa_ahead,
                    );
                    feedback_n_m[w] = o.feedback_n_m;
                    // Where Eq. (7) lies past the flangeway (the reference
                    // at its clamp), a wheelset on that side's flange is
                    // where the curve puts it: the flange, orders of magnitude
                    // stiffer than any creep, holds its offset, and so
                    // does the integral. Wound on towards taking the
                    // wheelset off, which the torques cannot do there, it
                    // would drive the bogie's other wheelset onto its
                    // flange as well, through the decoupler. Where the
                    // reference lies inside, the loop takes a wheelset off
                    // its flange (after a re-arm, or a swing of the rails).
                    let y = i.offset_m[w];
                    if self.p.two_dof.flange_hold
                        && curving_reference.abs() >= reachable_m
                        && y.abs() >= d.flange_clearance_m
                        && y * curving_reference > 0.0
                    {
                        self.loops[w].take_back_integration();
                    }
                    o.feedforward_n_m
                }
                kind => {
                    let ff = match kind {
                        ControllerKind::Feedforward => radial * kappa_ahead,
                        _ => 0.0,
                    };
                    let error = reference - i.offset_m[w];
                    let d_input = if self.pids[w].gains().derivative_on_measurement {
                        -i.offset_m[w]
                    } else {
                        error
                    };
                    self.pids[w].update_with(error, d_input, ff)
                }
            };
            let fade = if self.p.soft_start_s > 0.0 {
                (self.on_for_s[w] / self.p.soft_start_s).min(1.0)
            } else {
                1.0
            };
            self.on_for_s[w] += self.dt_s;
            out.torque_n_m[w] = u;
            fades[w] = fade;
        }
        // The two-dof law's feedback torques through the bogies' decoupler
        // (a wheelset off contributes nothing to its neighbour), then the
        // limits: the output limit, the actuator's capacity at its stroke
        // and the stroke hold's ceiling; then the fade-in.
        for (w, fade) in fades.into_iter().enumerate() {
            if self.p.kind == ControllerKind::TwoDof && fade > 0.0 {
                let limit = self
                    .p
                    .two_dof
                    .output_limit
                    .min(i.torque_capacity_n_m[w].abs());
                let u = out.torque_n_m[w] + d.steering.mix(w, &feedback_n_m);
                let now = StrokeNow {
                    stroke_m: i.stroke_m[w],
                    steering_rad: i.steering_rad[w],
                    limit_m: d.stroke_limit_m,
                    yaw_stiffness_n_m_per_rad: d.primary_yaw_n_m_per_rad,
                };
                let (lo, hi) = self.holds[w].bounds(
                    &self.p.stroke_hold,
                    &now,
                    u.clamp(-limit, limit),
                    self.dt_s,
                );
                // max/min, not clamp (which panics on a NaN bound); a NaN
                // demand stays NaN (no actuator takes it) instead of
                // becoming a bound.
                let (lo, hi) = (lo.max(-limit).min(limit), hi.max(-limit).min(limit));
                let bounded = if u.is_nan() { u } else { u.max(lo).min(hi) };
                if bounded != u {
                    // The actuator is at a limit: a loop whose integral
                    // pushes it further in (through the decoupler) gives
                    // this sample's step back.
                    let first = w - w % 2;
                    for j in first..first + 2 {
                        let push = d.steering.decoupler[w % 2][j % 2]
                            * self.loops[j].last_integration_m_s();
                        if push * (u - bounded) > 0.0 {
                            self.loops[j].take_back_integration();
                        }
                    }
                }
                out.torque_n_m[w] = bounded;
                out.stroke_held[w] = self.holds[w].armed();
            }
            out.torque_n_m[w] *= fade;
        }
        out
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The baseline vehicle's design data (shared by the node's tests).
    pub(crate) fn design() -> VehicleDesign {
        VehicleDesign {
            half_gauge_m: 0.7175,
            wheel_radius_m: 0.43,
            conicity: 0.2,
            primary_yaw_n_m_per_rad: 13.2e6,
            semi_wheelbase_m: 1.05,
            bogie_half_distance_m: 6.9,
            flange_clearance_m: 7.5e-3,
            actuator_force_limit_n: 20e3,
            stroke_limit_m: 0.030,
            steering: crate::model::SteeringModel::uniform(model_point(), model_point()),
        }
    }

    /// A plausible plant model: the baseline's figures at 75 km/h.
    pub(crate) fn model_point() -> crate::model::ModelPoint {
        crate::model::ModelPoint {
            dc_gain_m_per_n_m: 9.4e-8,
            natural_rad_s: 13.6,
            damping: 0.3,
            zero_rad_s: 100.0,
        }
    }

    fn curving(permitted: bool) -> LawInputs {
        let v = 20.8;
        LawInputs {
            offset_m: [0.0; 4],
            yaw_rate_radps: [-v / 300.0; 2],
            speed_mps: v,
            odometer_m: f64::NAN,
            permitted: [permitted; 4],
            ..LawInputs::default()
        }
    }

    /// Regression: a partial `[controller.paper]` table must not change
    /// the keys it leaves out (serde fills them from `PidGains::default`).
    #[test]
    fn the_paper_defaults_are_the_gains_defaults() {
        assert_eq!(ControllerParams::default().paper, PidGains::default());
    }

    #[test]
    fn without_permit_or_on_straight_track_the_law_asks_for_nothing() {
        let mut law = SteeringLaw::new(ControllerParams::default(), design(), 1e-3);
        for _ in 0..2000 {
            let o = law.update(&curving(false));
            assert_eq!(o.torque_n_m, [0.0; 4]);
        }
        // On straight track (once the curvature estimate has decayed below
        // the threshold) the loop is off even with a permit.
        let mut straight = curving(true);
        straight.yaw_rate_radps = [0.0; 2];
        straight.offset_m = [0.002; 4];
        let mut o = law.update(&straight);
        for _ in 0..3000 {
            o = law.update(&straight);
        }
        assert_eq!(o.torque_n_m, [0.0; 4]);
        assert!(o.reference_m[0].abs() < 1e-6);
    }

    /// In an R 200 m curve Eq. (7) asks for 7.7 mm at conicity 0.2, past
    /// the 7.5 mm flangeway clearance: the reference (Eq. 7 trimmed) stops
    /// 1 mm inside it, on both sides, and the radial torque is still the
    /// curve's.
    #[test]
    fn the_reference_stays_inside_the_flangeway_clearance() {
        let p = ControllerParams {
            curvature_source: CurvatureSource::Gyro,
            ..ControllerParams::default()
        };
        let eq7 = pure_rolling_offset_m(0.7175, 0.43, 0.2, 1.0 / 200.0);
        let want: [f64; 4] =
            std::array::from_fn(|w| ((1.0 + p.two_dof.reference_trim[w]) * eq7).min(6.5e-3));
        // The default trims wheelset 3 back inside the cap: both cases.
        assert!(want[2] < 6.5e-3 && want[0] == 6.5e-3, "{want:?}");
        for sign in [1.0, -1.0] {
            let mut law = SteeringLaw::new(p.clone(), design(), 1e-3);
            let mut i = curving(false);
            i.yaw_rate_radps = [-sign * i.speed_mps / 200.0; 2];
            i.offset_m = want.map(|r| sign * r);
            // The curvature estimate settles, loop off; then on.
            for _ in 0..3000 {
                law.update(&i);
            }
            i.permitted = [true; 4];
            let mut o = law.update(&i);
            for _ in 0..1000 {
                o = law.update(&i);
            }
            for (got, want) in o.reference_m.iter().zip(want) {
                assert!((got - sign * want).abs() < 1e-9, "{o:?}");
            }
            // On its (capped) reference, the feed-forward is the radial
            // torque of the R 200 m curve.
            let radial = 13.2e6 * 1.05 / 200.0;
            for w in 0..4 {
                let want = if w % 2 == 0 { -sign } else { sign } * radial;
                assert!((o.torque_n_m[w] - want).abs() < 1e-3 * radial, "{o:?}");
            }
        }
    }

    /// The two-dof law never asks an actuator for more than it can give at
    /// its stroke, and its integrals do not wind up against that limit:
    /// held 2 mm short of the reference with 60 kN m of capacity, the
    /// trailing wheelsets' demand (the radial 46 kN m plus the feedback)
    /// sits at the limit; once the error reverses it leaves the limit
    /// within 0.3 s (it takes 2 ms; with the integral stopped only at the
    /// law's own 80 kN m it took 0.78 s).
    #[test]
    fn the_two_dof_integrals_stop_at_the_actuators_capacity() {
        let p = ControllerParams {
            curvature_source: CurvatureSource::Gyro,
            ..ControllerParams::default()
        };
        let mut law = SteeringLaw::new(p, design(), 1e-3);
        let r = pure_rolling_offset_m(0.7175, 0.43, 0.2, 1.0 / 300.0);
        let mut i = curving(false);
        i.torque_capacity_n_m = [60e3; 4];
        i.offset_m = [r - 2e-3; 4];
        for _ in 0..3000 {
            law.update(&i);
        }
        i.permitted = [true; 4];
        let mut at_limit = false;
        for _ in 0..3000 {
            let o = law.update(&i);
            for t in o.torque_n_m {
                assert!(t.abs() <= 60e3, "{o:?}");
            }
            at_limit = o.torque_n_m[1] == 60e3;
        }
        assert!(
            at_limit,
            "the trailing wheelset's demand reaches the capacity"
        );
        i.offset_m = [r + 1e-3; 4];
        let off = (0..300).position(|_| law.update(&i).torque_n_m[1] < 60e3);
        assert!(
            off.is_some(),
            "still at the limit 0.3 s after the error reversed"
        );
    }

    /// At conicity 0.1 in a R 300 m curve Eq. (7) asks for 10.3 mm, past the
    /// 7.5 mm flangeway: a wheelset on its flange (8 mm out) is where the
    /// curve puts it, and no torque takes it off. Its loop's integral
    /// holds, and after the takeover the demand is the radial torque
    /// alone. 1 mm further in, inside the clearance, the error to the same
    /// reference winds the integral inward, and so it does on the flange
    /// with `flange-hold = false`, where the reference lies inside the
    /// flangeway (conicity 0.2: 5.14 mm), whence the loop takes the
    /// wheelset off its flange, and on the other side's flange.
    #[test]
    fn on_its_flange_past_eq_7_a_wheelsets_integral_holds() {
        let held = ControllerParams {
            curvature_source: CurvatureSource::Gyro,
            ..ControllerParams::default()
        };
        let after_3_s = |p: &ControllerParams, conicity: f64, offset_m: f64| {
            let d = VehicleDesign {
                conicity,
                ..design()
            };
            let mut law = SteeringLaw::new(p.clone(), d, 1e-3);
            // The curvature estimate settles before the loops start.
            let mut i = curving(false);
            i.torque_capacity_n_m = [1e6; 4];
            i.offset_m = [offset_m; 4];
            for _ in 0..1000 {
                law.update(&i);
            }
            i.permitted = [true; 4];
            (0..3000).fold([0.0; 4], |_, _| law.update(&i).torque_n_m)
        };
        let radial = 13.2e6 * 1.05 / 300.0;
        let beyond_radial = |t: [f64; 4]| {
            t.iter()
                .enumerate()
                .map(|(w, t)| t - if w % 2 == 0 { -radial } else { radial })
                .collect::<Vec<_>>()
        };
        // Within one sample's integral of the error (up to 1.5 mm: about
        // 45 N m), which each sample adds and takes back.
        let on_flange = beyond_radial(after_3_s(&held, 0.1, 8e-3));
        assert!(on_flange.iter().all(|d| d.abs() < 200.0), "{on_flange:?}");
        let inside = beyond_radial(after_3_s(&held, 0.1, 7e-3));
        assert!(inside.iter().all(|&d| d < -5e3), "{inside:?}");
        let reachable = beyond_radial(after_3_s(&held, 0.2, 8e-3));
        assert!(reachable.iter().all(|&d| d < -5e3), "{reachable:?}");
        // On the other side's flange the loop brings it over.
        let far_side = beyond_radial(after_3_s(&held, 0.1, -8e-3));
        assert!(far_side.iter().all(|&d| d > 5e3), "{far_side:?}");
        let mut unheld = held.clone();
        unheld.two_dof.flange_hold = false;
        let wound = beyond_radial(after_3_s(&unheld, 0.1, 8e-3));
        assert!(wound.iter().all(|&d| d < -5e3), "{wound:?}");
    }

    /// An actuator reported at its holding point (27 mm, 3 mm inside the
    /// limit) while the loop still asks for more: the law holds the
    /// outward torque where it was when the hold armed (no further),
    /// says so in its outputs, takes back the loop's integral steps, and
    /// lets go when the stroke comes back in. The other three, with the
    /// same demand and their strokes at 10 mm, are not held.
    #[test]
    fn an_actuator_at_its_holding_point_is_not_pushed_further() {
        let p = ControllerParams {
            curvature_source: CurvatureSource::Gyro,
            ..ControllerParams::default()
        };
        let mut law = SteeringLaw::new(p, design(), 1e-3);
        let mut i = curving(true);
        // 2 mm short of the reference: the loops integrate outward.
        let r = pure_rolling_offset_m(0.7175, 0.43, 0.2, 1.0 / 300.0);
        i.offset_m = [r - 2e-3; 4];
        // The baseline linkage: steering about -0.2 rad per m of stroke.
        let at = |s: f64| (s, -0.2 * s);
        for w in 0..4 {
            let out = if w % 2 == 0 { 1.0 } else { -1.0 };
            (i.stroke_m[w], i.steering_rad[w]) = at(-out * 0.010);
        }
        for _ in 0..500 {
            law.update(&i);
        }
        // Wheelset 1 (outward: positive torque) reaches its holding point.
        (i.stroke_m[0], i.steering_rad[0]) = at(-0.027);
        let first = law.update(&i);
        assert_eq!(first.stroke_held, [true, false, false, false]);
        let mut o = first;
        for _ in 0..500 {
            o = law.update(&i);
        }
        assert!(
            o.torque_n_m[0] <= first.torque_n_m[0] + 1e-9,
            "{first:?} {o:?}"
        );
        assert!(o.stroke_held[0]);
        // The free ones kept integrating outward.
        assert!(o.torque_n_m[2] > o.torque_n_m[0] + 1e3, "{o:?}");
        // Back at 15 mm, the ceiling rises with the stroke error until it
        // clears the demand, and the hold lets go.
        (i.stroke_m[0], i.steering_rad[0]) = at(-0.015);
        let released = (0..50).position(|_| !law.update(&i).stroke_held[0]);
        assert!(released.is_some(), "still held 50 ms after coming back in");
    }

    /// Both laws with a curving feed-forward: on the reference in a steady
    /// curve they ask for the radial-steering torque, faded in.
    #[test]
    fn feedforward_is_the_radial_steering_torque_and_fades_in() {
        for kind in [ControllerKind::Feedforward, ControllerKind::TwoDof] {
            radial_steering_torque_of(kind);
        }
    }

    fn radial_steering_torque_of(kind: ControllerKind) {
        let p = ControllerParams {
            kind,
            curvature_source: CurvatureSource::Gyro,
            ..ControllerParams::default()
        };
        // The two-dof law's reference is Eq. (7) trimmed, the others' Eq. (7).
        let eq7 = pure_rolling_offset_m(0.7175, 0.43, 0.2, 1.0 / 300.0);
        let r: [f64; 4] = std::array::from_fn(|w| match kind {
            ControllerKind::TwoDof => (1.0 + p.two_dof.reference_trim[w]) * eq7,
            _ => eq7,
        });
        let mut law = SteeringLaw::new(p, design(), 1e-3);
        // Let the curvature estimate settle, loop off.
        for _ in 0..3000 {
            law.update(&curving(false));
        }
        // With the offset exactly at the reference, only the feed-forward
        // acts; it fades in over 0.2 s.
        let mut i = curving(true);
        i.offset_m = r;
        let first = law.update(&i);
        assert_eq!(first.torque_n_m, [0.0; 4]);
        let mut o = first;
        for _ in 0..250 {
            o = law.update(&i);
        }
        let ff = 13.2e6 * 1.05 / 300.0;
        assert!(
            (o.torque_n_m[0] + ff).abs() < 0.01 * ff,
            "{kind:?}: {:?}",
            o.torque_n_m
        );
        assert!((o.torque_n_m[1] - ff).abs() < 0.01 * ff, "{kind:?}");
        for (w, (got, want)) in o.reference_m.iter().zip(r).enumerate() {
            assert!((got - want).abs() < 1e-9, "{kind:?} ws{}", w + 1);
        }
    }

    /// The two-dof law's `reference-trim` moves each wheelset's reference
    /// by its fraction of Eq. (7), on either hand of curve; with no trim it
    /// is Eq. (7) itself; a trim out of range is refused by name.
    #[test]
    fn the_two_dof_reference_is_eq_7_trimmed_per_wheelset() {
        // Wheelset 3 untrimmed: the others' references against its own
        // (the same curvature estimate) are exact whatever the filter.
        let trim = [0.1, -0.2, 0.0, 0.2];
        let with = |trim: [f64; 4]| {
            let mut p = ControllerParams {
                curvature_source: CurvatureSource::Gyro,
                ..ControllerParams::default()
            };
            p.two_dof.reference_trim = trim;
            p
        };
        for sign in [1.0, -1.0] {
            let eq7 = pure_rolling_offset_m(0.7175, 0.43, 0.2, sign / 300.0);
            for t in [trim, [0.0; 4]] {
                let mut law = SteeringLaw::new(with(t), design(), 1e-3);
                let mut i = curving(true);
                i.yaw_rate_radps = [-sign * i.speed_mps / 300.0; 2];
                let mut o = law.update(&i);
                for _ in 0..3000 {
                    o = law.update(&i);
                }
                assert!((o.reference_m[2] - eq7).abs() < 1e-8, "{o:?}");
                for w in 0..4 {
                    let want = (1.0 + t[w]) * o.reference_m[2];
                    assert!(
                        (o.reference_m[w] - want).abs() < 1e-15,
                        "{t:?} ws{} {o:?}",
                        w + 1
                    );
                }
            }
        }
        let mut p = with(trim);
        p.two_dof.reference_trim[2] = 0.6;
        let e = p.two_dof.validate("controller.two-dof").unwrap_err();
        assert_eq!(e.key, "controller.two-dof.reference-trim (wheelset 3)");
    }

    #[test]
    fn the_paper_law_has_no_feedforward_and_pushes_towards_the_reference() {
        let p = ControllerParams {
            kind: ControllerKind::Paper,
            soft_start_s: 0.0,
            ..ControllerParams::default()
        };
        let mut law = SteeringLaw::new(p, design(), 1e-3);
        for _ in 0..3000 {
            law.update(&curving(false));
        }
        let o = law.update(&curving(true));
        // Offset 0 below a reference of +5.1 mm: a positive torque, P e.
        let r = o.reference_m[0];
        assert!(
            (o.torque_n_m[0] - (1e7 * r + 2e6 * r * 1e-3)).abs() < 1.0,
            "{:?}",
            o.torque_n_m
        );
    }

    /// With the track map, each wheelset's reference is Eq. 7 of the map's
    /// curvature at that wheelset's position by the odometer, and the law
    /// steers to the curvature `preview-m` ahead; without a valid odometer
    /// reading the gyro estimate stands in.
    #[test]
    fn the_track_map_gives_each_wheelset_the_curvature_under_it() {
        use crate::map::{MapPiece, TrackMap};
        let k = 1.0 / 300.0;
        // A transition from 100 m to 200 m, then the curve.
        let map = TrackMap::new(vec![
            MapPiece {
                start_m: 0.0,
                length_m: 100.0,
                curvature_start_1pm: 0.0,
                curvature_end_1pm: 0.0,
            },
            MapPiece {
                start_m: 100.0,
                length_m: 100.0,
                curvature_start_1pm: 0.0,
                curvature_end_1pm: k,
            },
        ]);
        let p = |preview_m: f64| ControllerParams {
            kind: ControllerKind::Feedforward,
            curvature_source: CurvatureSource::TrackMap,
            preview_m,
            soft_start_s: 0.0,
            ..ControllerParams::default()
        };
        let mut law = SteeringLaw::new(p(2.0), design(), 1e-3).with_map(map.clone());
        let mut i = curving(true);
        i.yaw_rate_radps = [0.0; 2];
        i.odometer_m = 150.0;
        let mut no_preview = SteeringLaw::new(p(0.0), design(), 1e-3).with_map(map);
        let o0 = no_preview.update(&i);
        let o = law.update(&i);
        // Steering to the curvature 2 m ahead (the offset at 0, the first
        // sample: P e + I e dt plus the radial torque), with the same
        // published reference.
        for (law_o, ahead) in [(&o, 2.0), (&o0, 0.0)] {
            let kw = k * (150.0 + design().wheelset_ahead_m(0) + ahead - 100.0) / 100.0;
            let e = pure_rolling_offset_m(0.7175, 0.43, 0.2, kw);
            let want = 1e7 * e + 2e6 * e * 1e-3 - 13.2e6 * 1.05 * kw;
            assert!(
                (law_o.torque_n_m[0] - want).abs() < 1e-6 * want.abs(),
                "{law_o:?} {want}"
            );
        }
        assert_eq!(o.reference_m, o0.reference_m);
        for w in 0..4 {
            let s = 150.0 + design().wheelset_ahead_m(w);
            let want = pure_rolling_offset_m(0.7175, 0.43, 0.2, k * (s - 100.0) / 100.0);
            assert!((o.reference_m[w] - want).abs() < 1e-12, "ws{}", w + 1);
        }
        assert!(o.reference_m[0] > o.reference_m[3]);
        // No odometer: the (zero) gyro estimate, so no reference.
        i.odometer_m = f64::NAN;
        let o = law.update(&i);
        assert!(o.reference_m.iter().all(|r| r.abs() < 1e-6), "{o:?}");
    }
}
