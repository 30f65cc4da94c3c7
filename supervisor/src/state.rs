//! The supervisor's state machine and its checks.

use crate::fault::{source, Fault, FaultCode};
use rt_core::msg::{
    bogie_of, validity, ActuatorState, ControlCommand, Header, Mode, Permit, SensorFrame, BOGIES,
    WHEELSETS,
};
use rt_core::param::{check_range, ParamError};
use rt_core::NodeKind;
use serde::{Deserialize, Serialize};

/// Thresholds and intervals of the checks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct SupervisorParams {
    /// Healthy data needed before the permit is granted.
    pub arming_interval_ms: f64,
    /// Age of the newest sensor frame beyond which the data is stale. Ages
    /// count in the supervisor's own steps, so a stall of the whole machine
    /// (which stops the supervisor too) is not mistaken for silence. The
    /// default, 15 ms, is the most the 20 ms detection budget leaves.
    pub frame_timeout_ms: f64,
    /// The same for the controller's commands, once the first has arrived.
    pub command_timeout_ms: f64,
    /// The same for the actuators' states, once the first has arrived.
    pub actuator_timeout_ms: f64,
    /// A measured offset beyond this is implausible: the flange stops the
    /// wheelset at the flangeway clearance (7.5 mm) plus what the flange
    /// contact yields under load (about 1.6 mm at 48 kN and 30 MN/m), so
    /// 10.5 mm cannot be real. Real flange contact is not a fault.
    pub offset_limit_m: f64,
    /// Channels A and B of one wheelset may differ by this much.
    pub channel_disagreement_m: f64,
    /// For this many consecutive frames before it is a fault (noise may
    /// exceed the threshold for a single frame).
    pub channel_disagreement_frames: u32,
    /// An actuator whose stroke magnitude reaches this is at its end stop
    /// (the linkage's 30 mm limit less half a millimetre).
    pub end_stop_stroke_m: f64,
    /// At the end stop for this long while permitted is a fault.
    pub end_stop_ms: f64,
    /// A force demand of this magnitude or more counts as the controller at
    /// its output limit (the paper's and the feed-forward law's 80 kN m
    /// through k·La = 5 m is 16 kN; steady curving outside R 150 m needs
    /// about 13 kN at most). A demand the command says holds its stroke
    /// short of the end stop does not count, with the stroke at least
    /// `held-stroke-min-m` out.
    pub saturated_force_n: f64,
    /// At the limit for this long is a fault.
    pub saturated_ms: f64,
    /// No wheelset moves laterally faster than this (hunting into the
    /// flange stays well below): a faster change between two samples is a
    /// sensor fault, visible in one sample.
    pub max_offset_rate_mps: f64,
    /// A channel whose value does not change by more than
    /// `stuck-floor` between samples for this long is stuck (a live laser
    /// or gyro always shows its noise); 0 switches the check off (for
    /// noiseless simulated sensors).
    pub stuck_ms: f64,
    /// The change that counts as no change (offsets in m, gyros in rad/s).
    pub stuck_floor: f64,
    /// The two bogies' gyros, their difference low-passed by
    /// `gyro-disagreement-filter-s`, may differ by this much. In a
    /// transition they differ by V Δκ, about 0.011 rad/s on the baseline;
    /// on irregular track each bogie also turns with the rails' own
    /// curvature under it, and at 75 km/h on ERRI B176 high-level track
    /// the raw difference reaches 0.080 rad/s (0.076 held for 20 ms) and
    /// the filtered one 0.044 rad/s in ten healthy minutes...
    pub gyro_disagreement_radps: f64,
    /// The low-pass on the gyros' difference (0: none).
    pub gyro_disagreement_filter_s: f64,
    /// ...for this long before it is a fault.
    pub gyro_disagreement_ms: f64,
    /// A yaw rate above speed / this radius is implausible in one sample.
    pub min_radius_m: f64,
    /// With the controller on the `fused` curvature source, its map
    /// curvature at a bogie may differ from that bogie's yaw rate over
    /// speed, both through a first-order low-pass over
    /// `curvature-disagreement-filter-m` of track, by this much (1/m; 5e-4
    /// is the curvature of R 2 km, 0.8 mm of Eq. 7 at conicity 0.2). The
    /// map holds the design curvature and the gyro sees the actual rails':
    /// on ERRI B176 high-level track at 75 km/h the healthy difference
    /// reaches 1.3e-3 through a 2 m filter, 5.7e-4 through 6 m and 3.6e-4
    /// through 10 m in ten minutes (the smooth baseline stays below
    /// 1.3e-4)...
    pub curvature_disagreement_1pm: f64,
    /// The length of track the low-pass averages over (its time constant
    /// is this over the speed): the rails' irregular curvature is a
    /// function of position, so a filter in distance keeps its residue
    /// the same at every speed.
    pub curvature_disagreement_filter_m: f64,
    /// ...for this long before it is a fault (the whole car: the map or
    /// the odometer is wrong for both bogies).
    pub curvature_disagreement_ms: f64,
    /// Below this speed the yaw rate says too little of the curvature
    /// (gyro noise over speed), and the check rests.
    pub curvature_check_min_speed_mps: f64,
    /// The check runs from this long after arming, and again this long
    /// after a fault withdrew a bogie while the other steers on: a bogie's
    /// torques starting or stopping yaw its frame for a few hundred
    /// milliseconds, and its gyro then says nothing of the map. (Before,
    /// the check rested from the first bogie's fault on, and a map offset
    /// later went unseen by it while the other bogie steered by the wrong
    /// map.)
    pub curvature_check_after_ms: f64,
    /// An enabled actuator's force may differ from its command by this
    /// much (lag and rate limit take a few milliseconds to close a step)...
    pub follow_error_n: f64,
    /// ...for this long before it is a fault.
    pub follow_ms: f64,
    /// A force this far from its command is a fault much sooner (a drive
    /// running away climbs 2 kN per millisecond at its rate limit, and
    /// reaches its end stop 13 to 22 ms after it starts): in ten healthy
    /// minutes of alternating curves on ERRI B176 high-level track the
    /// error held for 3 ms stayed below 840 N (2.3 kN at most for one
    /// sample, 310 N held for 5 ms)...
    pub follow_fast_error_n: f64,
    /// ...for this long.
    pub follow_fast_ms: f64,
    /// With the command monitor and its model of the drives (the simulated
    /// ones; not behind an I/O link), compare each actuator's force with
    /// the model's.
    pub follow_model: bool,
    /// An enabled actuator's force may differ by
    /// this much from what its drive's model (the force servo's lag and
    /// rate limit, stepped on the commands the drive applied) says it
    /// should be: in simulation the two agree to the bit, behind a real
    /// drive by its model's error. A drive running away leaves the model
    /// at its rate limit, 2 kN per millisecond...
    pub follow_model_error_n: f64,
    /// ...for this long (0: in one sample; the model is exact for the
    /// simulated drives, so one sample that far off is conclusive).
    pub follow_model_ms: f64,
    /// A command that changes by more than this from one sample to the
    /// next is not a healthy law's: the law starts and stops softly, and
    /// on ERRI B176 high-level track at 75 km/h its largest step in ten
    /// minutes was 3.8 kN. An output inverted in a curve steps by twice
    /// the curving force (17 to 25 kN on the baseline). Checked on the
    /// actuators the supervisor permits.
    pub command_step_n: f64,
    /// A command whose part above `oscillation-corner-hz` (first-order
    /// high-pass), rectified and low-passed through
    /// `oscillation-filter-s`, exceeds this, and has changed sign within a
    /// period of the corner (a step does not), swings: on ERRI B176
    /// high-level track that level reached 1.25 kN in ten healthy minutes;
    /// a limit cycle through the 20 kN limit brings it to about 12 kN. With
    /// the command monitor on, it sees a corrupted output first; this
    /// check is the one that needs no second computation.
    pub oscillation_force_n: f64,
    /// See `oscillation-force-n`.
    pub oscillation_corner_hz: f64,
    /// See `oscillation-force-n`.
    pub oscillation_filter_s: f64,
    /// The swing must last this long.
    pub oscillation_ms: f64,
    /// Compare every command with a second computation of it, from the
    /// inputs it names (the command monitor, run in the supervisor's
    /// process by the stack): a corrupted output (inverted, oscillating,
    /// stuck) is seen in its first commands, under load or not.
    pub command_monitor: bool,
    /// A permitted command may differ from the monitor's by this much (the
    /// two compute the same from the same inputs: they agree to the bit,
    /// in either runtime)...
    pub command_monitor_error_n: f64,
    /// ...for this long before it is a fault (0: in one command).
    pub command_monitor_ms: f64,
    /// A free mechanism yields to its actuator: the wheelset turns, and
    /// its stroke moves, with every change of force (about 1 mm per kN
    /// quasi-statically, through its creep and primary yaw stiffness of
    /// about 2e7 N m/rad and the 5 m lever), while a locked one moves
    /// about 0.03 mm per kN. An enabled actuator whose force has changed by
    /// `jam-force-change-n` (following its command) while its stroke stayed
    /// within `jam-stroke-change-m` (or within the same compliance, as the
    /// force grows further), for `jam-ms`, is jammed. On the
    /// smooth baseline, healthy runs come to at most 170 N within 0.03 mm
    /// (where the rear stroke turns in the entry transition, and a falling
    /// force and the rising curvature cancel for a moment); jams in an
    /// entry transition are seen after 5 to 8 m of it at 20 to 90 km/h
    /// (334 and 377 ms at 75 km/h, 0.66 and 1.1 s at 20 km/h: the force
    /// builds as the curvature does, per metre; with `jam-ms` 200). A
    /// mechanism softer than about 3e8 N m/rad
    /// when locked moves more than 0.03 mm by 400 N. A jam that nothing asks
    /// to move (steady curving, straight track) cannot be seen.
    pub jam_force_change_n: f64,
    /// See `jam-force-change-n`.
    pub jam_stroke_change_m: f64,
    /// The force must stay that far off for this long (the wheelset takes
    /// a few milliseconds to turn, and a lost force is the follow check's).
    /// On irregular track the rails push each wheelset too, and a healthy
    /// stroke can stand while its force changes, balancing them: on ERRI
    /// B176 track at 75 km/h, 400 N held for 20 ms came in 10 minutes on
    /// the low level, for 60 ms in 10 minutes and for 188 ms once in an
    /// hour on the high level (a lateral kink of the rails moving wheelset
    /// 1 by 1.7 mm in 0.2 s while its force fell 1.4 kN at a standing
    /// stroke); with the offset's share discounted
    /// (`jam-offset-force-n-per-m`) for 135 to 145 ms at most. 200 ms never
    /// came in that hour.
    pub jam_ms: f64,
    /// A free stroke can also stand while its force changes, when the
    /// wheelset moves slowly: the creep's yaw moment changes with the
    /// lateral offset, and the force that holds the stroke changes with it,
    /// by this much per metre of offset. Measured on the baseline where a
    /// stroke stood: -0.86 kN per mm at 40 km/h as wheelset 1 came to a
    /// reference a map offset had moved (which the check without this took
    /// for a jam), -0.82 kN per mm in the ERRI-high kink of `jam-ms`; the
    /// linear creep's 2 f11 b0 λ / r0 through the 5 m lever would be -1.2.
    /// The part of a force change that the offset's change explains does
    /// not start the jam count; once started, the count runs on the whole
    /// change. A change of the other sign explains nothing: under a jam
    /// the law pushes harder as the wheelset leaves its reference, which
    /// is an offset change of the other sign. So the check never fires
    /// where it did not before, and a jam is seen later only where the
    /// wheelset drifts the way a free one would (a jam of actuator 4 in the
    /// entry transition at 75 km/h: 377 ms instead of 336). 0 counts the
    /// whole change.
    pub jam_offset_force_n_per_m: f64,
    /// That balance holds for slow motion only, so the offset is
    /// low-passed with this time constant for it (0: unfiltered)...
    pub jam_offset_filter_s: f64,
    /// ...and explains nothing while the measured offset is further than
    /// this from its low-pass. The convergence at 40 km/h lags its low-pass
    /// by up to 0.65 mm. Irregular rails swing a wheelset, jammed or not,
    /// by millimetres at 1 to 7 Hz, and without this bound a swing that
    /// happened to explain the law's force change could hide a jam: a
    /// stroke standing while its force fell 1.5 kN in 500 ms, with the
    /// offset swinging 2.5 mm at 3 Hz, went unseen at one of eight phases.
    /// With it, every phase of a 1 or 2.5 mm swing is seen, at most 258 ms
    /// after the whole change would be.
    pub jam_offset_swing_m: f64,
    /// A command that says it holds an actuator short of its end stop
    /// (`stroke_held`) pauses that actuator's jam and saturation checks, but only while the
    /// reported stroke is at least this far out: a hold is believed only
    /// near the end stops, where the law's stroke hold works (27 mm ± its
    /// 2 mm arming band on the baseline). A rod that locks during a hold
    /// is where the law wants it, and is seen once the hold lets go.
    pub held_stroke_min_m: f64,
    /// Auto re-arm: a latched supervisor resets itself after this long
    /// without any fault check failing (and then arms after the healthy
    /// interval). 0, the default, is off: only `railsteer reset` re-arms.
    pub auto_rearm_s: f64,
    /// More frames than this lost at once is a fault (frames the
    /// supervisor received late, after a stall of its own, are not lost:
    /// it checks every one).
    pub max_sequence_gap: u64,
}

impl Default for SupervisorParams {
    fn default() -> Self {
        Self {
            arming_interval_ms: 500.0,
            frame_timeout_ms: 15.0,
            command_timeout_ms: 15.0,
            actuator_timeout_ms: 15.0,
            offset_limit_m: 0.0105,
            channel_disagreement_m: 1.0e-3,
            channel_disagreement_frames: 3,
            end_stop_stroke_m: 0.0295,
            end_stop_ms: 100.0,
            saturated_force_n: 15.5e3,
            saturated_ms: 500.0,
            max_offset_rate_mps: 0.5,
            stuck_ms: 50.0,
            stuck_floor: 1e-9,
            gyro_disagreement_radps: 0.07,
            gyro_disagreement_filter_s: 0.1,
            gyro_disagreement_ms: 20.0,
            min_radius_m: 50.0,
            curvature_disagreement_1pm: 5e-4,
            curvature_disagreement_filter_m: 10.0,
            curvature_disagreement_ms: 50.0,
            curvature_check_min_speed_mps: 5.0,
            curvature_check_after_ms: 500.0,
            follow_error_n: 2000.0,
            follow_ms: 30.0,
            follow_fast_error_n: 4000.0,
            follow_fast_ms: 3.0,
            follow_model: true,
            follow_model_error_n: 1500.0,
            follow_model_ms: 0.0,
            command_step_n: 8000.0,
            oscillation_force_n: 4000.0,
            oscillation_corner_hz: 10.0,
            oscillation_filter_s: 0.02,
            oscillation_ms: 5.0,
            command_monitor: true,
            command_monitor_error_n: 500.0,
            command_monitor_ms: 0.0,
            jam_force_change_n: 400.0,
            jam_stroke_change_m: 0.03e-3,
            jam_ms: 200.0,
            jam_offset_force_n_per_m: -0.85e6,
            jam_offset_filter_s: 0.1,
            jam_offset_swing_m: 1.0e-3,
            held_stroke_min_m: 0.024,
            max_sequence_gap: 10,
            auto_rearm_s: 0.0,
        }
    }
}

impl SupervisorParams {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |n: &str| format!("{prefix}.{n}");
        check_range(
            &k("arming-interval-ms"),
            self.arming_interval_ms,
            0.0,
            600_000.0,
        )?;
        check_range(&k("frame-timeout-ms"), self.frame_timeout_ms, 1.0, 10_000.0)?;
        check_range(
            &k("command-timeout-ms"),
            self.command_timeout_ms,
            1.0,
            10_000.0,
        )?;
        check_range(
            &k("actuator-timeout-ms"),
            self.actuator_timeout_ms,
            1.0,
            10_000.0,
        )?;
        check_range(&k("offset-limit-m"), self.offset_limit_m, 1e-4, 0.05)?;
        check_range(
            &k("channel-disagreement-m"),
            self.channel_disagreement_m,
            1e-5,
            0.02,
        )?;
        check_range(
            &k("channel-disagreement-frames"),
            self.channel_disagreement_frames as f64,
            1.0,
            10_000.0,
        )?;
        // Without a range a NaN here would switch its check off: no
        // comparison with it is ever true.
        check_range(&k("end-stop-stroke-m"), self.end_stop_stroke_m, 1e-4, 0.1)?;
        check_range(&k("end-stop-ms"), self.end_stop_ms, 1.0, 60_000.0)?;
        check_range(&k("saturated-force-n"), self.saturated_force_n, 1.0, 1e6)?;
        check_range(&k("saturated-ms"), self.saturated_ms, 1.0, 60_000.0)?;
        check_range(
            &k("max-offset-rate-mps"),
            self.max_offset_rate_mps,
            0.01,
            100.0,
        )?;
        if self.stuck_ms != 0.0 {
            check_range(&k("stuck-ms"), self.stuck_ms, 2.0, 60_000.0)?;
        }
        check_range(&k("stuck-floor"), self.stuck_floor, 0.0, 1e-3)?;
        check_range(
            &k("gyro-disagreement-radps"),
            self.gyro_disagreement_radps,
            1e-3,
            10.0,
        )?;
        check_range(
            &k("gyro-disagreement-ms"),
            self.gyro_disagreement_ms,
            1.0,
            60_000.0,
        )?;
        check_range(
            &k("gyro-disagreement-filter-s"),
            self.gyro_disagreement_filter_s,
            0.0,
            10.0,
        )?;
        check_range(&k("min-radius-m"), self.min_radius_m, 1.0, 10_000.0)?;
        check_range(
            &k("curvature-disagreement-1pm"),
            self.curvature_disagreement_1pm,
            1e-5,
            1.0,
        )?;
        check_range(
            &k("curvature-disagreement-filter-m"),
            self.curvature_disagreement_filter_m,
            0.0,
            1000.0,
        )?;
        check_range(
            &k("curvature-disagreement-ms"),
            self.curvature_disagreement_ms,
            1.0,
            60_000.0,
        )?;
        check_range(
            &k("curvature-check-after-ms"),
            self.curvature_check_after_ms,
            0.0,
            60_000.0,
        )?;
        check_range(
            &k("curvature-check-min-speed-mps"),
            self.curvature_check_min_speed_mps,
            0.1,
            100.0,
        )?;
        check_range(&k("follow-error-n"), self.follow_error_n, 1.0, 1e6)?;
        check_range(&k("follow-ms"), self.follow_ms, 1.0, 60_000.0)?;
        check_range(
            &k("follow-fast-error-n"),
            self.follow_fast_error_n,
            1.0,
            1e6,
        )?;
        check_range(&k("follow-fast-ms"), self.follow_fast_ms, 1.0, 60_000.0)?;
        check_range(
            &k("follow-model-error-n"),
            self.follow_model_error_n,
            1.0,
            1e6,
        )?;
        check_range(&k("follow-model-ms"), self.follow_model_ms, 0.0, 60_000.0)?;
        check_range(&k("command-step-n"), self.command_step_n, 1.0, 1e6)?;
        check_range(
            &k("oscillation-force-n"),
            self.oscillation_force_n,
            1.0,
            1e6,
        )?;
        check_range(
            &k("oscillation-corner-hz"),
            self.oscillation_corner_hz,
            0.1,
            400.0,
        )?;
        check_range(
            &k("oscillation-filter-s"),
            self.oscillation_filter_s,
            0.0,
            10.0,
        )?;
        check_range(&k("oscillation-ms"), self.oscillation_ms, 1.0, 60_000.0)?;
        check_range(
            &k("command-monitor-error-n"),
            self.command_monitor_error_n,
            1.0,
            1e6,
        )?;
        check_range(
            &k("command-monitor-ms"),
            self.command_monitor_ms,
            0.0,
            60_000.0,
        )?;
        check_range(&k("jam-force-change-n"), self.jam_force_change_n, 10.0, 1e6)?;
        check_range(&k("jam-ms"), self.jam_ms, 1.0, 60_000.0)?;
        check_range(
            &k("jam-offset-force-n-per-m"),
            self.jam_offset_force_n_per_m,
            -1e8,
            1e8,
        )?;
        check_range(
            &k("jam-offset-filter-s"),
            self.jam_offset_filter_s,
            0.0,
            10.0,
        )?;
        check_range(&k("jam-offset-swing-m"), self.jam_offset_swing_m, 0.0, 0.1)?;
        check_range(&k("held-stroke-min-m"), self.held_stroke_min_m, 0.0, 1.0)?;
        check_range(
            &k("jam-stroke-change-m"),
            self.jam_stroke_change_m,
            1e-6,
            0.01,
        )?;
        check_range(&k("auto-rearm-s"), self.auto_rearm_s, 0.0, 86_400.0)?;
        check_range(
            &k("max-sequence-gap"),
            self.max_sequence_gap as f64,
            1.0,
            1e6,
        )?;
        Ok(())
    }
}

/// What the supervisor looks at in one tick.
#[derive(Debug, Clone, Copy, Default)]
pub struct Inputs {
    /// A sensor frame received this tick, if any.
    pub frame: Option<SensorFrame>,
    /// An actuator state received this tick, if any.
    pub actuators: Option<ActuatorState>,
    /// A controller command received this tick, if any.
    pub command: Option<ControlCommand>,
    /// The forces the command monitor says that command should carry.
    pub expected_force_n: Option<[f64; WHEELSETS]>,
    /// The forces the monitor's model of the drives says that actuator
    /// state should show.
    pub expected_state_force_n: Option<[f64; WHEELSETS]>,
    /// Bit `k` set: node kind `k` has ended ([`rt_core::NodeKind`]); in
    /// process mode the launcher reports its children's exits.
    pub ended: u8,
    /// The orderly stop: withdraw every permit and stay passive.
    pub withdraw: bool,
}

/// How many steps a topic has been silent, once it has spoken.
#[derive(Debug, Clone, Copy, Default)]
struct Silence {
    seen: bool,
    steps: u64,
}

impl Silence {
    /// Counts one step; returns whether the topic has been silent for more
    /// than `limit_ns` of steps of `period_ns`.
    fn update(&mut self, arrived: bool, period_ns: u64, limit_ms: f64) -> bool {
        if arrived {
            self.seen = true;
            self.steps = 0;
            return false;
        }
        if !self.seen {
            return false;
        }
        self.steps += 1;
        (self.steps * period_ns) as f64 > limit_ms * 1e6
    }
}

/// How long a condition has held, counted so that an oscillation through it
/// counts too: the level rises with time while the condition holds and
/// falls at half that rate while it does not. A condition held without a
/// break trips after exactly the limit; one that holds more than a third of
/// the time trips eventually; brief excursions drain away.
#[derive(Debug, Clone, Copy, Default)]
struct Leaky {
    level_ms: f64,
    last_ns: Option<u64>,
    was: bool,
}

impl Leaky {
    fn update(&mut self, now_ns: u64, condition: bool, limit_ms: f64) -> bool {
        let dt_ms = self
            .last_ns
            .map_or(0.0, |t| now_ns.saturating_sub(t) as f64 * 1e-6);
        self.last_ns = Some(now_ns);
        // The interval since the last sample counts for whatever held then:
        // the first sample of a condition starts it, like a timer.
        if self.was {
            self.level_ms += dt_ms;
        } else {
            self.level_ms = (self.level_ms - 0.5 * dt_ms).max(0.0);
        }
        self.was = condition;
        condition && self.level_ms >= limit_ms
    }
}

/// Faults kept in the log (the first ones; later ones are counted).
pub const FAULT_LOG: usize = 16;

/// Where an actuator's stroke has stood, and with which force.
#[derive(Debug, Clone, Copy)]
struct StrokeAnchor {
    stroke_m: f64,
    force_n: f64,
    since_ns: u64,
    /// Since when the force has been `jam-force-change-n` off `force_n`
    /// (and off what the wheelset's offset since asks).
    off_since_ns: Option<u64>,
    /// The wheelset's measured offset then, if known.
    offset_m: Option<f64>,
}

/// The most sample time, in supervisor periods, one comparison of two
/// samples counts towards a channel's unchanged time.
const STUCK_EVIDENCE_PERIODS: f64 = 2.0;

/// The supervisor.
#[derive(Debug, Clone)]
pub struct Supervisor {
    p: SupervisorParams,
    mode: Mode,
    period_ns: u64,
    healthy_since_ns: Option<u64>,
    /// When a fault last withdrew a bogie.
    withdrawn_ns: Option<u64>,
    frame_silence: Silence,
    command_silence: Silence,
    actuator_silence: Silence,
    ended_seen: u8,
    last_frame_ns: u64,
    last_origin_ns: u64,
    blocked: [bool; BOGIES],
    disagreeing: [u32; WHEELSETS],
    at_end_stop: [Leaky; WHEELSETS],
    saturated: [Leaky; WHEELSETS],
    not_following: [Leaky; WHEELSETS],
    not_following_fast: [Leaky; WHEELSETS],
    not_following_model: [Leaky; WHEELSETS],
    /// Per command: its slow part (the high-pass's low-pass), and the
    /// low-passed magnitude of the rest (the oscillation check).
    command_slow_n: [f64; WHEELSETS],
    command_swing_n: [f64; WHEELSETS],
    /// The side of the slow part the command was last on (0: neither), and
    /// when it last crossed to the other.
    command_side: [i8; WHEELSETS],
    command_turned_ns: [Option<u64>; WHEELSETS],
    oscillating: [Leaky; WHEELSETS],
    /// Per actuator: its command off the monitor's.
    disagreeing_with_monitor: [Leaky; WHEELSETS],
    /// Per enabled actuator, where its stroke has stood (the jam check).
    stroke_anchor: [Option<StrokeAnchor>; WHEELSETS],
    /// Per wheelset, its measured offset low-passed (`jam-offset-filter-s`),
    /// for the jam check.
    slow_offset_m: [Option<f64>; WHEELSETS],
    offset_gain: rt_core::ExpGain,
    /// The stroke each actuator last reported (NaN: none yet).
    last_stroke_m: [f64; WHEELSETS],
    gyros_apart: Leaky,
    /// The gyros' difference, low-passed.
    gyro_difference_radps: f64,
    /// The low-pass gains of the gyro difference, the command's slow part
    /// and its swing, each computed once for the argument it keeps.
    gyro_gain: rt_core::ExpGain,
    slow_gain: rt_core::ExpGain,
    swing_gain: rt_core::ExpGain,
    curvature_apart: Leaky,
    /// Per bogie: map curvature minus gyro curvature, low-passed.
    curvature_error_1pm: [f64; BOGIES],
    /// The last frame that carried a new sample (a new origin).
    last_sample: Option<SensorFrame>,
    last_frame_seq: u64,
    /// How long each channel has not changed: offsets A 0..4, B 4..8,
    /// gyros 8..10.
    unchanged_ms: [f64; 10],
    last_command: Option<ControlCommand>,
    /// Since when no check has failed while latched (auto re-arm).
    quiet_since_ns: Option<u64>,
    /// A check failed since the last step's re-arm decision, whether or
    /// not its fault was logged (a bogie already blocked logs nothing
    /// new): a fault that persists keeps the supervisor latched.
    check_failed: bool,
    log: [Option<Fault>; FAULT_LOG],
    faults: usize,
    seq: u64,
}

impl Supervisor {
    /// A supervisor in the passive state, stepped every millisecond.
    pub fn new(p: SupervisorParams) -> Self {
        Self::with_period(p, 1_000_000)
    }

    /// A supervisor stepped every `period_ns`.
    pub fn with_period(p: SupervisorParams, period_ns: u64) -> Self {
        Self {
            p,
            mode: Mode::Passive,
            period_ns: period_ns.max(1),
            healthy_since_ns: None,
            withdrawn_ns: None,
            frame_silence: Silence::default(),
            command_silence: Silence::default(),
            actuator_silence: Silence::default(),
            ended_seen: 0,
            last_frame_ns: 0,
            last_origin_ns: 0,
            blocked: [false; BOGIES],
            disagreeing: [0; WHEELSETS],
            at_end_stop: [Leaky::default(); WHEELSETS],
            saturated: [Leaky::default(); WHEELSETS],
            not_following: [Leaky::default(); WHEELSETS],
            not_following_fast: [Leaky::default(); WHEELSETS],
            not_following_model: [Leaky::default(); WHEELSETS],
            command_slow_n: [0.0; WHEELSETS],
            command_swing_n: [0.0; WHEELSETS],
            command_side: [0; WHEELSETS],
            command_turned_ns: [None; WHEELSETS],
            oscillating: [Leaky::default(); WHEELSETS],
            disagreeing_with_monitor: [Leaky::default(); WHEELSETS],
            stroke_anchor: [None; WHEELSETS],
            slow_offset_m: [None; WHEELSETS],
            offset_gain: rt_core::ExpGain::default(),
            last_stroke_m: [f64::NAN; WHEELSETS],
            gyros_apart: Leaky::default(),
            gyro_difference_radps: 0.0,
            gyro_gain: rt_core::ExpGain::default(),
            slow_gain: rt_core::ExpGain::default(),
            swing_gain: rt_core::ExpGain::default(),
            curvature_apart: Leaky::default(),
            curvature_error_1pm: [0.0; BOGIES],
            last_sample: None,
            last_frame_seq: 0,
            unchanged_ms: [0.0; 10],
            last_command: None,
            quiet_since_ns: None,
            check_failed: false,
            log: [None; FAULT_LOG],
            faults: 0,
            seq: 0,
        }
    }

    /// The present mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// The faults detected so far (at most [`FAULT_LOG`]), oldest first.
    pub fn faults(&self) -> impl Iterator<Item = &Fault> {
        self.log.iter().flatten()
    }

    /// An explicit reset: latched faults are cleared and the supervisor
    /// starts again from passive, so it re-arms only after a healthy
    /// interval.
    pub fn reset(&mut self) {
        if self.mode == Mode::Latched {
            self.blocked = [false; BOGIES];
            self.disagreeing = [0; WHEELSETS];
            self.at_end_stop = [Leaky::default(); WHEELSETS];
            self.saturated = [Leaky::default(); WHEELSETS];
            self.not_following = [Leaky::default(); WHEELSETS];
            self.not_following_fast = [Leaky::default(); WHEELSETS];
            self.not_following_model = [Leaky::default(); WHEELSETS];
            self.oscillating = [Leaky::default(); WHEELSETS];
            self.disagreeing_with_monitor = [Leaky::default(); WHEELSETS];
            self.stroke_anchor = [None; WHEELSETS];
            self.slow_offset_m = [None; WHEELSETS];
            self.gyros_apart = Leaky::default();
            self.gyro_difference_radps = 0.0;
            self.curvature_apart = Leaky::default();
            self.curvature_error_1pm = [0.0; BOGIES];
            self.unchanged_ms = [0.0; 10];
            self.mode = Mode::Passive;
            self.healthy_since_ns = None;
            self.withdrawn_ns = None;
        }
    }

    fn check_frame(&mut self, f: &SensorFrame) -> Option<(FaultCode, u16)> {
        // Samples lost at once (counted on every frame, whatever else it
        // shows, so a fault of another kind leaves no false gap behind).
        let gap = f.header.seq.saturating_sub(self.last_frame_seq + 1);
        let first = self.last_frame_seq == 0;
        self.last_frame_seq = f.header.seq;
        if !first && gap > self.p.max_sequence_gap {
            return Some((FaultCode::SequenceGap, source::VEHICLE));
        }
        for w in 0..WHEELSETS {
            for (v, bit, src) in [
                (f.offset_a_m[w], validity::offset_a(w), source::channel_a(w)),
                (f.offset_b_m[w], validity::offset_b(w), source::channel_b(w)),
            ] {
                if !v.is_finite() || f.valid & bit == 0 {
                    return Some((FaultCode::NonFinite, src));
                }
                if v.abs() > self.p.offset_limit_m {
                    return Some((FaultCode::OffsetBeyondFlangeway, src));
                }
            }
        }
        for b in 0..BOGIES {
            if !f.bogie_yaw_rate_radps[b].is_finite() || f.valid & validity::gyro(b) == 0 {
                return Some((FaultCode::NonFinite, source::gyro(b)));
            }
        }
        if !f.speed_mps.is_finite() || f.valid & validity::SPEED == 0 {
            return Some((FaultCode::NonFinite, source::SPEED));
        }
        for w in 0..WHEELSETS {
            if (f.offset_a_m[w] - f.offset_b_m[w]).abs() > self.p.channel_disagreement_m {
                self.disagreeing[w] += 1;
                if self.disagreeing[w] >= self.p.channel_disagreement_frames {
                    return Some((FaultCode::ChannelDisagreement, source::wheelset(w)));
                }
            } else {
                self.disagreeing[w] = 0;
            }
        }
        // One sample: a yaw rate no curve of this line can give.
        let max_rate = f.speed_mps.abs() / self.p.min_radius_m + self.p.gyro_disagreement_radps;
        for b in 0..BOGIES {
            if f.bogie_yaw_rate_radps[b].abs() > max_rate {
                return Some((FaultCode::GyroInconsistent, source::gyro(b)));
            }
        }
        // Between new samples (a held sample repeats its origin): rate of
        // change, stuck channels.
        let prev = self
            .last_sample
            .filter(|p| p.header.origin_ns < f.header.origin_ns);
        if let Some(p) = prev {
            let dt_s = (f.header.origin_ns - p.header.origin_ns) as f64 * 1e-9;
            let max_step = self.p.max_offset_rate_mps * dt_s;
            for w in 0..WHEELSETS {
                for (now, was, src) in [
                    (f.offset_a_m[w], p.offset_a_m[w], source::channel_a(w)),
                    (f.offset_b_m[w], p.offset_b_m[w], source::channel_b(w)),
                ] {
                    if (now - was).abs() > max_step {
                        self.last_sample = Some(*f);
                        return Some((FaultCode::RateImplausible, src));
                    }
                }
            }
            let values = |x: &SensorFrame| -> [f64; 10] {
                let mut v = [0.0; 10];
                v[..4].copy_from_slice(&x.offset_a_m);
                v[4..8].copy_from_slice(&x.offset_b_m);
                v[8..].copy_from_slice(&x.bogie_yaw_rate_radps);
                v
            };
            let (now, was) = (values(f), values(&p));
            // One comparison is evidence of one sample interval at most: a
            // host stall that stopped the sensors for 85 ms leaves a pair
            // of samples 85 ms apart, and a channel whose two noisy values
            // happen to be equal (one in ten, at 5 µm quantisation) is no
            // more stuck for that.
            let evidence_ms =
                (dt_s * 1e3).min(STUCK_EVIDENCE_PERIODS * self.period_ns as f64 * 1e-6);
            for i in 0..10 {
                if (now[i] - was[i]).abs() <= self.p.stuck_floor {
                    self.unchanged_ms[i] += evidence_ms;
                } else {
                    self.unchanged_ms[i] = 0.0;
                }
                if self.p.stuck_ms > 0.0 && self.unchanged_ms[i] >= self.p.stuck_ms {
                    let src = match i {
                        0..=3 => source::channel_a(i),
                        4..=7 => source::channel_b(i - 4),
                        _ => source::gyro(i - 8),
                    };
                    self.last_sample = Some(*f);
                    return Some((FaultCode::ChannelStuck, src));
                }
            }
        }
        if prev.is_some() || self.last_sample.is_none() {
            self.last_sample = Some(*f);
        }
        None
    }

    /// Consistency of what the actuators and the controller do: an actuator
    /// held at its end stop, or a force demand pinned at the controller's
    /// limit, for too long. Both mean the loop is not in control.
    fn check_consistency(&mut self, inputs: &Inputs, now_ns: u64) -> Option<(FaultCode, u16, u64)> {
        if let Some(f) = &inputs.frame {
            let [a, b] = f.bogie_yaw_rate_radps;
            let alpha = self.gyro_gain.first_order(
                self.p.gyro_disagreement_filter_s,
                self.period_ns as f64 * 1e-9,
            );
            let d = &mut self.gyro_difference_radps;
            *d += alpha * (a - b - *d);
            let apart = d.abs() > self.p.gyro_disagreement_radps;
            if self
                .gyros_apart
                .update(now_ns, apart, self.p.gyro_disagreement_ms)
            {
                // Two gyros cannot say which is wrong: the whole car.
                return Some((
                    FaultCode::GyroInconsistent,
                    source::VEHICLE,
                    f.header.origin_ns,
                ));
            }
        }
        if let Some(c) = &inputs.command {
            if let Some(found) = self.command_checks(c, inputs.expected_force_n, now_ns) {
                return Some(found);
            }
        }
        if let Some(a) = &inputs.actuators {
            self.last_stroke_m = a.stroke_m;
        }
        if let (Some(f), Some(c)) = (&inputs.frame, self.last_command) {
            if c.curvature_source == rt_core::msg::curvature_source::FUSED
                && f.speed_mps.abs() >= self.p.curvature_check_min_speed_mps
            {
                // The bogie frame turns at -V κ (clockwise in a right-hand
                // curve) wherever it runs on the track.
                let alpha = rt_core::first_order_gain(
                    self.p.curvature_disagreement_filter_m / f.speed_mps.abs(),
                    self.period_ns as f64 * 1e-9,
                );
                // A bogie steers, and its torques have settled since
                // arming and since the last bogie was withdrawn.
                let after_ns = self.p.curvature_check_after_ms * 1e6;
                let settled = matches!(self.mode, Mode::Active | Mode::Latched)
                    && self.blocked.iter().any(|&b| !b)
                    && self.healthy_since_ns.is_some_and(|since| {
                        now_ns.saturating_sub(since) as f64
                            >= self.p.arming_interval_ms * 1e6 + after_ns
                    })
                    && self
                        .withdrawn_ns
                        .is_none_or(|t| now_ns.saturating_sub(t) as f64 >= after_ns);
                let mut apart = false;
                for b in 0..BOGIES {
                    let gyro_1pm = -f.bogie_yaw_rate_radps[b] / f.speed_mps;
                    let e = &mut self.curvature_error_1pm[b];
                    *e += alpha * (c.curvature_1pm[b] - gyro_1pm - *e);
                    apart |= e.abs() > self.p.curvature_disagreement_1pm && settled;
                }
                if self
                    .curvature_apart
                    .update(now_ns, apart, self.p.curvature_disagreement_ms)
                {
                    return Some((
                        FaultCode::CurvatureDisagreement,
                        source::VEHICLE,
                        f.header.origin_ns,
                    ));
                }
            }
        }
        if let (Some(a), Some(c)) = (&inputs.actuators, self.last_command) {
            for w in 0..WHEELSETS {
                let demand = c.force_n[w];
                // A demand beyond the controller's limit is the saturation
                // check's business; the force cannot follow it.
                let counts = a.enabled[w] != 0 && demand.abs() < self.p.saturated_force_n;
                let error = (a.force_n[w] - demand).abs();
                let off = counts && error > self.p.follow_error_n;
                let far_off = counts && error > self.p.follow_fast_error_n;
                let slow = self.not_following[w].update(now_ns, off, self.p.follow_ms);
                let fast =
                    self.not_following_fast[w].update(now_ns, far_off, self.p.follow_fast_ms);
                if slow || fast {
                    return Some((
                        FaultCode::ActuatorNotFollowing,
                        source::wheelset(w),
                        a.header.stamp_ns,
                    ));
                }
            }
        }
        if let (Some(a), Some(e), true) = (
            &inputs.actuators,
            inputs.expected_state_force_n,
            self.p.follow_model,
        ) {
            for (w, &model_n) in e.iter().enumerate() {
                // A NaN force is as far off as can be.
                let near = (a.force_n[w] - model_n).abs() <= self.p.follow_model_error_n;
                let off = a.enabled[w] != 0 && !near;
                let model = &mut self.not_following_model[w];
                if model.update(now_ns, off, self.p.follow_model_ms) {
                    return Some((
                        FaultCode::ActuatorNotFollowing,
                        source::wheelset(w),
                        a.header.stamp_ns,
                    ));
                }
            }
        }
        if let Some(a) = &inputs.actuators {
            let alpha = self
                .offset_gain
                .first_order(self.p.jam_offset_filter_s, self.period_ns as f64 * 1e-9);
            let measured: [Option<f64>; WHEELSETS] =
                std::array::from_fn(|w| self.measured_offset_m(w));
            for (slow, &y) in self.slow_offset_m.iter_mut().zip(&measured) {
                *slow = match (y, *slow) {
                    (Some(y), Some(s)) => Some(s + alpha * (y - s)),
                    (y, _) => y,
                };
            }
            for (w, y) in measured.into_iter().enumerate() {
                let follows = self
                    .last_command
                    .is_some_and(|c| (a.force_n[w] - c.force_n[w]).abs() <= self.p.follow_error_n);
                if self.last_command.is_some_and(|c| self.believed_held(&c, w)) {
                    self.stroke_anchor[w] = None;
                    continue;
                }
                // The low-passed offset, where the wheelset moves slowly.
                let offset_m = self.slow_offset_m[w].filter(|&slow| {
                    y.is_some_and(|y| (y - slow).abs() <= self.p.jam_offset_swing_m)
                });
                if let Some(since_ns) = self.stroke_jammed(w, a, follows, offset_m, now_ns) {
                    return Some((FaultCode::StrokeNotFollowing, source::wheelset(w), since_ns));
                }
            }
        }
        for w in 0..WHEELSETS {
            if let Some(a) = &inputs.actuators {
                let at_stop = a.enabled[w] != 0 && a.stroke_m[w].abs() >= self.p.end_stop_stroke_m;
                if self.at_end_stop[w].update(now_ns, at_stop, self.p.end_stop_ms) {
                    return Some((
                        FaultCode::ActuatorEndStop,
                        source::wheelset(w),
                        a.header.stamp_ns,
                    ));
                }
            }
            if let Some(c) = &inputs.command {
                // A demand the law holds short of the end stop is the law
                // at the mechanism's limit on purpose, not out of control.
                let pinned =
                    c.force_n[w].abs() >= self.p.saturated_force_n && !self.believed_held(c, w);
                if self.saturated[w].update(now_ns, pinned, self.p.saturated_ms) {
                    return Some((
                        FaultCode::ControllerSaturated,
                        source::wheelset(w),
                        c.header.stamp_ns,
                    ));
                }
            }
        }
        None
    }

    /// A command received before the newest of a step (after a stall of
    /// the supervisor the buffer holds several): every one is checked, and
    /// compared with `expected`, the monitor's forces for it.
    pub fn observe_command(
        &mut self,
        now_ns: u64,
        c: &ControlCommand,
        expected: Option<[f64; WHEELSETS]>,
    ) {
        if let Some((code, src, evidence)) = self.command_checks(c, expected, now_ns) {
            self.latch(code, src, now_ns, evidence);
        }
    }

    /// Every check of a new command; it becomes the last command.
    fn command_checks(
        &mut self,
        c: &ControlCommand,
        expected: Option<[f64; WHEELSETS]>,
        now_ns: u64,
    ) -> Option<(FaultCode, u16, u64)> {
        let found = self
            .check_against_monitor(c, expected, now_ns)
            .or_else(|| self.check_command(c, now_ns));
        self.last_command = Some(*c);
        found
    }

    /// Whether actuator `w` is one the supervisor permits now.
    fn permitting(&self, w: usize) -> bool {
        matches!(self.mode, Mode::Active | Mode::Latched) && !self.blocked[bogie_of(w)]
    }

    /// The command against the monitor's computation of it, on the
    /// actuators the supervisor permits (`expected` `None`: the monitor is
    /// off, or could not recompute it, and this command counts for
    /// nothing).
    fn check_against_monitor(
        &mut self,
        c: &ControlCommand,
        expected: Option<[f64; WHEELSETS]>,
        now_ns: u64,
    ) -> Option<(FaultCode, u16, u64)> {
        if !self.p.command_monitor {
            return None;
        }
        let expected = expected?;
        for (w, &e) in expected.iter().enumerate() {
            let f = c.force_n[w];
            let same =
                (f.is_nan() && e.is_nan()) || (f - e).abs() <= self.p.command_monitor_error_n;
            let apart = self.permitting(w) && !same;
            if self.disagreeing_with_monitor[w].update(now_ns, apart, self.p.command_monitor_ms) {
                // The controller's output is wrong somewhere: none of it can
                // be trusted.
                return Some((
                    FaultCode::CommandDisagreement,
                    source::VEHICLE,
                    c.header.stamp_ns,
                ));
            }
        }
        None
    }

    /// The command checks on a new command: a step no healthy law makes,
    /// or a swing at the bogie modes, on an actuator the supervisor
    /// permits (one it withdrew drops to zero, which is no fault). Like
    /// the monitor's, they blame the whole car: a controller whose output
    /// is wrong for one actuator is trusted with none.
    fn check_command(&mut self, c: &ControlCommand, now_ns: u64) -> Option<(FaultCode, u16, u64)> {
        let dt_s = self.period_ns as f64 * 1e-9;
        let corner_s = 1.0 / (std::f64::consts::TAU * self.p.oscillation_corner_hz);
        let a_slow = self.slow_gain.first_order(corner_s, dt_s);
        let a_swing = self
            .swing_gain
            .first_order(self.p.oscillation_filter_s, dt_s);
        let previous = self
            .last_command
            .filter(|p| c.header.seq == p.header.seq + 1);
        for w in 0..WHEELSETS {
            let f = c.force_n[w];
            if !f.is_finite() {
                continue;
            }
            self.command_slow_n[w] += a_slow * (f - self.command_slow_n[w]);
            let fast_part = f - self.command_slow_n[w];
            self.command_swing_n[w] += a_swing * (fast_part.abs() - self.command_swing_n[w]);
            // The fast part changes sign when the command swings back: a
            // step, however large, does not (it is the step check's).
            let side = if fast_part.abs() < 0.1 * self.p.oscillation_force_n {
                0
            } else {
                fast_part.signum() as i8
            };
            if side != 0 {
                if side == -self.command_side[w] {
                    self.command_turned_ns[w] = Some(now_ns);
                }
                self.command_side[w] = side;
            }
            let turned_lately = self.command_turned_ns[w].is_some_and(|t| {
                now_ns.saturating_sub(t) as f64 * 1e-9 <= 1.0 / self.p.oscillation_corner_hz
            });
            let watched = self.permitting(w);
            let stepped =
                previous.is_some_and(|p| (f - p.force_n[w]).abs() > self.p.command_step_n);
            if watched && stepped {
                return Some((FaultCode::CommandJump, source::VEHICLE, c.header.stamp_ns));
            }
            let swinging =
                watched && turned_lately && self.command_swing_n[w] > self.p.oscillation_force_n;
            if self.oscillating[w].update(now_ns, swinging, self.p.oscillation_ms) {
                return Some((
                    FaultCode::CommandOscillating,
                    source::VEHICLE,
                    c.header.stamp_ns,
                ));
            }
        }
        None
    }

    /// Whether command `c` says the law holds actuator `w`'s stroke short
    /// of its end stop, and the stroke it last reported is out where a
    /// hold works (`held-stroke-min-m`): only then the jam and saturation
    /// checks pause for it.
    fn believed_held(&self, c: &ControlCommand, w: usize) -> bool {
        c.stroke_held & (1 << w) != 0 && self.last_stroke_m[w].abs() >= self.p.held_stroke_min_m
    }

    /// Wheelset `w`'s lateral offset in the newest sample, the mean of its
    /// two channels (None before a sample, or with a channel not finite).
    fn measured_offset_m(&self, w: usize) -> Option<f64> {
        let f = self.last_sample.as_ref()?;
        let y = 0.5 * (f.offset_a_m[w] + f.offset_b_m[w]);
        y.is_finite().then_some(y)
    }

    /// The jam check of actuator `w` on a new state: the force moved by
    /// `jam-force-change-n` since the stroke last moved by
    /// `jam-stroke-change-m`, and stayed that far off for `jam-ms`.
    /// Returns the stamp of the state since which the stroke has stood
    /// (the fault's evidence).
    /// Only a force that follows its command counts: one that does not is
    /// the follow check's business. `offset_m` is the wheelset's offset
    /// where it moves slowly (None where it swings), whose change since the
    /// anchor explains part of the force change
    /// (`jam-offset-force-n-per-m`).
    fn stroke_jammed(
        &mut self,
        w: usize,
        a: &ActuatorState,
        follows: bool,
        offset_m: Option<f64>,
        now: u64,
    ) -> Option<u64> {
        let (stroke, force) = (a.stroke_m[w], a.force_n[w]);
        if a.enabled[w] == 0 || !stroke.is_finite() || !force.is_finite() {
            self.stroke_anchor[w] = None;
            return None;
        }
        let fresh = StrokeAnchor {
            stroke_m: stroke,
            force_n: force,
            since_ns: now,
            off_since_ns: None,
            offset_m,
        };
        let anchor = self.stroke_anchor[w].get_or_insert(fresh);
        // The band grows with the force change at the same compliance, so
        // the little a locked mechanism yields under a growing force does
        // not restart the count.
        let df = (force - anchor.force_n).abs();
        let band = self.p.jam_stroke_change_m * (df / self.p.jam_force_change_n).max(1.0);
        if (stroke - anchor.stroke_m).abs() > band {
            *anchor = fresh;
            return None;
        }
        // What the creep asks of a free stroke that stands while the
        // wheelset moves is no sign of a jam: the part of the force change
        // that the offset's change explains (never more than the change,
        // and none of one that it does not explain) does not start the
        // count. Once started, the count runs on the whole change, so
        // rails that swing a jammed wheelset do not restart it at every
        // swing that happens to explain the force.
        let change = force - anchor.force_n;
        let asked = match (offset_m, anchor.offset_m) {
            (Some(y), Some(y0)) => self.p.jam_offset_force_n_per_m * (y - y0),
            _ => 0.0,
        };
        let explained = if asked * change > 0.0 && anchor.off_since_ns.is_none() {
            asked.abs().min(change.abs())
        } else {
            0.0
        };
        if !follows || change.abs() - explained <= self.p.jam_force_change_n {
            anchor.off_since_ns = None;
            return None;
        }
        let off = *anchor.off_since_ns.get_or_insert(now);
        (now.saturating_sub(off) as f64 >= self.p.jam_ms * 1e6).then_some(anchor.since_ns)
    }

    fn latch(&mut self, code: FaultCode, src: u16, now_ns: u64, evidence_ns: u64) {
        self.check_failed = true;
        match source::bogie(src) {
            Some(b) if self.blocked[b] => return,
            Some(b) => self.blocked[b] = true,
            None if self.blocked.iter().all(|&x| x) => return,
            None => self.blocked = [true; BOGIES],
        }
        if self.faults < FAULT_LOG {
            self.log[self.faults] = Some(Fault {
                code,
                source: src,
                detected_ns: now_ns,
                evidence_ns,
            });
        }
        self.faults += 1;
        self.mode = Mode::Latched;
        self.withdrawn_ns = Some(now_ns);
    }

    /// Checks a frame that arrived with a newer one in the same step (the
    /// newer one goes to [`Supervisor::step`]): a fault it shows latches.
    pub fn observe_frame(&mut self, now_ns: u64, f: &SensorFrame) {
        if let Some((code, src)) = self.check_frame(f) {
            self.latch(code, src, now_ns, f.header.origin_ns);
        }
    }

    /// The configured auto re-arm: latched, and no check has failed for
    /// `auto-rearm-s` of healthy data, so the supervisor resets itself. A
    /// check that keeps failing (a topic still stale, gyros still apart)
    /// restarts the quiet interval every step, logged or not.
    fn auto_rearm(&mut self, now_ns: u64, faults_before: usize, healthy: bool) {
        let failed = std::mem::take(&mut self.check_failed);
        if self.p.auto_rearm_s <= 0.0 || self.mode != Mode::Latched {
            self.quiet_since_ns = None;
            return;
        }
        if failed || self.faults != faults_before || !healthy {
            self.quiet_since_ns = None;
            return;
        }
        let since = *self.quiet_since_ns.get_or_insert(now_ns);
        if (now_ns - since) as f64 >= self.p.auto_rearm_s * 1e9 {
            self.quiet_since_ns = None;
            self.reset();
        }
    }

    /// One tick: check the inputs, move the state machine, return the
    /// permit to publish.
    pub fn step(&mut self, now_ns: u64, inputs: &Inputs) -> Permit {
        let faults_before = self.faults;
        let mut healthy = false;
        if let Some(f) = &inputs.frame {
            self.last_frame_ns = now_ns;
            self.last_origin_ns = f.header.origin_ns;
            match self.check_frame(f) {
                Some((code, src)) => self.latch(code, src, now_ns, f.header.origin_ns),
                None => healthy = true,
            }
        }
        let period = self.period_ns;
        if self
            .frame_silence
            .update(inputs.frame.is_some(), period, self.p.frame_timeout_ms)
        {
            let last = self.last_frame_ns;
            self.latch(FaultCode::SensorFrameStale, source::VEHICLE, now_ns, last);
        } else if inputs.frame.is_none() && self.frame_silence.seen {
            // Within the deadline: the held frame still counts.
            healthy = true;
        }
        if self
            .command_silence
            .update(inputs.command.is_some(), period, self.p.command_timeout_ms)
        {
            let since = now_ns.saturating_sub(self.command_silence.steps * period);
            self.latch(
                FaultCode::CommandStale,
                source::node(NodeKind::Controller),
                now_ns,
                since,
            );
        }
        if self.actuator_silence.update(
            inputs.actuators.is_some(),
            period,
            self.p.actuator_timeout_ms,
        ) {
            let since = now_ns.saturating_sub(self.actuator_silence.steps * period);
            self.latch(
                FaultCode::ActuatorStateStale,
                source::node(NodeKind::Actuators),
                now_ns,
                since,
            );
        }
        let newly_ended = inputs.ended & !self.ended_seen;
        if newly_ended != 0 {
            self.ended_seen |= inputs.ended;
            if let Some(k) = NodeKind::ALL.iter().find(|k| newly_ended & k.bit() != 0) {
                self.latch(FaultCode::NodeDead, source::node(*k), now_ns, now_ns);
            }
        }
        if let Some((code, src, evidence)) = self.check_consistency(inputs, now_ns) {
            self.latch(code, src, now_ns, evidence);
        }
        self.auto_rearm(now_ns, faults_before, healthy);
        match self.mode {
            Mode::Passive | Mode::Arming | Mode::Active if inputs.withdraw => {
                self.healthy_since_ns = None;
                self.mode = Mode::Passive;
            }
            Mode::Passive | Mode::Arming if healthy => {
                let since = *self.healthy_since_ns.get_or_insert(now_ns);
                self.mode = if (now_ns - since) as f64 >= self.p.arming_interval_ms * 1e6 {
                    Mode::Active
                } else {
                    Mode::Arming
                };
            }
            Mode::Passive | Mode::Arming => {
                self.healthy_since_ns = None;
                self.mode = Mode::Passive;
            }
            Mode::Active | Mode::Latched => {}
        }
        self.seq += 1;
        let may_push = matches!(self.mode, Mode::Active | Mode::Latched) && !inputs.withdraw;
        // The log fills in order: the newest logged fault is its last entry.
        let last = self
            .faults
            .min(FAULT_LOG)
            .checked_sub(1)
            .and_then(|k| self.log[k]);
        Permit {
            header: Header {
                seq: self.seq,
                stamp_ns: now_ns,
                origin_ns: self.last_origin_ns,
            },
            mode: self.mode as u8,
            permit: std::array::from_fn(|w| u8::from(may_push && !self.blocked[bogie_of(w)])),
            fault_code: last.map_or(0, |f| f.code as u16),
            fault_source: last.map_or(0, |f| f.source),
            ..Permit::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    /// A healthy frame at `t_ns`: every channel shows a little noise, as a
    /// live sensor does (a constant one would be stuck).
    fn frame(t_ns: u64) -> SensorFrame {
        let t_ms = t_ns / MS;
        let wiggle = |k: u64| ((t_ms * 7 + k * 13) % 11) as f64 * 1e-6;
        SensorFrame {
            header: Header {
                seq: t_ms,
                stamp_ns: t_ns,
                origin_ns: t_ns,
            },
            offset_a_m: std::array::from_fn(|w| 0.005 + wiggle(w as u64)),
            offset_b_m: std::array::from_fn(|w| 0.005 + wiggle(w as u64 + 4)),
            bogie_yaw_rate_radps: std::array::from_fn(|b| -0.07 + wiggle(b as u64 + 8) * 10.0),
            speed_mps: 20.8,
            valid: validity::ALL,
            reserved: 0,
            odometer_m: 20.8 * t_ns as f64 * 1e-9,
        }
    }

    fn run(
        s: &mut Supervisor,
        from_ms: u64,
        to_ms: u64,
        f: impl Fn(u64) -> Option<SensorFrame>,
    ) -> Permit {
        let mut p = Permit::default();
        for t in from_ms..to_ms {
            p = s.step(
                t * MS,
                &Inputs {
                    frame: f(t * MS),
                    ..Inputs::default()
                },
            );
        }
        p
    }

    #[test]
    fn starts_passive_arms_after_the_healthy_interval_then_permits() {
        let mut s = Supervisor::new(SupervisorParams::default());
        let p = s.step(0, &Inputs::default());
        assert_eq!(Mode::from_u8(p.mode), Mode::Passive);
        assert_eq!(p.permit, [0; 4]);
        let p = run(&mut s, 0, 500, |t| Some(frame(t)));
        assert_eq!(
            Mode::from_u8(p.mode),
            Mode::Arming,
            "one tick short of 500 ms"
        );
        let p = run(&mut s, 500, 501, |t| Some(frame(t)));
        assert_eq!(Mode::from_u8(p.mode), Mode::Active);
        assert_eq!(p.permit, [1; 4]);
    }

    #[test]
    fn a_nan_channel_withdraws_its_bogie_at_once_and_latches() {
        let mut s = Supervisor::new(SupervisorParams::default());
        run(&mut s, 0, 600, |t| Some(frame(t)));
        let p = run(&mut s, 600, 601, |t| {
            let mut f = frame(t);
            f.offset_b_m[2] = f64::NAN;
            Some(f)
        });
        assert_eq!(Mode::from_u8(p.mode), Mode::Latched);
        assert_eq!(
            p.permit,
            [1, 1, 0, 0],
            "bogie 2 (wheelsets 3, 4) withdrawn together"
        );
        assert_eq!(p.fault_code, FaultCode::NonFinite as u16);
        assert_eq!(p.fault_source, source::channel_b(2));
        // Healthy data again: still latched until reset.
        let p = run(&mut s, 601, 2000, |t| Some(frame(t)));
        assert_eq!(p.permit, [1, 1, 0, 0]);
        s.reset();
        let p = run(&mut s, 2000, 2499, |t| Some(frame(t)));
        assert_eq!(Mode::from_u8(p.mode), Mode::Arming);
        let p = run(&mut s, 2499, 2501, |t| Some(frame(t)));
        assert_eq!(p.permit, [1; 4]);
        let f = s.faults().next().unwrap();
        assert_eq!((f.code, f.detected_ns), (FaultCode::NonFinite, 600 * MS));
    }

    #[test]
    fn silence_beyond_the_timeout_withdraws_everything() {
        let mut s = Supervisor::new(SupervisorParams::default());
        run(&mut s, 0, 600, |t| Some(frame(t)));
        // Frames stop after 599 ms; 15 ms are tolerated, the 16th is a fault.
        let p = run(&mut s, 600, 615, |_| None);
        assert_eq!(Mode::from_u8(p.mode), Mode::Active);
        let p = run(&mut s, 615, 616, |_| None);
        assert_eq!(Mode::from_u8(p.mode), Mode::Latched);
        assert_eq!(p.permit, [0; 4]);
        assert_eq!(p.fault_code, FaultCode::SensorFrameStale as u16);
    }

    #[test]
    fn an_actuator_held_at_its_end_stop_or_a_pinned_controller_is_a_fault() {
        let step = |s: &mut Supervisor, t: u64, stroke: f64, force: f64| {
            let mut a = ActuatorState {
                enabled: [1; 4],
                ..ActuatorState::default()
            };
            a.stroke_m[1] = stroke;
            // A free mechanism: the stroke yields to the force.
            a.stroke_m[3] = force * 1e-6;
            let mut c = ControlCommand::default();
            c.force_n[3] = force;
            // The actuator follows its command (a pinned controller, not a
            // lagging actuator, is what this test is about).
            a.force_n[3] = force;
            s.step(
                t * MS,
                &Inputs {
                    frame: Some(frame(t * MS)),
                    actuators: Some(a),
                    command: Some(c),
                    ..Inputs::default()
                },
            )
        };
        let mut s = Supervisor::new(SupervisorParams::default());
        for t in 0..600 {
            step(&mut s, t, 0.0, 0.0);
        }
        // At the stop for 99 ms is tolerated; the 100th ms is a fault.
        for t in 600..700 {
            assert_eq!(step(&mut s, t, 0.0296, 0.0).permit, [1; 4], "t = {t}");
        }
        let p = step(&mut s, 700, 0.0296, 0.0);
        assert_eq!(p.fault_code, FaultCode::ActuatorEndStop as u16);
        assert_eq!(p.permit, [0, 0, 1, 1]);

        let mut s = Supervisor::new(SupervisorParams::default());
        for t in 0..600 {
            step(&mut s, t, 0.0, 0.0);
        }
        // 400 ms at the limit, then 800 ms off it: the level drains away,
        // and a full 500 ms at the limit is needed again.
        for t in 600..1000 {
            step(&mut s, t, 0.0, 16e3);
        }
        for t in 1000..1800 {
            step(&mut s, t, 0.0, 10e3);
        }
        for t in 1800..2300 {
            assert_eq!(step(&mut s, t, 0.0, -16e3).permit, [1; 4], "t = {t}");
        }
        let p = step(&mut s, 2300, 0.0, -16e3);
        assert_eq!(p.fault_code, FaultCode::ControllerSaturated as u16);
        assert_eq!(p.permit, [1, 1, 0, 0]);
    }

    /// One step with actuator `w` enabled everywhere, at `force` (which
    /// follows its command) and `stroke`.
    fn step_actuator(s: &mut Supervisor, t: u64, w: usize, force: f64, stroke: f64) -> Permit {
        step_actuator_held(s, t, w, force, stroke, false)
    }

    /// The same, with the command saying whether it holds the stroke short
    /// of its end stop.
    fn step_actuator_held(
        s: &mut Supervisor,
        t: u64,
        w: usize,
        force: f64,
        stroke: f64,
        held: bool,
    ) -> Permit {
        step_actuator_with(s, t, w, force, stroke, held, frame(t * MS))
    }

    /// The same, with wheelset `w` measured at `offset_m` (and the
    /// channels' few micrometres of wiggle).
    fn step_actuator_at(
        s: &mut Supervisor,
        t: u64,
        w: usize,
        force: f64,
        stroke: f64,
        offset_m: f64,
    ) -> Permit {
        let mut f = frame(t * MS);
        f.offset_a_m[w] += offset_m - 0.005;
        f.offset_b_m[w] += offset_m - 0.005;
        step_actuator_with(s, t, w, force, stroke, false, f)
    }

    fn step_actuator_with(
        s: &mut Supervisor,
        t: u64,
        w: usize,
        force: f64,
        stroke: f64,
        held: bool,
        frame: SensorFrame,
    ) -> Permit {
        let mut a = ActuatorState {
            enabled: [1; 4],
            ..ActuatorState::default()
        };
        a.force_n[w] = force;
        a.stroke_m[w] = stroke;
        let mut c = ControlCommand::default();
        c.force_n[w] = force;
        c.stroke_held = if held { 1 << w } else { 0 };
        s.step(
            t * MS,
            &Inputs {
                frame: Some(frame),
                actuators: Some(a),
                command: Some(c),
                ..Inputs::default()
            },
        )
    }

    #[test]
    fn a_stroke_that_does_not_yield_to_a_changing_force_is_a_jam() {
        // Actuator 2 (bogie 1) ramps its force by 10 N per ms; its stroke
        // moves `compliance` m per N of that change.
        let run = |compliance: f64, ms: u64| {
            let mut s = Supervisor::new(SupervisorParams::default());
            let mut out = None;
            for t in 0..(600 + ms) {
                let f = if t < 600 {
                    0.0
                } else {
                    (t - 600) as f64 * 10.0
                };
                let p = step_actuator(&mut s, t, 1, f, 0.01 + f * compliance);
                if out.is_none() && p.fault_code != 0 {
                    out = Some((t, p));
                }
            }
            let first = s.faults().next().copied();
            (out, first)
        };
        // Free (1 mm per kN): 2 s of ramp to 20 kN trips no jam.
        let (out, _) = run(1e-6, 1500);
        assert!(out.is_none(), "{out:?}");
        // Jammed (0.03 mm per kN): 400 N are reached at 640 ms, and the
        // fault stands `jam-ms` (200 ms) later, blaming bogie 1 only.
        let jam = SupervisorParams::default().jam_ms as u64;
        let (out, fault) = run(0.03e-6, 1000);
        let (t, p) = out.expect("a jam is detected");
        assert_eq!(p.fault_code, FaultCode::StrokeNotFollowing as u16);
        assert_eq!(p.permit, [0, 0, 1, 1]);
        assert_eq!(t, 641 + jam);
        // The evidence is when the stroke last moved: the ramp's start.
        assert!(fault.unwrap().evidence_ns <= 601 * MS, "{fault:?}");
        // A step of force that the stroke follows within the 20 ms is
        // tolerated (the wheelset takes a moment to turn).
        let mut s = Supervisor::new(SupervisorParams::default());
        for t in 0..700 {
            let f = if t < 600 { 0.0 } else { 2000.0 };
            let stroke = if t < 615 { 0.0 } else { 2e-3 };
            let p = step_actuator(&mut s, t, 0, f, stroke);
            assert_eq!(p.fault_code, 0, "t = {t}");
        }
    }

    /// A free stroke stands while the wheelset moves slowly towards a
    /// reference that has moved (a map offset at 40 km/h): the creep's yaw
    /// moment changes with the offset, and the force that holds the stroke
    /// falls with it. That is no jam. The same force change with the
    /// wheelset moving the other way (a jammed wheelset leaving its
    /// reference while the law pushes harder) is one, seen exactly when the
    /// whole change would be; so is the same fall with the offset swinging
    /// by millimetres at 3 Hz, as irregular rails swing a jammed wheelset,
    /// at any phase of the swing, within one swing period of that.
    #[test]
    fn a_stroke_that_stands_as_the_creep_asks_is_no_jam() {
        use std::f64::consts::PI;
        let k = SupervisorParams::default().jam_offset_force_n_per_m;
        // Actuator 1's force falls by 3 N per ms for 500 ms from 600 ms,
        // at a standing stroke; the offset moves `per_n` m per N of fall,
        // plus a swing of `amplitude` at 3 Hz from `phase`.
        let run = |p: &SupervisorParams, per_n: f64, amplitude: f64, phase: f64| {
            let mut s = Supervisor::new(p.clone());
            for t in 0..1600 {
                let fall = (t.clamp(600, 1100) - 600) as f64 * 3.0;
                let swing = amplitude * (2.0 * PI * 3.0 * t as f64 * 1e-3 + phase).sin();
                let y = 0.002 + fall * per_n + swing;
                if step_actuator_at(&mut s, t, 0, 3000.0 - fall, 0.005, y).fault_code != 0 {
                    return Some(t);
                }
            }
            None
        };
        let default = SupervisorParams::default();
        let whole = SupervisorParams {
            jam_offset_force_n_per_m: 0.0,
            ..default.clone()
        };
        // The wheelset moves by what the creep asks: no jam, where counting
        // the whole change finds one.
        assert_eq!(run(&default, -1.0 / k, 0.0, 0.0), None);
        let jam = run(&whole, -1.0 / k, 0.0, 0.0).expect("the whole change is a jam");
        // 400 N fallen after 134 ms, then `jam-ms`.
        assert_eq!(jam, 734 + default.jam_ms as u64);
        // Moving the other way explains none of it.
        assert_eq!(run(&default, 1.0 / k, 0.0, 0.0), Some(jam));
        // Swinging rails: every phase is seen within a period (333 ms) of
        // the whole change. Without the bound on the swing some are not.
        let unbounded = SupervisorParams {
            jam_offset_swing_m: 1.0,
            ..default.clone()
        };
        let phases = || (0..8).map(|i| i as f64 * PI / 4.0);
        for amplitude in [2.5e-3, 1e-3] {
            for phase in phases() {
                let seen = run(&default, 0.0, amplitude, phase);
                assert!(
                    seen.is_some_and(|t| t <= jam + 333),
                    "{amplitude} m at {phase} rad: {seen:?} against {jam}"
                );
            }
        }
        let missed = phases()
            .filter(|&phase| run(&unbounded, 0.0, 2.5e-3, phase).is_none())
            .count();
        assert!(missed > 0);
    }

    /// A stroke the law holds short of its end stop stands while its force
    /// moves (the loads on the wheelset change): with the command saying
    /// so and the stroke out at 27 mm, no jam; the same hold claimed at
    /// 10 mm, where no hold works, is not believed and the jam is caught;
    /// and a rod that stays locked once the hold lets go is caught then.
    #[test]
    fn a_held_stroke_pauses_the_jam_check_only_near_the_end_stop() {
        let run = |stroke: f64, held_until: u64| {
            let mut s = Supervisor::new(SupervisorParams::default());
            for t in 0..1400 {
                let f = if t < 600 {
                    10e3
                } else {
                    10e3 + (t - 600) as f64 * 10.0
                };
                let p = step_actuator_held(&mut s, t, 1, f, stroke, t < held_until);
                if p.fault_code != 0 {
                    return Some((t, p.fault_code));
                }
            }
            None
        };
        assert_eq!(run(0.027, 1400), None);
        let code = FaultCode::StrokeNotFollowing as u16;
        let jam = SupervisorParams::default().jam_ms as u64;
        assert_eq!(run(0.010, 1400), Some((641 + jam, code)));
        // Held to 1000 ms, the force still ramping, the stroke still not
        // moving: 400 N more by 1040 ms, the fault `jam-ms` later.
        assert_eq!(run(0.027, 1000), Some((1041 + jam, code)));
    }

    /// A demand held at 17 kN for a second, past the 15.5 kN saturation
    /// threshold: with the command saying the law holds that stroke short
    /// of its end stop and the stroke out at 27 mm, the law is at the
    /// mechanism's limit on purpose and nothing latches; claimed at 10 mm,
    /// the hold is not believed and `controller-saturated` latches after
    /// its 500 ms.
    #[test]
    fn a_held_stroke_pauses_the_saturation_check_only_near_the_end_stop() {
        // The stroke, and how far it moves per N (held: it stands).
        let run = |stroke: f64, compliance: f64| {
            let mut s = Supervisor::new(SupervisorParams::default());
            for t in 0..1600 {
                let f = if t < 600 { 10e3 } else { 17e3 };
                let at = stroke + (f - 10e3) * compliance;
                let p = step_actuator_held(&mut s, t, 1, f, at, true);
                if p.fault_code != 0 {
                    return Some((t, p.fault_code));
                }
            }
            None
        };
        assert_eq!(run(0.027, 0.0), None);
        // A free mechanism, 1 mm per kN.
        let (t, code) = run(0.010, 1e-6).expect("saturation caught");
        assert_eq!(code, FaultCode::ControllerSaturated as u16);
        assert_eq!(t, 1100);
    }

    #[test]
    fn an_oscillation_through_the_limit_is_caught_and_brief_excursions_are_not() {
        let step = |s: &mut Supervisor, t: u64, force: f64| {
            let mut c = ControlCommand::default();
            c.force_n[0] = force;
            s.step(
                t * MS,
                &Inputs {
                    frame: Some(frame(t * MS)),
                    command: Some(c),
                    ..Inputs::default()
                },
            )
        };
        // A 38 Hz oscillation (26 ms period) half the time at ±16 kN.
        let osc = |t: u64| if (t % 26) < 13 { 16e3 } else { -2e3 };
        let mut s = Supervisor::new(SupervisorParams::default());
        for t in 0..600 {
            step(&mut s, t, 0.0);
        }
        let caught = (600..5000).find(|&t| step(&mut s, t, osc(t)).fault_code != 0);
        let t = caught.expect("the oscillation is caught");
        assert!(t < 600 + 2100, "caught after {} ms", t - 600);
        // 20 ms at the limit every second: never a saturation. (Its edges,
        // 11 kN from one command to the next and back, are no healthy
        // law's: the step and oscillation checks are set aside here.)
        let mut s = Supervisor::new(SupervisorParams {
            oscillation_force_n: 1e6,
            ..SupervisorParams::default()
        });
        for t in 0..20_000 {
            let f = if t > 600 && t % 1000 < 20 { 16e3 } else { 5e3 };
            assert_eq!(step(&mut s, t, f).fault_code, 0, "t = {t}");
        }
    }

    #[test]
    fn offsets_beyond_the_flangeway_and_disagreeing_channels_are_faults() {
        let mut s = Supervisor::new(SupervisorParams::default());
        run(&mut s, 0, 600, |t| Some(frame(t)));
        let p = run(&mut s, 600, 601, |t| {
            let mut f = frame(t);
            f.offset_a_m[0] = 0.0110;
            f.offset_b_m[0] = 0.0110;
            Some(f)
        });
        assert_eq!(p.fault_code, FaultCode::OffsetBeyondFlangeway as u16);
        assert_eq!(p.permit, [0, 0, 1, 1]);

        let mut s = Supervisor::new(SupervisorParams::default());
        run(&mut s, 0, 590, |t| Some(frame(t)));
        // Channel A drifts away from B at 0.1 mm per ms (a plausible rate),
        // 1.1 mm apart at 601 ms.
        let bad = |t: u64| {
            let mut f = frame(t);
            let d = (t / MS).saturating_sub(590) as f64 * 0.1e-3;
            f.offset_a_m[3] = f.offset_b_m[3] + d;
            Some(f)
        };
        let p = run(&mut s, 590, 601, bad);
        assert_eq!(Mode::from_u8(p.mode), Mode::Active);
        // Two frames of disagreement are tolerated, the third is a fault.
        let p = run(&mut s, 601, 603, bad);
        assert_eq!(Mode::from_u8(p.mode), Mode::Active);
        let p = run(&mut s, 603, 604, bad);
        assert_eq!(p.fault_code, FaultCode::ChannelDisagreement as u16);
        assert_eq!(p.fault_source, source::wheelset(3));
        assert_eq!(p.permit, [1, 1, 0, 0]);
    }

    #[test]
    fn silence_counts_in_steps_so_a_stall_of_the_whole_machine_is_not_a_fault() {
        let mut s = Supervisor::new(SupervisorParams::default());
        run(&mut s, 0, 600, |t| Some(frame(t)));
        // The clock jumps 50 ms between two steps (every process was
        // frozen, the sensors too: their numbering goes on), and the next
        // frame is there: no fault.
        let p = run(&mut s, 650, 700, |t| {
            let mut f = frame(t);
            f.header.seq -= 50;
            Some(f)
        });
        assert_eq!(Mode::from_u8(p.mode), Mode::Active);
        assert_eq!(s.faults().count(), 0);
    }

    #[test]
    fn a_silent_controller_or_actuator_is_a_fault_once_it_has_spoken() {
        let with = |t: u64, cmd: bool, act: bool| Inputs {
            frame: Some(frame(t * MS)),
            command: cmd.then(ControlCommand::default),
            actuators: act.then(ActuatorState::default),
            ..Inputs::default()
        };
        // Never heard of: no check (the controller may start last).
        let mut s = Supervisor::new(SupervisorParams::default());
        for t in 0..700 {
            s.step(t * MS, &with(t, false, true));
        }
        assert_eq!(s.mode(), Mode::Active);
        // Heard of, then silent beyond 15 steps: latched, whole car.
        for t in 700..710 {
            s.step(t * MS, &with(t, true, true));
        }
        let mut p = Permit::default();
        for t in 710..726 {
            p = s.step(t * MS, &with(t, false, true));
        }
        assert_eq!(Mode::from_u8(p.mode), Mode::Latched);
        assert_eq!(p.permit, [0; 4]);
        assert_eq!(p.fault_code, FaultCode::CommandStale as u16);
        assert_eq!(p.fault_source, source::node(NodeKind::Controller));
        let f = s.faults().next().unwrap();
        assert_eq!(f.detected_ns, 725 * MS);
        assert_eq!(f.evidence_ns, 709 * MS, "the last step with a command");
    }

    #[test]
    fn an_ended_node_latches_and_the_orderly_stop_withdraws_without_a_fault() {
        let mut s = Supervisor::new(SupervisorParams::default());
        run(&mut s, 0, 600, |t| Some(frame(t)));
        let stop = Inputs {
            frame: Some(frame(600 * MS)),
            withdraw: true,
            ..Inputs::default()
        };
        let p = s.step(600 * MS, &stop);
        assert_eq!((Mode::from_u8(p.mode), p.permit), (Mode::Passive, [0; 4]));
        assert_eq!(s.faults().count(), 0, "a stop is not a fault");

        let mut s = Supervisor::new(SupervisorParams::default());
        run(&mut s, 0, 600, |t| Some(frame(t)));
        let dead = Inputs {
            frame: Some(frame(600 * MS)),
            ended: NodeKind::Sensors.bit(),
            ..Inputs::default()
        };
        let p = s.step(600 * MS, &dead);
        assert_eq!(Mode::from_u8(p.mode), Mode::Latched);
        assert_eq!(p.fault_code, FaultCode::NodeDead as u16);
        assert_eq!(p.fault_source, source::node(NodeKind::Sensors));
        // Reported once, not every step.
        s.step(601 * MS, &dead);
        assert_eq!(s.faults().count(), 1);
    }

    fn live(t_ms: u64) -> SensorFrame {
        frame(t_ms * MS)
    }

    fn first_fault(
        s: &mut Supervisor,
        from: u64,
        to: u64,
        f: impl Fn(u64) -> SensorFrame,
    ) -> Option<Fault> {
        run(s, from, to, |t| Some(f(t / MS)));
        s.faults().next().copied()
    }

    #[test]
    fn healthy_noisy_data_trips_none_of_the_plausibility_checks() {
        let mut s = Supervisor::new(SupervisorParams::default());
        assert_eq!(first_fault(&mut s, 0, 5000, live), None);
        assert_eq!(s.mode(), Mode::Active);
    }

    #[test]
    fn a_jump_no_wheelset_can_make_is_caught_in_one_sample() {
        let mut s = Supervisor::new(SupervisorParams::default());
        let f = first_fault(&mut s, 0, 700, |t| {
            let mut f = live(t);
            if t >= 600 {
                // 1 mm in 1 ms is 1 m/s.
                f.offset_a_m[1] += 1e-3;
            }
            f
        })
        .unwrap();
        assert_eq!(
            (f.code, f.source),
            (FaultCode::RateImplausible, source::channel_a(1))
        );
        assert_eq!(f.detected_ns, 600 * MS);
    }

    #[test]
    fn a_channel_that_stops_changing_is_stuck_after_its_interval() {
        let mut s = Supervisor::new(SupervisorParams::default());
        let f = first_fault(&mut s, 0, 800, |t| {
            let mut f = live(t);
            if t >= 600 {
                f.offset_b_m[3] = live(600).offset_b_m[3];
            }
            f
        })
        .unwrap();
        assert_eq!(
            (f.code, f.source),
            (FaultCode::ChannelStuck, source::channel_b(3))
        );
        assert_eq!(f.detected_ns, 650 * MS, "50 ms without change");
    }

    /// Regression (a launch campaign on a loaded VM): the sensors and the
    /// supervisor stalled together for 85 ms; the first sample after the
    /// stall happened to repeat one channel's quantised value, and the
    /// stuck check counted the whole 85 ms as unchanged and latched
    /// `channel-stuck`. One comparison is now one sample interval of
    /// evidence at most; a channel that really stops still latches after
    /// its 50 ms.
    #[test]
    fn a_stall_is_not_evidence_that_a_channel_is_stuck() {
        let mut s = Supervisor::new(SupervisorParams::default());
        let step = |s: &mut Supervisor, t: u64, f: SensorFrame| {
            s.step(
                t * MS,
                &Inputs {
                    frame: Some(f),
                    ..Inputs::default()
                },
            );
        };
        for t in 0..=600 {
            step(&mut s, t, live(t));
        }
        // Nothing runs from 601 to 684 ms (the sensors neither: their
        // sequence goes on from 601); then a sample whose channel B of
        // wheelset 4 equals the last one before the stall.
        let after = |t: u64| {
            let mut f = live(t);
            f.header.seq = t - 84;
            f
        };
        let mut f = after(685);
        f.offset_b_m[3] = live(600).offset_b_m[3];
        step(&mut s, 685, f);
        for t in 686..1200 {
            step(&mut s, t, after(t));
        }
        assert_eq!(s.faults().next(), None);
        assert_eq!(s.mode(), Mode::Active);
        // The same supervisor still sees a channel that really stops.
        let f = first_fault(&mut s, 1200, 1400, |t| {
            let mut f = after(t);
            f.offset_b_m[3] = live(1200).offset_b_m[3];
            f
        })
        .unwrap();
        assert_eq!(f.code, FaultCode::ChannelStuck);
        assert_eq!(f.detected_ns, 1250 * MS);
    }

    #[test]
    fn gyros_that_disagree_or_report_an_impossible_rate_are_faults() {
        // A 0.1 rad/s step on one gyro: the 0.1 s low-pass of the difference
        // crosses 0.07 rad/s after 0.1 s ln(1 / 0.3) = 120 ms, then the
        // 20 ms (the first sample over counts from the one before).
        let mut s = Supervisor::new(SupervisorParams::default());
        let f = first_fault(&mut s, 0, 900, |t| {
            let mut f = live(t);
            if t >= 600 {
                f.bogie_yaw_rate_radps[0] += 0.1;
            }
            f
        })
        .unwrap();
        assert_eq!(
            (f.code, f.source),
            (FaultCode::GyroInconsistent, source::VEHICLE)
        );
        assert_eq!(f.detected_ns, (600 + 120 + 20) * MS);
        // A difference held just below the threshold is none.
        let mut s = Supervisor::new(SupervisorParams::default());
        let f = first_fault(&mut s, 0, 2000, |t| {
            let mut f = live(t);
            if t >= 600 {
                f.bogie_yaw_rate_radps[0] += 0.069;
            }
            f
        });
        assert_eq!(f, None);
        let mut s = Supervisor::new(SupervisorParams::default());
        let f = first_fault(&mut s, 0, 700, |t| {
            let mut f = live(t);
            if t >= 600 {
                // 20.8 m/s on a 50 m radius is 0.42 rad/s.
                f.bogie_yaw_rate_radps[1] = -0.6;
            }
            f
        })
        .unwrap();
        assert_eq!(
            (f.code, f.source),
            (FaultCode::GyroInconsistent, source::gyro(1))
        );
        assert_eq!(f.detected_ns, 600 * MS);
    }

    /// One step at `t` ms with frame `f` and a command steering both bogies
    /// by `curvature_1pm` from `source`.
    fn step_steering_by(
        s: &mut Supervisor,
        t: u64,
        f: SensorFrame,
        (curvature_1pm, source): (f64, u8),
    ) {
        let c = ControlCommand {
            header: Header {
                seq: t + 1,
                stamp_ns: t * MS,
                origin_ns: t * MS,
            },
            frame_seq: f.header.seq,
            curvature_1pm: [curvature_1pm; 2],
            curvature_source: source,
            ..ControlCommand::default()
        };
        s.step(
            t * MS,
            &Inputs {
                frame: Some(f),
                command: Some(c),
                ..Inputs::default()
            },
        );
    }

    /// A `fused` command whose map curvature leaves the bogies' yaw rate
    /// over speed by more than 5e-4 1/m (after the low-pass over 10 m of
    /// track, 0.48 s at 20.8 m/s) for 50 ms latches the car; the same command from the unchecked map, or the
    /// same disagreement below the check's speed, or before the check has
    /// run 500 ms past arming, does not.
    #[test]
    fn a_map_curvature_the_gyros_do_not_see_is_a_fault_when_fused() {
        let run_with_from = |source: u8, speed_mps: f64, error_1pm: f64, from_ms: u64| {
            let mut s = Supervisor::new(SupervisorParams::default());
            for t in 0..3000u64 {
                let mut f = frame(t * MS);
                f.speed_mps = speed_mps;
                // The frame's own noise (a few 1e-5 rad/s) on -V/R.
                for w in &mut f.bogie_yaw_rate_radps {
                    *w += 0.07 - speed_mps / 300.0;
                }
                let error = if t >= from_ms { error_1pm } else { 0.0 };
                step_steering_by(&mut s, t, f, (1.0 / 300.0 + error, source));
            }
            let first = s.faults().next().copied();
            first
        };
        let run_with = |source: u8, speed_mps: f64, error_1pm: f64| {
            run_with_from(source, speed_mps, error_1pm, 1000)
        };
        use rt_core::msg::curvature_source::{FUSED, MAP};
        assert_eq!(run_with(FUSED, 20.8, 4.9e-4), None);
        let f = run_with(FUSED, 20.8, 1e-3).expect("a fault");
        assert_eq!(
            (f.code, f.source),
            (FaultCode::CurvatureDisagreement, source::VEHICLE)
        );
        // The low-pass crosses half the step after 10 m / 20.8 m/s ln 2 =
        // 333 ms, then the 50 ms; the frames' noise (a few 1e-5 rad/s, so
        // twice the curvature at half the speed) moves the crossing by up to
        // 2 % of the filter's delay.
        let near = |ns: u64, delay_ms: u64| {
            let want = (1000 + delay_ms + 50) * MS;
            (ns as f64 - want as f64).abs() <= 0.02 * (delay_ms * MS) as f64
        };
        assert!(near(f.detected_ns, 333), "{f:?}");
        // Half the speed: the same 10 m take twice as long.
        let f = run_with(FUSED, 10.4, 1e-3).expect("a fault");
        assert!(near(f.detected_ns, 666), "{f:?}");
        assert_eq!(run_with(MAP, 20.8, 1e-3), None);
        assert_eq!(run_with(FUSED, 4.0, 1e-3), None);
        // Armed at 500 ms, checked from 1000 ms: a disagreement from the
        // start is seen then (its filter long settled), 50 ms on.
        let f = run_with_from(FUSED, 20.8, 1e-3, 0).expect("a fault");
        assert_eq!(f.detected_ns, 1050 * MS);
    }

    /// After a fault withdraws one bogie the other steers on by the map,
    /// and the map check resumes `curvature-check-after-ms` (500 ms) after
    /// that fault: a map error from before then is seen at 50 ms past it,
    /// one from later as on a car with both bogies steering. With both
    /// bogies withdrawn nothing steers by the map, and the check rests.
    #[test]
    fn the_map_check_goes_on_for_the_bogie_that_still_steers() {
        // Channel A of `nan_on` goes NaN at 1200 ms (None: no such fault);
        // the map leaves the gyros by 1e-3 1/m from `error_from_ms`.
        let run = |nan_on: Option<usize>, error_from_ms: u64| {
            let mut s = Supervisor::new(SupervisorParams::default());
            for t in 0..4000u64 {
                let mut f = frame(t * MS);
                for w in &mut f.bogie_yaw_rate_radps {
                    *w += 0.07 - 20.8 / 300.0;
                }
                if let (Some(w), 1200) = (nan_on, t) {
                    f.offset_a_m[w] = f64::NAN;
                }
                let error = if t >= error_from_ms { 1e-3 } else { 0.0 };
                let fused = rt_core::msg::curvature_source::FUSED;
                step_steering_by(&mut s, t, f, (1.0 / 300.0 + error, fused));
            }
            let found: Vec<_> = s.faults().map(|f| (f.code, f.detected_ns / MS)).collect();
            found
        };
        let nan = (FaultCode::NonFinite, 1200);
        let map = FaultCode::CurvatureDisagreement;
        // The low-pass's 333 ms and the 50 ms, within the frames' noise
        // (as above).
        let late = |ms: u64, from: u64| ms.abs_diff(from + 383) <= 7;
        // Wheelset 1's channel withdraws bogie 1; bogie 2 steers on.
        assert_eq!(run(Some(0), 1300), [nan, (map, 1750)]);
        let found = run(Some(0), 2500);
        assert!(found.len() == 2 && found[0] == nan, "{found:?}");
        assert!(found[1].0 == map && late(found[1].1, 2500), "{found:?}");
        // Wheelset 4's, bogie 2; bogie 1 steers on.
        assert_eq!(run(Some(3), 1300), [nan, (map, 1750)]);
        // No fault but the map's.
        let found = run(None, 2500);
        assert!(
            found.len() == 1 && found[0].0 == map && late(found[0].1, 2500),
            "{found:?}"
        );
    }

    #[test]
    fn lost_frames_beyond_the_gap_limit_are_a_fault() {
        let mut s = Supervisor::new(SupervisorParams::default());
        let f = first_fault(&mut s, 0, 700, |t| {
            let mut f = live(t);
            if t >= 600 {
                f.header.seq += 11;
            }
            f
        })
        .unwrap();
        assert_eq!(
            (f.code, f.source),
            (FaultCode::SequenceGap, source::VEHICLE)
        );
        let mut s = Supervisor::new(SupervisorParams::default());
        assert_eq!(
            first_fault(&mut s, 0, 700, |t| {
                let mut f = live(t);
                if t >= 600 {
                    f.header.seq += 10;
                }
                f
            }),
            None,
            "ten lost at once are within the limit"
        );
    }

    #[test]
    fn an_actuator_whose_force_does_not_follow_its_command_is_a_fault() {
        // Actuator 3's force falls short of its command by `lost` from
        // 600 ms.
        let first_fault = |lost: f64| {
            let mut s = Supervisor::new(SupervisorParams::default());
            let mut p = Permit::default();
            for t in 0..700u64 {
                let c = ControlCommand {
                    force_n: [5e3; 4],
                    ..ControlCommand::default()
                };
                let mut a = ActuatorState {
                    enabled: [1; 4],
                    force_n: [5e3; 4],
                    ..ActuatorState::default()
                };
                if t >= 600 {
                    a.force_n[2] = 5e3 - lost;
                }
                p = s.step(
                    t * MS,
                    &Inputs {
                        frame: Some(live(t)),
                        command: Some(c),
                        actuators: Some(a),
                        ..Inputs::default()
                    },
                );
            }
            let first = s.faults().next().copied().unwrap();
            (first, p)
        };
        // 3 kN short: beyond 2 kN for 30 ms.
        let (f, p) = first_fault(3e3);
        assert_eq!(
            (f.code, f.source),
            (FaultCode::ActuatorNotFollowing, source::wheelset(2))
        );
        assert_eq!(f.detected_ns, 630 * MS);
        assert_eq!(p.permit, [1, 1, 0, 0], "its bogie only");
        // All of it lost: beyond 4 kN for 3 ms.
        let (f, _) = first_fault(5e3);
        assert_eq!(f.code, FaultCode::ActuatorNotFollowing);
        assert_eq!(f.detected_ns, 603 * MS);
    }

    /// A supervisor armed on live frames with every actuator following
    /// 5 kN, then stepped from 600 ms with `at(t)`'s command, its
    /// monitor's forces, the state and the model's forces.
    fn run_commands(
        p: SupervisorParams,
        to_ms: u64,
        at: impl Fn(
            u64,
        ) -> (
            ControlCommand,
            Option<[f64; 4]>,
            ActuatorState,
            Option<[f64; 4]>,
        ),
    ) -> (Supervisor, Permit) {
        let mut s = Supervisor::new(p);
        let mut permit = Permit::default();
        for t in 0..to_ms {
            let (mut c, expected, a, model) = at(t);
            c.header.seq = t + 1;
            c.header.stamp_ns = t * MS;
            permit = s.step(
                t * MS,
                &Inputs {
                    frame: Some(live(t)),
                    command: Some(c),
                    expected_force_n: expected,
                    actuators: Some(a),
                    expected_state_force_n: model,
                    ..Inputs::default()
                },
            );
        }
        (s, permit)
    }

    /// A command of `f`, and drives following it on free mechanisms
    /// (their strokes yield, 1 mm per kN).
    fn following(f: [f64; 4]) -> (ControlCommand, ActuatorState) {
        (
            ControlCommand {
                force_n: f,
                ..ControlCommand::default()
            },
            ActuatorState {
                enabled: [1; 4],
                force_n: f,
                stroke_m: f.map(|f| f * 1e-6),
                ..ActuatorState::default()
            },
        )
    }

    #[test]
    fn a_command_its_monitor_did_not_compute_withdraws_the_whole_car_at_once() {
        let healthy = [5e3; 4];
        // The monitor's answer within its tolerance, or none at all,
        // is no fault.
        let (s, p) = run_commands(SupervisorParams::default(), 900, |t| {
            let (c, a) = following(healthy);
            let e = match t {
                0..=599 => Some(healthy),
                600..=699 => Some([5.4e3, 5e3, 5e3, 4.6e3]),
                _ => None,
            };
            (c, e, a, Some(healthy))
        });
        assert_eq!(s.faults().count(), 0);
        assert_eq!(p.permit, [1; 4]);
        // Wheelset 4's command with the wrong sign: the first command.
        let (s, p) = run_commands(SupervisorParams::default(), 700, |t| {
            let (c, a) = following(healthy);
            let e = if t >= 600 {
                [5e3, 5e3, 5e3, -5e3]
            } else {
                healthy
            };
            (c, Some(e), a, Some(healthy))
        });
        let f = s.faults().next().copied().unwrap();
        assert_eq!(
            (f.code, f.source),
            (FaultCode::CommandDisagreement, source::VEHICLE)
        );
        assert_eq!(f.detected_ns, 600 * MS);
        assert_eq!(p.permit, [0; 4], "the whole car");
        // Switched off, it compares nothing.
        let off = SupervisorParams {
            command_monitor: false,
            ..SupervisorParams::default()
        };
        let (s, _) = run_commands(off, 700, |t| {
            let (c, a) = following(healthy);
            let e = if t >= 600 { [0.0; 4] } else { healthy };
            (c, Some(e), a, Some(healthy))
        });
        assert_eq!(s.faults().count(), 0);
    }

    #[test]
    fn a_drive_that_leaves_its_model_is_caught_in_one_sample() {
        let healthy = [5e3; 4];
        let (s, p) = run_commands(SupervisorParams::default(), 700, |t| {
            let (c, mut a) = following(healthy);
            if t >= 600 {
                // Running away at its rate limit, 2 kN per millisecond.
                a.force_n[1] = 5e3 + 2e3 * (t - 599) as f64;
            }
            (c, Some(healthy), a, Some(healthy))
        });
        let f = s.faults().next().copied().unwrap();
        assert_eq!(
            (f.code, f.source),
            (FaultCode::ActuatorNotFollowing, source::wheelset(1))
        );
        assert_eq!(f.detected_ns, 600 * MS, "the first state 2 kN off");
        assert_eq!(p.permit, [0, 0, 1, 1], "its bogie");
        // Without the model (a drive behind an I/O link) the plain follow
        // checks take their time: 4 kN off for 3 ms.
        let no_model = SupervisorParams {
            follow_model: false,
            ..SupervisorParams::default()
        };
        let (s, _) = run_commands(no_model, 700, |t| {
            let (c, mut a) = following(healthy);
            if t >= 600 {
                a.force_n[1] = 5e3 + 2e3 * (t - 599) as f64;
            }
            (c, None, a, None)
        });
        let f = s.faults().next().copied().unwrap();
        assert_eq!(f.code, FaultCode::ActuatorNotFollowing);
        assert_eq!(f.detected_ns, 605 * MS, "4 kN off from 602 ms, held 3 ms");
    }

    #[test]
    fn a_step_no_law_makes_or_a_swing_at_the_bogie_modes_is_a_fault() {
        // A healthy law ramps (1 kN in 100 ms) and starts softly; an
        // output inverted under 5 kN steps by 10 kN.
        let (s, _) = run_commands(SupervisorParams::default(), 700, |t| {
            let f = 5e3 + 10.0 * t as f64;
            let f = if t >= 650 { -f } else { f };
            let (c, a) = following([f; 4]);
            (c, None, a, None)
        });
        let f = s.faults().next().copied().unwrap();
        assert_eq!(
            (f.code, f.source),
            (FaultCode::CommandJump, source::VEHICLE)
        );
        assert_eq!(f.detected_ns, 650 * MS);
        // A limit cycle at 30 Hz through the force limit: its swing passes
        // 4 kN within a few milliseconds, turns back after half a period
        // (17 ms), and is held 5 ms.
        let swing = |hz: f64, amplitude_n: f64| {
            move |t: u64| {
                let x = if t >= 600 {
                    amplitude_n * (std::f64::consts::TAU * hz * (t - 600) as f64 * 1e-3).sin()
                } else {
                    0.0
                };
                let (c, a) = following([5e3 + x, 5e3, 5e3, 5e3]);
                (c, None, a, None)
            }
        };
        let (s, _) = run_commands(SupervisorParams::default(), 700, swing(30.0, 20e3));
        let f = s.faults().next().copied().unwrap();
        assert_eq!(
            (f.code, f.source),
            (FaultCode::CommandOscillating, source::VEHICLE)
        );
        let after_ms = f.detected_ns / MS - 600;
        assert!((17..=30).contains(&after_ms), "after {after_ms} ms");
        // A swing at 0.5 Hz is steering, not a limit cycle.
        let (s, _) = run_commands(SupervisorParams::default(), 3000, swing(0.5, 8e3));
        assert_eq!(s.faults().count(), 0);
    }

    #[test]
    fn auto_rearm_is_off_by_default_and_when_configured_waits_for_quiet_data() {
        let nan_between = |t: u64| {
            let mut f = live(t);
            if (600..1100).contains(&t) {
                f.offset_a_m[0] = f64::NAN;
            }
            f
        };
        let mut s = Supervisor::new(SupervisorParams::default());
        run(&mut s, 0, 5000, |t| Some(nan_between(t / MS)));
        assert_eq!(
            s.mode(),
            Mode::Latched,
            "off by default: only a reset re-arms"
        );

        let p = SupervisorParams {
            auto_rearm_s: 1.0,
            ..SupervisorParams::default()
        };
        let mut s = Supervisor::new(p);
        // The NaN ends at 1100 ms; a second of quiet data, then the
        // healthy interval of 500 ms.
        let q = run(&mut s, 0, 2099, |t| Some(nan_between(t / MS)));
        assert_eq!(Mode::from_u8(q.mode), Mode::Latched);
        let q = run(&mut s, 2099, 2101, |t| Some(nan_between(t / MS)));
        assert_eq!(Mode::from_u8(q.mode), Mode::Arming);
        let q = run(&mut s, 2101, 2700, |t| Some(nan_between(t / MS)));
        assert_eq!((Mode::from_u8(q.mode), q.permit), (Mode::Active, [1; 4]));
        assert_eq!(s.faults().count(), 1);
    }

    /// Regression: a fault that persists (here the controller's commands
    /// stop for good at 1 s) failed its check every step, but the latch
    /// logged nothing new for a bogie already blocked, so the quiet timer
    /// ran on the healthy frames and `auto-rearm-s` reset and re-latched
    /// the supervisor every 1.0 s for as long as the fault lasted. It now
    /// stays latched with one fault until the commands come back, then
    /// re-arms after a quiet second and the healthy interval.
    #[test]
    fn auto_rearm_waits_while_a_fault_persists() {
        use std::collections::BTreeSet;
        let p = SupervisorParams {
            auto_rearm_s: 1.0,
            ..SupervisorParams::default()
        };
        let timeout_ms = p.command_timeout_ms;
        let mut s = Supervisor::new(p);
        let commands_until = |s: &mut Supervisor, from: u64, to: u64, stop_ms: u64| {
            let mut q = Permit::default();
            let mut modes = BTreeSet::new();
            for t in from..to {
                q = s.step(
                    t * MS,
                    &Inputs {
                        frame: Some(live(t)),
                        command: (t < stop_ms).then(ControlCommand::default),
                        ..Inputs::default()
                    },
                );
                modes.insert(q.mode);
            }
            (q, modes)
        };
        let (q, _) = commands_until(&mut s, 0, 1000, u64::MAX);
        assert_eq!(Mode::from_u8(q.mode), Mode::Active);
        // The commands stop at 1000 ms and stay away for 5 s.
        let (q, modes) = commands_until(&mut s, 1000, 6000, 1000);
        assert_eq!(Mode::from_u8(q.mode), Mode::Latched);
        assert!(
            !modes.contains(&(Mode::Passive as u8)) && !modes.contains(&(Mode::Arming as u8)),
            "no reset while the fault persists: {modes:?}"
        );
        assert_eq!(
            s.faults().count(),
            1,
            "{:?}",
            s.faults().collect::<Vec<_>>()
        );
        let f = s.faults().next().unwrap();
        assert_eq!(f.code, FaultCode::CommandStale);
        assert!(f.detected_ns > 1000 * MS + (timeout_ms * 1e6) as u64 - MS);
        // Back at 6000 ms: a quiet second, then the healthy interval.
        let (q, _) = commands_until(&mut s, 6000, 6990, u64::MAX);
        assert_eq!(Mode::from_u8(q.mode), Mode::Latched);
        let (q, _) = commands_until(&mut s, 6990, 7700, u64::MAX);
        assert_eq!((Mode::from_u8(q.mode), q.permit), (Mode::Active, [1; 4]));
        assert_eq!(s.faults().count(), 1);
    }

    #[test]
    fn a_reset_of_a_supervisor_that_is_not_latched_changes_nothing() {
        let mut s = Supervisor::new(SupervisorParams::default());
        let q = run(&mut s, 0, 200, |t| Some(live(t / MS)));
        assert_eq!(Mode::from_u8(q.mode), Mode::Arming);
        s.reset();
        // The healthy interval it had begun still counts: active at 500 ms
        // as without the reset.
        let q = run(&mut s, 200, 501, |t| Some(live(t / MS)));
        assert_eq!((Mode::from_u8(q.mode), q.permit), (Mode::Active, [1; 4]));
        s.reset();
        let q = run(&mut s, 501, 600, |t| Some(live(t / MS)));
        assert_eq!((Mode::from_u8(q.mode), q.permit), (Mode::Active, [1; 4]));
        assert_eq!(s.faults().count(), 0);
    }
}
