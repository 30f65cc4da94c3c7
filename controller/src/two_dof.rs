//! The default steering law: two degrees of freedom, model following.
//!
//! Per wheelset:
//!
//! - a **reference model** Q(s), second order (`reference-hz`,
//!   `reference-damping`), turns the reference offset into the response
//!   the loop is meant to have, r_f, with its rate and acceleration. It
//!   runs on the two parts of the reference apart: the curving one (Eq. 7,
//!   and the takeover), r_c, and the wheelset's own excitation (a test
//!   signal), r_e; r_f = Q r_c + Q r_e;
//! - a **feed-forward** on the wheelset's own actuator. For the
//!   excitation, the inverse of the plant model (see [`crate::model`]):
//!   the torque that makes the modelled wheelset follow Q r_e,
//!   T = (r + 2ζ/ωn ṙ + r̈/ωn²) / (G0 (1 + s/z)); it gives the servo its
//!   bandwidth. For the curving part, the radial-steering torque k_ψ l κ
//!   of the (previewed) curvature, which is what holds the wheelsets of a
//!   bogie at Eq. (7) together whatever the suspension. The model inverse
//!   is not used on the curving reference: the model describes a wheelset
//!   under its own torque with its neighbour's actuator passive, and at
//!   low conicity the trailing wheelset hardly moves under its own torque
//!   at DC (its G0 is 1/40 of the leading one's at λ 0.1), so the
//!   inverse's torque for a curving ramp or a takeover runs to MN m on its
//!   own actuator and throws the leading wheelset into the flange. Q's lag
//!   on a ramp is previewed away with the track map; what is left, and the
//!   takeover, is the feedback's;
//! - a **feedback** on e = r_f - y (so it acts only on what the model did
//!   not predict: model error, cant deficiency, creep saturation,
//!   disturbances): a PID with the derivative on e (r_f is smooth), and a
//!   second-order roll-off (`rolloff-hz`) below the bogie's 15-30 Hz
//!   modes.
//!
//! The feedback gains are dimensionless and scheduled on speed through the
//! model: P = kp / G0, I = ki ωn / G0, D = kd / (G0 ωn), so the loop keeps
//! its shape as the kinematic mode moves with speed and conicity.

use crate::model::ModelPoint;
use rt_core::msg::WHEELSETS;
use rt_core::param::{check_range, ParamError};
use serde::{Deserialize, Serialize};

/// The largest `reference-trim` either way, a fraction of Eq. (7).
pub const REFERENCE_TRIM_LIMIT: f64 = 0.5;

/// `[controller.two-dof]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct TwoDofParams {
    /// Natural frequency of the reference model Q(s).
    pub reference_hz: f64,
    /// Damping of the reference model (0.8: no overshoot to speak of,
    /// -3 dB at 0.87 of `reference-hz`).
    pub reference_damping: f64,
    /// Scale of the model-inverse feed-forward (1: as modelled; 0: a
    /// feedback-only loop).
    pub model_gain: f64,
    /// kp: P = kp / G0.
    pub proportional: f64,
    /// ki: I = ki ωn / G0.
    pub integral: f64,
    /// kd: D = kd / (G0 ωn), on the error.
    pub derivative: f64,
    /// Time constant of the measured offset's filter for the derivative.
    pub derivative_filter_s: f64,
    /// Natural frequency of the feedback's second-order roll-off.
    pub rolloff_hz: f64,
    /// Its damping.
    pub rolloff_damping: f64,
    /// Output limit either side of zero, N m (100 kN m: the actuators'
    /// 20 kN through the linkage's 5 m at nominal, so the actuator's
    /// capacity at its stroke, which the law also stops at, is the limit
    /// that binds; a tight curve needs it to bring the stroke to its hold
    /// with the leading wheelset on its flange).
    pub output_limit: f64,
    /// Taking over a wheelset that runs away from its reference (the loop
    /// switching on in a curve after a passive spell), the reference starts
    /// at the measured offset and approaches its own value with this time
    /// constant: the offset error then never steps.
    pub takeover_s: f64,
    /// Each wheelset's reference as a fraction off Eq. (7)'s offset
    /// (wheelsets 1-4; 0: pure rolling as Eq. (7) has it). A bogie's two
    /// wheelsets share the lateral force that the car body's yaw moment on
    /// the bogie asks of them unequally, and the actuators, acting between
    /// frame and wheelset, cannot change that split at Eq. (7)'s offsets;
    /// a wheelset steered off its pure-rolling offset adds a longitudinal
    /// creep couple that moves lateral creep force from its neighbour onto
    /// itself (see the README, "What `compare` and `sim` show"). Every term
    /// of that balance grows with the curvature and none with the conicity
    /// or the speed (linear creep), so a fraction of Eq. (7) holds on every
    /// curve. The default moves force from wheelset 4, the rear bogie's
    /// trailing one, onto wheelset 3, and widens the front bogie's offsets
    /// towards pure rolling at the contact points (half their spacing,
    /// 0.75 m, where Eq. (7) has half the gauge).
    pub reference_trim: [f64; WHEELSETS],
    /// Where Eq. (7) lies past the flangeway (the reference at its clamp),
    /// a wheelset on its flange (the measured offset at or past the
    /// clearance) keeps its integral where it is: the curve puts it there
    /// and the flange, not the creep, sets its offset, and an integral
    /// wound on towards taking it off would act, through the bogie's
    /// decoupler, on the other wheelset's actuator and drive that wheelset
    /// onto its flange too.
    pub flange_hold: bool,
}

impl Default for TwoDofParams {
    fn default() -> Self {
        Self {
            reference_hz: 4.5,
            reference_damping: 0.8,
            model_gain: 1.0,
            proportional: 0.0,
            integral: 0.2,
            derivative: 0.3,
            derivative_filter_s: 0.002,
            rolloff_hz: 6.0,
            rolloff_damping: 0.7,
            output_limit: 100e3,
            takeover_s: 0.5,
            reference_trim: [0.08, 0.08, -0.16, 0.0],
            flange_hold: true,
        }
    }
}

impl TwoDofParams {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |n: &str| format!("{prefix}.{n}");
        check_range(&k("reference-hz"), self.reference_hz, 0.1, 100.0)?;
        check_range(&k("reference-damping"), self.reference_damping, 0.1, 2.0)?;
        check_range(&k("model-gain"), self.model_gain, 0.0, 2.0)?;
        check_range(&k("proportional"), self.proportional, 0.0, 100.0)?;
        check_range(&k("integral"), self.integral, 0.0, 100.0)?;
        check_range(&k("derivative"), self.derivative, 0.0, 100.0)?;
        check_range(
            &k("derivative-filter-s"),
            self.derivative_filter_s,
            1e-4,
            1.0,
        )?;
        check_range(&k("rolloff-hz"), self.rolloff_hz, 0.5, 200.0)?;
        check_range(&k("rolloff-damping"), self.rolloff_damping, 0.1, 2.0)?;
        check_range(&k("output-limit"), self.output_limit, 0.0, 1e7)?;
        check_range(&k("takeover-s"), self.takeover_s, 0.0, 60.0)?;
        for (w, t) in self.reference_trim.iter().enumerate() {
            let key = format!("{} (wheelset {})", k("reference-trim"), w + 1);
            check_range(&key, *t, -REFERENCE_TRIM_LIMIT, REFERENCE_TRIM_LIMIT)?;
        }
        Ok(())
    }

    /// The feedback gains (P, I, D) at model point `m`.
    pub fn gains_at(&self, m: &ModelPoint) -> (f64, f64, f64) {
        let g0 = m.dc_gain_m_per_n_m;
        (
            self.proportional / g0,
            self.integral * m.natural_rad_s / g0,
            self.derivative / (g0 * m.natural_rad_s),
        )
    }

    /// The reference model's group delay at low frequency, 2ζ/ω: how far
    /// r_f lags the reference, which a map reference previews away.
    pub fn reference_lag_s(&self) -> f64 {
        2.0 * self.reference_damping / (2.0 * std::f64::consts::PI * self.reference_hz)
    }
}

/// One wheelset's two-degree-of-freedom loop.
#[derive(Debug, Clone, Default)]
pub struct TwoDofLoop {
    primed: bool,
    /// Reference model output and rate, of the excitation.
    rf: f64,
    rfd: f64,
    /// The same of the curving reference.
    rc: f64,
    rcd: f64,
    /// The excitation's feed-forward after the model zero's low-pass.
    tff: f64,
    /// Integral of the error, m s.
    z: f64,
    /// The offset through the derivative's filter.
    yf: f64,
    /// Roll-off state: output and rate.
    s1: f64,
    s2: f64,
    /// What the reference still differs by from where the wheelset was at
    /// the takeover (decays with `takeover-s`).
    takeover_m: f64,
    /// What the last sample added to the integral (0: nothing).
    last_step_m_s: f64,
    /// The takeover's, the derivative filter's and the model zero's
    /// low-pass gains, each computed once for the argument it keeps.
    takeover_gain: rt_core::ExpGain,
    derivative_gain: rt_core::ExpGain,
    zero_gain: rt_core::ExpGain,
}

/// What the loop produced in one sample.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TwoDofOutput {
    /// The limited torque demand, N m: the two parts below.
    pub torque_n_m: f64,
    /// The part for the wheelset's own actuator (the radial torque and
    /// the excitation's model inverse), N m.
    pub feedforward_n_m: f64,
    /// The feedback part (after its roll-off), for the bogie's
    /// decoupler, N m.
    pub feedback_n_m: f64,
    /// The reference model's output r_f, m.
    pub model_offset_m: f64,
}

impl TwoDofLoop {
    /// Forgets the past; the next sample starts the reference model at the
    /// measured offset, at rest, and leads it to the reference over
    /// `takeover-s` (bumpless, also when the loop takes over a wheelset that
    /// ran passive to another offset).
    pub fn reset(&mut self) {
        *self = Self::default();
    }

    /// What the last sample added to the integral of the error, m s.
    pub fn last_integration_m_s(&self) -> f64 {
        self.last_step_m_s
    }

    /// Takes back what the last sample added to the integral (the
    /// actuator the feedback acts through is at its limit; its own output
    /// limit is not the only one).
    pub fn take_back_integration(&mut self) {
        self.z -= self.last_step_m_s;
        self.last_step_m_s = 0.0;
    }

    /// One sample of `dt_s`: the reference, `r_curving` (Eq. 7, m,
    /// previewed) plus `r_excitation`, the measured offset `y`, the
    /// radial-steering torque for the curving reference `radial_n_m`, at
    /// model point `m`.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        p: &TwoDofParams,
        m: &ModelPoint,
        dt_s: f64,
        r_curving: f64,
        r_excitation: f64,
        y: f64,
        radial_n_m: f64,
    ) -> TwoDofOutput {
        let g0 = m.dc_gain_m_per_n_m;
        let wn = m.natural_rad_s;
        let tau = std::f64::consts::TAU;
        let wq = tau * p.reference_hz;
        if !self.primed {
            // The whole offset is taken over by the curving reference
            // model, which leads it to the reference from there (the
            // radial torque stays the curve's; the feedback holds the
            // rest).
            self.primed = true;
            self.takeover_m = y - r_curving - r_excitation;
            self.rc = y;
            self.rcd = 0.0;
            self.rf = 0.0;
            self.rfd = 0.0;
            self.tff = 0.0;
            self.yf = y;
        }
        self.takeover_m *= 1.0 - self.takeover_gain.first_order(p.takeover_s, dt_s);
        let r_curving = r_curving + self.takeover_m;
        // Reference models (semi-implicit Euler: stable for ω dt < 2).
        let second =
            |r: f64, x: f64, xd: f64| wq * wq * (r - x) - 2.0 * p.reference_damping * wq * xd;
        let rfdd = second(r_excitation, self.rf, self.rfd);
        let rcdd = second(r_curving, self.rc, self.rcd);
        // The excitation through the model inverse.
        let k = p.model_gain / g0;
        let inverse = k * (self.rf + 2.0 * m.damping / wn * self.rfd + rfdd / (wn * wn));
        self.tff += self.zero_gain.of(m.zero_rad_s * dt_s) * (inverse - self.tff);
        // The curving reference: the radial torque for it.
        let feedforward_n_m = self.tff + radial_n_m;
        // Feedback on the error to the model's response.
        let model_offset_m = self.rf + self.rc;
        let e = model_offset_m - y;
        let yf_next = self.yf
            + self
                .derivative_gain
                .first_order(p.derivative_filter_s, dt_s)
                * (y - self.yf);
        let yd = (yf_next - self.yf) / dt_s;
        self.yf = yf_next;
        let (kp, ki, kd) = p.gains_at(m);
        let candidate_z = self.z + e * dt_s;
        let v = kp * e + ki * candidate_z + kd * (self.rfd + self.rcd - yd);
        let wr = tau * p.rolloff_hz;
        self.s2 += dt_s * (wr * wr * (v - self.s1) - 2.0 * p.rolloff_damping * wr * self.s2);
        self.s1 += dt_s * self.s2;
        self.rfd += dt_s * rfdd;
        self.rf += dt_s * self.rfd;
        self.rcd += dt_s * rcdd;
        self.rc += dt_s * self.rcd;
        let u = feedforward_n_m + self.s1;
        let limit = p.output_limit;
        // Conditional integration: no integrating further into a limit.
        self.last_step_m_s = 0.0;
        if !((u > limit && e > 0.0) || (u < -limit && e < 0.0)) {
            self.last_step_m_s = candidate_z - self.z;
            self.z = candidate_z;
        }
        TwoDofOutput {
            torque_n_m: u.clamp(-limit, limit),
            feedforward_n_m,
            feedback_n_m: self.s1,
            model_offset_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> ModelPoint {
        crate::law::tests::model_point()
    }

    /// A steady reference: the feed-forward is the radial torque for the
    /// curving part and the model's static torque r / G0 for the
    /// excitation, and the feedback adds nothing while y = r.
    #[test]
    fn at_rest_on_its_reference_the_loop_asks_for_the_static_torque() {
        let p = TwoDofParams::default();
        let mut l = TwoDofLoop::default();
        let (rc, re, radial) = (3e-3, 2e-3, -4e6);
        let mut o = TwoDofOutput::default();
        for _ in 0..3000 {
            o = l.update(&p, &model(), 1e-3, rc, re, rc + re, radial * rc);
        }
        let want = re / 9.4e-8 + radial * rc;
        assert!((o.torque_n_m - want).abs() < 1e-6 * want.abs(), "{o:?}");
        assert_eq!(o.torque_n_m, o.feedforward_n_m + o.feedback_n_m);
        assert!(o.feedback_n_m.abs() < 1e-6 * want.abs(), "{o:?}");
        assert!((o.model_offset_m - (rc + re)).abs() < 1e-12, "{o:?}");
    }

    /// The reference model follows a step with Q's response: no overshoot
    /// to speak of at ζ 0.8, settled within 1 % by 1.5 s / f; the same for
    /// a step of the curving reference and one of the excitation.
    #[test]
    fn the_reference_model_follows_a_step_like_a_second_order_system() {
        let p = TwoDofParams::default();
        for (rc, re) in [(1e-3, 0.0), (0.0, 1e-3)] {
            let mut l = TwoDofLoop::default();
            l.update(&p, &model(), 1e-3, 0.0, 0.0, 0.0, 0.0);
            let mut peak = 0.0f64;
            let mut at_settle = 0.0;
            for k in 0..1000 {
                let o = l.update(&p, &model(), 1e-3, rc, re, 0.0, 0.0);
                peak = peak.max(o.model_offset_m);
                if k == 250 {
                    at_settle = o.model_offset_m;
                }
            }
            assert!(peak < 1.02e-3 && peak > 0.99e-3, "{peak}");
            assert!((at_settle - 1e-3).abs() < 1e-5, "{at_settle}");
        }
    }

    /// Taking over a wheelset that runs 3 mm off its reference: the model
    /// starts where the wheelset is, so the first error is zero and the
    /// feedback does not kick, and it reaches the reference after a few
    /// takeover time constants.
    #[test]
    fn the_loop_takes_over_from_where_the_wheelset_is() {
        let p = TwoDofParams::default();
        let mut l = TwoDofLoop::default();
        let (r, y, radial) = (5e-3, 8e-3, -4e6);
        let first = l.update(&p, &model(), 1e-3, r, 0.0, y, radial * r);
        assert_eq!(first.model_offset_m, y);
        // The radial torque for r, and no kick of the feedback.
        assert_eq!(first.torque_n_m, radial * r);
        assert_eq!(first.feedback_n_m, 0.0);
        let mut o = first;
        for k in 1..3000 {
            o = l.update(&p, &model(), 1e-3, r, 0.0, y, radial * r);
            if k == 250 {
                // Half a time constant: still well away from r.
                assert!(o.model_offset_m > r + 1e-3, "{o:?}");
            }
        }
        assert!((o.model_offset_m - r).abs() < 1e-5, "{o:?}");
    }

    /// A persistent error is integrated away; the output never exceeds
    /// its limit, and the integral does not wind up against it.
    #[test]
    fn the_feedback_integrates_and_respects_its_limit() {
        let p = TwoDofParams {
            output_limit: 1e4,
            takeover_s: 0.0,
            ..TwoDofParams::default()
        };
        let mut l = TwoDofLoop::default();
        // Offset stuck 1 mm below a zero reference: once the reference
        // model has left the offset (it starts there), the torque grows.
        let mut last = 0.0;
        for k in 0..5000 {
            let o = l.update(&p, &model(), 1e-3, 0.0, 0.0, -1e-3, 0.0);
            assert!(o.torque_n_m.abs() <= 1e4);
            if k == 1000 {
                last = o.torque_n_m;
            }
        }
        assert!(last > 0.0);
        let z = l.z;
        assert!(z * p.gains_at(&model()).1 < 2e4, "wound up: {z}");
        // The error reverses: the output leaves the limit.
        let mut o = TwoDofOutput::default();
        for _ in 0..200 {
            o = l.update(&p, &model(), 1e-3, 0.0, 0.0, 5e-3, 0.0);
        }
        assert!(o.torque_n_m < 1e4, "{o:?}");
    }
}
