//! What an actuators node drives, and the simulated drivers.

use crate::driver::{ActuatorParams, ForceServo};
use linkage::Linkage;
use rt_core::msg::{ControlCommand, PlantTruth, WHEELSETS};
use rt_core::port::Subscriber;

/// What the actuators measured at a step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Measured {
    /// Each actuator's stroke, m.
    pub stroke_m: [f64; WHEELSETS],
    /// Each actuator's force, N.
    pub force_n: [f64; WHEELSETS],
    /// Whether each is energised (1) or not (0).
    pub enabled: [u8; WHEELSETS],
}

/// The drives an [`crate::ActuatorsNode`] commands.
///
/// Contract: `drive` returns promptly, allocates nothing and makes no
/// system call besides its own I/O (a non-blocking socket send and read).
pub trait Backend {
    /// Drives the four actuators towards `command`'s forces at `now_ns`,
    /// each only where `permitted` says so (elsewhere towards zero), and
    /// returns what they measure, when there is something new.
    fn drive(
        &mut self,
        now_ns: u64,
        command: &ControlCommand,
        permitted: &[bool; WHEELSETS],
    ) -> Option<Measured>;

    /// Told whether the run has begun (not while the process set comes
    /// up).
    fn set_running(&mut self, _running: bool) {}

    /// The I/O link's counters, for drives behind one.
    fn link_counters(&self) -> Option<iolink::Counters> {
        None
    }
}

/// The four simulated force servos. `truth` stands for the actuators' own
/// stroke sensors: in simulation the stroke follows from the wheelset's
/// steering angle through the linkage.
pub struct SimBackend<T> {
    servos: [ForceServo; WHEELSETS],
    linkage: Linkage,
    truth: T,
    stroke_m: [f64; WHEELSETS],
    dt_s: f64,
    last_step_ns: Option<u64>,
}

impl<T: Subscriber<PlantTruth>> SimBackend<T> {
    /// Servos of `p` stepped every `dt_s`, their strokes read from `truth`
    /// through `linkage`.
    pub fn new(p: &ActuatorParams, linkage: Linkage, dt_s: f64, truth: T) -> Self {
        let limit = linkage.params().stroke_limit_m;
        Self {
            servos: std::array::from_fn(|_| ForceServo::new(p.clone(), limit, dt_s)),
            linkage,
            truth,
            stroke_m: [0.0; WHEELSETS],
            dt_s,
            last_step_ns: None,
        }
    }
}

impl<T: Subscriber<PlantTruth>> Backend for SimBackend<T> {
    fn drive(
        &mut self,
        now_ns: u64,
        command: &ControlCommand,
        permitted: &[bool; WHEELSETS],
    ) -> Option<Measured> {
        if let Some(t) = self.truth.latest() {
            for (s, w) in self.stroke_m.iter_mut().zip(t.wheelsets.iter()) {
                *s = self.linkage.stroke_for_steering(w.yaw_rel_bogie_rad);
            }
        }
        // The real time since the last step (a late step ramps as far as
        // the time that passed), at most 50 ms (after a long freeze the
        // servo does not leap).
        let dt_s = self.last_step_ns.map_or(self.dt_s, |t| {
            (now_ns.saturating_sub(t) as f64 * 1e-9).clamp(1e-6, 0.05)
        });
        self.last_step_ns = Some(now_ns);
        let mut out = Measured {
            stroke_m: self.stroke_m,
            ..Measured::default()
        };
        for (w, &on) in permitted.iter().enumerate() {
            out.force_n[w] =
                self.servos[w].step_over(command.force_n[w], on, self.stroke_m[w], dt_s);
            out.enabled[w] = u8::from(on);
        }
        Some(out)
    }
}
