//! `railsteer replay`: the controller and the supervisor rerun, tick by
//! tick, on the sensor frames of a recording, and how their outputs differ
//! from the recorded ones.
//!
//! The controller gets, for each recorded command, exactly the inputs the
//! recorded controller had: the frame, permit and actuator state that the
//! command names (`frame_seq`, `permit_seq`, `state_seq`). With nothing
//! changed it reproduces every command bit for bit, whichever runtime
//! recorded it; with a changed config (`--config`) the report shows what
//! the change does. The supervisor is stepped at the recorded
//! supervisor's step times (its permits' stamps), from when every node was
//! up, on the frames, commands and actuator states stamped since its last
//! step, and its faults are set against the recorded permits'.

use rt_core::msg::{ActuatorState, ControlCommand, Mode, Permit, SensorFrame, WHEELSETS};
use rt_core::node::Node;
use rt_core::port::{Publisher, Subscriber};
use serde::Serialize;
use stack::config::Config;
use stack::graph::{self, LocalTransport, Transport};
use stack::recording::Tape;
use std::collections::HashMap;
use supervisor::{Inputs, Supervisor};

/// A fault, as a replay reports it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ReplayFault {
    /// The fault code's name.
    pub code: String,
    /// What it blames.
    pub target: String,
    /// When (run clock, s).
    pub at_s: f64,
}

/// The supervisor's side of a replay.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SupervisorReplay {
    /// Faults in the recorded permits (each change of fault code).
    pub recorded_faults: Vec<ReplayFault>,
    /// Faults the replayed supervisor latched.
    pub replayed_faults: Vec<ReplayFault>,
    /// The recorded supervisor's last mode.
    pub recorded_final_mode: String,
    /// The replayed supervisor's last mode.
    pub replayed_final_mode: String,
}

/// What a replay found.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ReplayReport {
    /// Commands in the recording.
    pub commands_recorded: usize,
    /// Commands the controller recomputed (those whose inputs are all in
    /// the recording).
    pub commands_replayed: usize,
    /// Recomputed commands equal, bit for bit, to the recorded ones.
    pub identical: usize,
    /// Commands whose frame, permit or state is not in the recording.
    pub missing_inputs: usize,
    /// Largest |replayed - recorded| force demand, per wheelset.
    pub max_force_diff_n: [f64; WHEELSETS],
    /// Largest |replayed - recorded| reference offset, per wheelset.
    pub max_reference_diff_m: [f64; WHEELSETS],
    /// Run-clock time of the first command that differs.
    pub first_difference_s: Option<f64>,
    /// Frames replayed to the supervisor.
    pub frames: usize,
    /// The supervisor's side.
    pub supervisor: SupervisorReplay,
    /// Where a truncated recording ends, if it does.
    pub truncated: Option<String>,
}

impl ReplayReport {
    /// Every recomputed command equals its recording, and none is missing.
    pub fn identical_commands(&self) -> bool {
        self.commands_replayed == self.commands_recorded && self.identical == self.commands_replayed
    }
}

/// Reruns the controller and supervisor of `cfg` on `tape`.
pub fn replay(cfg: &Config, tape: &Tape) -> ReplayReport {
    let frames: HashMap<u64, &SensorFrame> =
        tape.frames.iter().map(|f| (f.header.seq, f)).collect();
    let permits: HashMap<u64, &Permit> = tape.permits.iter().map(|p| (p.header.seq, p)).collect();
    let states: HashMap<u64, &ActuatorState> =
        tape.states.iter().map(|s| (s.header.seq, s)).collect();

    // The controller, on exactly the inputs each recorded command names:
    // the graph's controller, on in-process topics this replay feeds.
    let mut x = LocalTransport::new(None);
    let wired = "the replay's graph has one publisher per topic";
    let mut controller = graph::controller(cfg, &mut x).expect(wired);
    let mut frame_tx = x.publisher::<SensorFrame>().expect(wired);
    let mut permit_tx = x.publisher::<Permit>().expect(wired);
    let mut state_tx = x.publisher::<ActuatorState>().expect(wired);
    let mut command_rx = x.subscriber::<ControlCommand>().expect(wired);
    let mut report = ReplayReport {
        commands_recorded: tape.commands.len(),
        commands_replayed: 0,
        identical: 0,
        missing_inputs: 0,
        max_force_diff_n: [0.0; WHEELSETS],
        max_reference_diff_m: [0.0; WHEELSETS],
        first_difference_s: None,
        frames: tape.frames.len(),
        supervisor: replay_supervisor(cfg, tape),
        truncated: tape.truncated.clone(),
    };
    for c in &tape.commands {
        let frame = frames.get(&c.frame_seq);
        let permit = (c.permit_seq != 0).then(|| permits.get(&c.permit_seq));
        let state = (c.state_seq != 0).then(|| states.get(&c.state_seq));
        let (Some(frame), Some(permit), Some(state)) = (
            frame,
            permit.map_or(Some(None), |p| p.map(Some)),
            state.map_or(Some(None), |s| s.map(Some)),
        ) else {
            report.missing_inputs += 1;
            continue;
        };
        if let Some(p) = permit {
            let _ = permit_tx.send(p);
        }
        if let Some(s) = state {
            let _ = state_tx.send(s);
        }
        let _ = frame_tx.send(frame);
        controller.step(c.header.stamp_ns);
        let Some(out) = command_rx.latest() else {
            report.missing_inputs += 1;
            continue;
        };
        report.commands_replayed += 1;
        let same = CommandDifference::of(&out, c).widen(
            &mut report.max_reference_diff_m,
            &mut report.max_force_diff_n,
        );
        if same {
            report.identical += 1;
        } else if report.first_difference_s.is_none() {
            report.first_difference_s = Some(c.header.stamp_ns as f64 * 1e-9);
        }
    }
    report
}

/// How two commands differ, per wheelset.
pub struct CommandDifference {
    /// |a - b| of the reference offsets, m.
    pub reference_m: [f64; WHEELSETS],
    /// |a - b| of the force demands, N.
    pub force_n: [f64; WHEELSETS],
    /// Equal bit for bit in every force and reference.
    pub identical: bool,
}

impl CommandDifference {
    /// How `a` differs from `b`.
    pub fn of(a: &ControlCommand, b: &ControlCommand) -> Self {
        let mut d = Self {
            reference_m: [0.0; WHEELSETS],
            force_n: [0.0; WHEELSETS],
            identical: true,
        };
        for w in 0..WHEELSETS {
            d.reference_m[w] = (a.reference_m[w] - b.reference_m[w]).abs();
            d.force_n[w] = (a.force_n[w] - b.force_n[w]).abs();
            d.identical &= a.force_n[w].to_bits() == b.force_n[w].to_bits()
                && a.reference_m[w].to_bits() == b.reference_m[w].to_bits();
        }
        d
    }

    /// Raises the running maxima to this difference; returns whether the
    /// commands were identical.
    pub fn widen(
        &self,
        max_reference_m: &mut [f64; WHEELSETS],
        max_force_n: &mut [f64; WHEELSETS],
    ) -> bool {
        for w in 0..WHEELSETS {
            max_reference_m[w] = max_reference_m[w].max(self.reference_m[w]);
            max_force_n[w] = max_force_n[w].max(self.force_n[w]);
        }
        self.identical
    }
}

fn fault(code: u16, source: u16, at_ns: u64) -> ReplayFault {
    ReplayFault {
        code: supervisor::FaultCode::from_u16(code)
            .map_or(format!("code {code}"), |c| c.name().to_string()),
        target: supervisor::fault::source::describe(source),
        at_s: at_ns as f64 * 1e-9,
    }
}

/// The supervisor stepped at the recorded supervisor's step times on what
/// was stamped since its last step (all frames, so none goes unchecked;
/// the newest command and actuator state), from when every node was up.
fn replay_supervisor(cfg: &Config, tape: &Tape) -> SupervisorReplay {
    let tick_ns = cfg.run.tick_us * 1000;
    let mut recorded_faults = Vec::new();
    let mut last_code = 0;
    for p in &tape.permits {
        if p.fault_code != 0 && p.fault_code != last_code {
            recorded_faults.push(fault(p.fault_code, p.fault_source, p.header.stamp_ns));
        }
        last_code = p.fault_code;
    }
    let recorded_final_mode = tape
        .permits
        .last()
        .map_or(Mode::Passive, |p| Mode::from_u8(p.mode))
        .name()
        .to_string();
    let mut sup = Supervisor::with_period(cfg.supervisor.clone(), tick_ns);
    // From when every node was up (the first sample of each topic): a
    // launch starts its nodes one by one and its supervisor idles until
    // the run begins, once all are up, so what came before went unwatched
    // live too. A simulation run has them all from its first ticks.
    let start = [
        tape.frames.first().map(|f| f.header.stamp_ns),
        tape.permits.first().map(|p| p.header.stamp_ns),
        tape.commands.first().map(|c| c.header.stamp_ns),
        tape.states.first().map(|a| a.header.stamp_ns),
    ]
    .into_iter()
    .flatten()
    .max()
    .unwrap_or(0);
    let skip = tape
        .frames
        .iter()
        .take_while(|f| f.header.stamp_ns + tick_ns < start)
        .count();
    let (mut fi, mut ci, mut si) = (skip, 0, 0);
    // Until the last frame, and on after it as long as the recorded
    // supervisor stepped, up to twice its frame timeout: long enough to see
    // frames that stopped (a lost link), short of the end of a launch, when
    // the nodes exit one by one.
    let last_frame = tape.frames.last().map_or(0, |f| f.header.stamp_ns);
    let after_ns = (2.0 * cfg.supervisor.frame_timeout_ms * 1e6) as u64;
    let end = tape.permits.last().map_or(last_frame, |p| {
        p.header.stamp_ns.min(last_frame + after_ns).max(last_frame)
    });
    // At the recorded supervisor's own steps (one permit each), so a stall
    // that stopped it live stops it here too (its timeouts count its own
    // steps); without permits, every tick.
    // With each step, whether the recorded supervisor had begun the orderly
    // stop: passive without a fault after it had permitted (the launcher
    // withdraws every permit at the end of a run; the controller's
    // commands then fall to zero, which is no fault).
    let steps: Vec<(u64, bool)> = if tape.permits.is_empty() {
        (start..=end)
            .step_by(tick_ns as usize)
            .map(|t| (t, false))
            .collect()
    } else {
        let mut permitted = false;
        let mut stopping = false;
        tape.permits
            .iter()
            .map(|p| {
                let mode = Mode::from_u8(p.mode);
                permitted |= mode == Mode::Active;
                stopping |= permitted && mode == Mode::Passive && p.fault_code == 0;
                (p.header.stamp_ns, stopping)
            })
            .filter(|&(t, _)| t >= start && t <= end)
            .collect()
    };
    for (t, withdraw) in steps {
        let mut inputs = Inputs {
            withdraw,
            ..Inputs::default()
        };
        while fi < tape.frames.len() && tape.frames[fi].header.stamp_ns <= t {
            if let Some(older) = inputs.frame.replace(tape.frames[fi]) {
                sup.observe_frame(t, &older);
            }
            fi += 1;
        }
        while ci < tape.commands.len() && tape.commands[ci].header.stamp_ns <= t {
            inputs.command = Some(tape.commands[ci]);
            ci += 1;
        }
        while si < tape.states.len() && tape.states[si].header.stamp_ns <= t {
            inputs.actuators = Some(tape.states[si]);
            si += 1;
        }
        sup.step(t, &inputs);
    }
    SupervisorReplay {
        recorded_faults,
        replayed_faults: sup
            .faults()
            .map(|f| fault(f.code as u16, f.source, f.detected_ns))
            .collect(),
        recorded_final_mode,
        replayed_final_mode: sup.mode().name().to_string(),
    }
}

/// The report as text.
pub fn table(r: &ReplayReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "controller: {} of {} recorded commands recomputed ({} with inputs missing from the recording), {} identical",
        r.commands_replayed, r.commands_recorded, r.missing_inputs, r.identical
    );
    for w in 0..WHEELSETS {
        let _ = writeln!(
            s,
            "  wheelset {}: largest force difference {:.3} N, reference {:.6} mm",
            w + 1,
            r.max_force_diff_n[w],
            r.max_reference_diff_m[w] * 1e3
        );
    }
    if let Some(t) = r.first_difference_s {
        let _ = writeln!(s, "  first difference at {t:.3} s");
    }
    let sr = &r.supervisor;
    let list = |v: &[ReplayFault]| {
        if v.is_empty() {
            "none".to_string()
        } else {
            v.iter()
                .map(|f| format!("{} ({}) at {:.3} s", f.code, f.target, f.at_s))
                .collect::<Vec<_>>()
                .join(", ")
        }
    };
    let _ = writeln!(
        s,
        "supervisor on {} frames: recorded faults {}; replayed {}; final mode recorded {}, replayed {}",
        r.frames,
        list(&sr.recorded_faults),
        list(&sr.replayed_faults),
        sr.recorded_final_mode,
        sr.replayed_final_mode
    );
    if let Some(t) = &r.truncated {
        let _ = writeln!(s, "the recording ends early: {t}");
    }
    s
}
