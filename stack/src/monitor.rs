//! The command monitor: a second instance of the controller's computation
//! (command and monitor, as flight controls pair them), run in the
//! supervisor's process on the very inputs each command says it was computed from:
//! the sensor frame (`frame_seq`), the permit (`permit_seq`) and the
//! actuators' state (`state_seq`). A command that differs from the one the
//! monitor computes was corrupted between the law and the actuators (an
//! output with the wrong sign, a limit cycle imposed on it, a broken output
//! stage), whatever it looks like; what the plausibility checks can only
//! see once the vehicle has gone wrong, the monitor sees in the first
//! command. It shares the law's code and its config, so it does not catch
//! a mistake in them.
//!
//! It also runs a model of the drives (each force servo's lag and rate
//! limit, stepped on the commands they applied): a drive that leaves its
//! model (a runaway climbing at its rate limit, a force lost) shows within
//! a millisecond or two. The supervisor only compares its answers with the
//! commands ([`supervisor::CommandReference`]).

use actuators::{ActuatorParams, ForceServo};
use controller::Commander;
use rt_core::msg::{ActuatorState, ControlCommand, Permit, SensorFrame, WHEELSETS};
use supervisor::CommandReference;

/// How many of the newest frames, permits and states the monitor keeps to
/// find a command's inputs by their sequence numbers (64 ms at 1 kHz: a
/// command is normally checked a millisecond after its frame).
const KEPT: usize = 64;

/// Samples by sequence number, the newest [`KEPT`].
#[derive(Debug, Clone)]
struct Kept<T> {
    slots: [Option<T>; KEPT],
}

impl<T: Copy> Kept<T> {
    fn new() -> Self {
        Self {
            slots: [None; KEPT],
        }
    }

    fn put(&mut self, seq: u64, x: T) {
        self.slots[(seq % KEPT as u64) as usize] = Some(x);
    }

    fn get(&self, seq: u64, seq_of: impl Fn(&T) -> u64) -> Option<T> {
        self.slots[(seq % KEPT as u64) as usize].filter(|x| seq_of(x) == seq)
    }
}

/// The drives' model.
#[derive(Debug, Clone)]
struct Drives {
    model: [ForceServo; WHEELSETS],
    /// A servo at rest, to start the model again from.
    template: ForceServo,
    /// The last state stepped on: its sequence number and stamp.
    last: Option<(u64, u64)>,
}

/// The second computation and the inputs it needs.
#[derive(Debug, Clone)]
pub struct CommandMonitor {
    commander: Commander,
    frames: Kept<SensorFrame>,
    permits: Kept<Permit>,
    states: Kept<ActuatorState>,
    commands: Kept<ControlCommand>,
    /// The drives' model: a force servo per actuator, stepped on every
    /// state with the command it applied.
    servos: Option<Drives>,
    /// Commands whose inputs were no longer (or not yet) known: the
    /// monitor's law did not advance on them.
    unmatched: u64,
}

impl CommandMonitor {
    /// A monitor running `commander`, built as the controller's is.
    pub fn new(commander: Commander) -> Self {
        Self {
            commander,
            frames: Kept::new(),
            permits: Kept::new(),
            states: Kept::new(),
            commands: Kept::new(),
            servos: None,
            unmatched: 0,
        }
    }

    /// The same monitor with a model of the drives, `drives` with their
    /// end stops at `stroke_limit_m`, stepped every `tick_s`: for drives the
    /// model describes (the simulated ones; a drive behind an I/O link has
    /// its own dynamics and timing).
    pub fn with_drive_model(
        mut self,
        drives: &ActuatorParams,
        stroke_limit_m: f64,
        tick_s: f64,
    ) -> Self {
        let servo = ForceServo::new(drives.clone(), stroke_limit_m, tick_s);
        self.servos = Some(Drives {
            model: std::array::from_fn(|_| servo.clone()),
            template: servo,
            last: None,
        });
        self
    }
}

impl CommandReference for CommandMonitor {
    fn unchecked(&self) -> u64 {
        self.unmatched
    }

    fn frame(&mut self, f: &SensorFrame) {
        self.frames.put(f.header.seq, *f);
    }

    fn permit(&mut self, p: &Permit) {
        self.permits.put(p.header.seq, *p);
    }

    fn state(&mut self, a: &ActuatorState) {
        self.states.put(a.header.seq, *a);
    }

    /// The forces the drives' model applies in state `a`: the model
    /// stepped over every state since the last one it stepped on, in
    /// order (each servo on the command that state applied, over the time
    /// since the state before, as the simulated drive steps). After a
    /// state the monitor did not see, or a command it does not know, the
    /// model starts again from the forces reported.
    fn expected_force(&mut self, a: &ActuatorState) -> Option<[f64; WHEELSETS]> {
        let d = self.servos.as_mut()?;
        let seq = a.header.seq;
        let from = d.last.map_or(seq, |(last, _)| last + 1);
        let mut out = None;
        let mut lost = from > seq || seq - from >= KEPT as u64;
        for k in from..=seq {
            if lost {
                break;
            }
            let state = self.states.get(k, |s| s.header.seq);
            let command = state.and_then(|s| self.commands.get(s.command_seq, |c| c.header.seq));
            let (Some(s), Some(c), Some((_, t))) = (state, command, d.last) else {
                lost = true;
                break;
            };
            let dt_s = (s.header.stamp_ns.saturating_sub(t) as f64 * 1e-9).clamp(1e-6, 0.05);
            out = Some(std::array::from_fn(|w| {
                d.model[w].step_over(c.force_n[w], s.enabled[w] != 0, s.stroke_m[w], dt_s)
            }));
            d.last = Some((k, s.header.stamp_ns));
        }
        if lost || out.is_none() {
            for (m, &f) in d.model.iter_mut().zip(a.force_n.iter()) {
                *m = d.template.clone().starting_at(f);
            }
            d.last = Some((seq, a.header.stamp_ns));
            return None;
        }
        out
    }

    /// The forces command `c` should carry, computed from its own inputs;
    /// `None` when one of them is not known (then the monitor's law does
    /// not advance).
    fn expected(&mut self, c: &ControlCommand) -> Option<[f64; WHEELSETS]> {
        self.commands.put(c.header.seq, *c);
        let found = (|| {
            let frame = self.frames.get(c.frame_seq, |f| f.header.seq)?;
            // Before the first permit and the first state the controller
            // holds the defaults: no permit, strokes at zero.
            let permit = match c.permit_seq {
                0 => Permit::default(),
                s => self.permits.get(s, |p| p.header.seq)?,
            };
            let stroke_m = match c.state_seq {
                0 => [0.0; WHEELSETS],
                s => self.states.get(s, |a| a.header.seq)?.stroke_m,
            };
            Some((frame, permit, stroke_m))
        })();
        let Some((frame, permit, stroke_m)) = found else {
            self.unmatched += 1;
            return None;
        };
        Some(self.commander.compute(&frame, &permit, &stroke_m).force_n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use actuators::Linkage;
    use rt_core::msg::{validity, Header};

    fn commander(cfg: &Config) -> Commander {
        Commander::new(
            crate::parts::steering_law(cfg, 1e-3),
            Linkage::new(cfg.actuators.linkage.clone()),
        )
    }

    /// A frame of tick `k`: the wheelsets drifting out in a 300 m curve.
    fn frame(k: u64) -> SensorFrame {
        let t = k as f64 * 1e-3;
        let v = 75.0 / 3.6;
        SensorFrame {
            header: Header {
                seq: k + 1,
                stamp_ns: k * 1_000_000,
                origin_ns: k * 1_000_000,
            },
            offset_a_m: [4e-3 + 1e-3 * t; WHEELSETS],
            offset_b_m: [4e-3 + 1e-3 * t; WHEELSETS],
            bogie_yaw_rate_radps: [-v / 300.0; 2],
            speed_mps: v,
            valid: validity::ALL,
            reserved: 0,
            odometer_m: 200.0 + v * t,
        }
    }

    #[test]
    fn the_monitor_computes_what_the_controller_commanded_from_the_same_inputs() {
        let cfg = Config::default();
        let mut controller = commander(&cfg);
        let mut monitor = CommandMonitor::new(commander(&cfg)).with_drive_model(
            &cfg.actuators,
            cfg.actuators.linkage.stroke_limit_m,
            1e-3,
        );
        let mut drives: [ForceServo; WHEELSETS] = std::array::from_fn(|_| {
            ForceServo::new(
                cfg.actuators.clone(),
                cfg.actuators.linkage.stroke_limit_m,
                1e-3,
            )
        });
        let mut state = ActuatorState::default();
        let mut some_force = false;
        for k in 0..400u64 {
            // The supervisor's permit of this tick, the frame, then the
            // controller's command from them and the last state.
            let permit = Permit {
                header: Header {
                    seq: k + 1,
                    ..Header::default()
                },
                permit: [1; WHEELSETS],
                ..Permit::default()
            };
            let f = frame(k);
            monitor.permit(&permit);
            monitor.frame(&f);
            let out = controller.compute(&f, &permit, &state.stroke_m);
            let c = ControlCommand {
                header: Header {
                    seq: k + 1,
                    stamp_ns: k * 1_000_000,
                    origin_ns: f.header.origin_ns,
                },
                force_n: out.force_n,
                frame_seq: f.header.seq,
                permit_seq: permit.header.seq,
                state_seq: state.header.seq,
                ..ControlCommand::default()
            };
            let expected = monitor.expected(&c).expect("every input is known");
            assert_eq!(
                expected.map(f64::to_bits),
                c.force_n.map(f64::to_bits),
                "tick {k}"
            );
            some_force |= c.force_n.iter().any(|f| f.abs() > 1e3);
            // The drives apply it; the model says the same.
            state = ActuatorState {
                header: Header {
                    seq: k + 1,
                    stamp_ns: k * 1_000_000,
                    origin_ns: 0,
                },
                command_seq: c.header.seq,
                stroke_m: std::array::from_fn(|w| 1e-6 * state.force_n[w]),
                enabled: [1; WHEELSETS],
                ..ActuatorState::default()
            };
            for (w, drive) in drives.iter_mut().enumerate() {
                state.force_n[w] = drive.step(c.force_n[w], true, state.stroke_m[w]);
            }
            monitor.state(&state);
            if let Some(model) = monitor.expected_force(&state) {
                assert_eq!(
                    model.map(f64::to_bits),
                    state.force_n.map(f64::to_bits),
                    "tick {k}"
                );
            } else {
                assert_eq!(k, 0, "only the first state has no model yet");
            }
        }
        assert!(some_force, "the law steered");
        assert_eq!(monitor.unchecked(), 0);
        // A command naming a frame long gone cannot be checked.
        let stale = ControlCommand {
            frame_seq: 1,
            ..ControlCommand::default()
        };
        assert_eq!(monitor.expected(&stale), None);
        assert_eq!(monitor.unchecked(), 1);
    }
}
