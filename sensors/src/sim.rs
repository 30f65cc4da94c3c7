//! The simulated measurement chain.

use rand::RngExt as _;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rt_core::msg::{validity, Header, PlantTruth, SensorFrame, BOGIES, WHEELSETS};
use rt_core::param::{check_range, ParamError};
use serde::{Deserialize, Serialize};

/// Error model of the sensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct SensorParams {
    /// Standard deviation of the offset lasers' white noise.
    pub offset_noise_m: f64,
    /// Constant bias of channel A.
    pub offset_bias_a_m: f64,
    /// Constant bias of channel B.
    pub offset_bias_b_m: f64,
    /// Resolution of the offset lasers (0: none).
    pub offset_quantisation_m: f64,
    /// Standard deviation of the gyros' white noise.
    pub gyro_noise_radps: f64,
    /// Constant bias of the gyros.
    pub gyro_bias_radps: f64,
    /// Resolution of the gyros (0: none).
    pub gyro_quantisation_radps: f64,
    /// Standard deviation of the speed measurement's noise.
    pub speed_noise_mps: f64,
    /// Sampling period; between samples the last values are held.
    pub sample_period_us: u64,
    /// The odometer's constant position error (a train that last met a
    /// balise some way back).
    pub odometer_bias_m: f64,
    /// The odometer's scale error (wheel diameter wrong by this fraction):
    /// the position it reports grows by 1 + this per metre run.
    pub odometer_scale_error: f64,
    /// Standard deviation of the odometer's white noise.
    pub odometer_noise_m: f64,
    /// How long after a sample is taken it reaches the frame (a
    /// measurement chain's transport and filtering): a pure delay of the
    /// loop, in whole sample periods, at most `MAX_LATENCY_SAMPLES` of
    /// them. The sample keeps its own instant as origin.
    pub latency_us: u64,
}

/// The most sample periods [`SensorParams::latency_us`] may span.
pub const MAX_LATENCY_SAMPLES: usize = 63;

impl Default for SensorParams {
    fn default() -> Self {
        Self {
            offset_noise_m: 20e-6,
            offset_bias_a_m: 0.0,
            offset_bias_b_m: 0.0,
            offset_quantisation_m: 5e-6,
            gyro_noise_radps: 2e-4,
            gyro_bias_radps: 0.0,
            gyro_quantisation_radps: 1e-5,
            speed_noise_mps: 0.02,
            sample_period_us: 1000,
            odometer_bias_m: 0.0,
            odometer_scale_error: 0.0,
            odometer_noise_m: 0.02,
            latency_us: 0,
        }
    }
}

impl SensorParams {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |n: &str| format!("{prefix}.{n}");
        check_range(&k("offset-noise-m"), self.offset_noise_m, 0.0, 5e-3)?;
        check_range(&k("offset-bias-a-m"), self.offset_bias_a_m, -5e-3, 5e-3)?;
        check_range(&k("offset-bias-b-m"), self.offset_bias_b_m, -5e-3, 5e-3)?;
        check_range(
            &k("offset-quantisation-m"),
            self.offset_quantisation_m,
            0.0,
            1e-3,
        )?;
        check_range(&k("gyro-noise-radps"), self.gyro_noise_radps, 0.0, 0.1)?;
        check_range(&k("gyro-bias-radps"), self.gyro_bias_radps, -0.1, 0.1)?;
        check_range(
            &k("gyro-quantisation-radps"),
            self.gyro_quantisation_radps,
            0.0,
            0.01,
        )?;
        check_range(&k("speed-noise-mps"), self.speed_noise_mps, 0.0, 5.0)?;
        check_range(&k("odometer-bias-m"), self.odometer_bias_m, -1000.0, 1000.0)?;
        check_range(
            &k("odometer-scale-error"),
            self.odometer_scale_error,
            -0.1,
            0.1,
        )?;
        check_range(&k("odometer-noise-m"), self.odometer_noise_m, 0.0, 10.0)?;
        check_range(
            &k("latency-us"),
            self.latency_us as f64,
            0.0,
            (MAX_LATENCY_SAMPLES as u64 * self.sample_period_us) as f64,
        )?;
        if !self.latency_us.is_multiple_of(self.sample_period_us) {
            return Err(ParamError {
                key: k("latency-us"),
                value: self.latency_us.to_string(),
                expected: format!(
                    "a whole number of sample periods ({} µs)",
                    self.sample_period_us
                ),
            });
        }
        check_range(
            &k("sample-period-us"),
            self.sample_period_us as f64,
            100.0,
            100_000.0,
        )?;
        Ok(())
    }
}

fn quantise(v: f64, q: f64) -> f64 {
    if q > 0.0 {
        (v / q).round() * q
    } else {
        v
    }
}

/// The simulated sensors: truth in, measured frame out.
#[derive(Debug, Clone)]
pub struct SimSensors {
    p: SensorParams,
    rng: ChaCha8Rng,
    /// The odometer's own noise stream, so adding it left every other
    /// channel's noise as it was.
    odometer_rng: ChaCha8Rng,
    held: SensorFrame,
    next_sample_ns: u64,
    seq: u64,
    /// The newest samples taken, for the latency: a ring, `taken` of them
    /// so far.
    ring: [SensorFrame; MAX_LATENCY_SAMPLES + 1],
    taken: usize,
}

impl SimSensors {
    /// Sensors with error model `p` and noise from `seed`.
    pub fn new(p: SensorParams, seed: u64) -> Self {
        Self {
            p,
            rng: ChaCha8Rng::seed_from_u64(seed),
            odometer_rng: ChaCha8Rng::seed_from_u64(seed ^ 0x6f64_6f6d_6574_6572),
            held: SensorFrame::default(),
            next_sample_ns: 0,
            seq: 0,
            ring: [SensorFrame::default(); MAX_LATENCY_SAMPLES + 1],
            taken: 0,
        }
    }

    fn noise(&mut self, sigma: f64) -> f64 {
        if sigma > 0.0 {
            let n: f64 = self.rng.sample(StandardNormal);
            sigma * n
        } else {
            0.0
        }
    }

    /// The sample taken `latency-us` before `f` (or the oldest there is,
    /// at the start): what the frame carries.
    fn delayed(&mut self, f: SensorFrame) -> SensorFrame {
        let n = (self.p.latency_us / self.p.sample_period_us) as usize;
        if n == 0 {
            return f;
        }
        let len = self.ring.len();
        self.ring[self.taken % len] = f;
        self.taken += 1;
        let back = n.min(self.taken - 1);
        self.ring[(self.taken - 1 - back) % len]
    }

    /// The frame published at `now_ns` given the plant's `truth`: a new
    /// sample when a sampling instant has come, else the held one
    /// (republished with a new sequence number and its original sampling
    /// time as origin).
    ///
    /// A sample is taken at the instant the truth describes
    /// (`truth.header.stamp_ns`), not at `now_ns`: a real sensor stamps its
    /// acquisition instant, and the simulated world was in that state at
    /// that instant. So two samples are never closer than the truths they
    /// read, whatever the node's own wake-up did (after a stall the plant
    /// catches up its ticks, each stamped with its own instant). In
    /// simulation mode the two instants are the same.
    pub fn measure(&mut self, truth: &PlantTruth, now_ns: u64) -> SensorFrame {
        self.seq += 1;
        let sampled_ns = truth.header.stamp_ns;
        if sampled_ns >= self.next_sample_ns {
            let p = self.p.clone();
            let mut f = SensorFrame {
                header: Header {
                    seq: self.seq,
                    stamp_ns: now_ns,
                    origin_ns: sampled_ns,
                },
                valid: validity::ALL,
                ..SensorFrame::default()
            };
            for w in 0..WHEELSETS {
                let y = truth.wheelsets[w].lateral_m;
                let a = y + p.offset_bias_a_m + self.noise(p.offset_noise_m);
                let b = y + p.offset_bias_b_m + self.noise(p.offset_noise_m);
                f.offset_a_m[w] = quantise(a, p.offset_quantisation_m);
                f.offset_b_m[w] = quantise(b, p.offset_quantisation_m);
            }
            for b in 0..BOGIES {
                let r = truth.bogies[b].inertial_yaw_rate_radps
                    + p.gyro_bias_radps
                    + self.noise(p.gyro_noise_radps);
                f.bogie_yaw_rate_radps[b] = quantise(r, p.gyro_quantisation_radps);
            }
            f.speed_mps = truth.speed_mps + self.noise(p.speed_noise_mps);
            let odometer_noise = if p.odometer_noise_m > 0.0 {
                let n: f64 = self.odometer_rng.sample(StandardNormal);
                p.odometer_noise_m * n
            } else {
                0.0
            };
            f.odometer_m = truth.position_m * (1.0 + p.odometer_scale_error)
                + p.odometer_bias_m
                + odometer_noise;
            self.held = self.delayed(f);
            // Absolute sampling instants (deadline += period), skipping
            // any that were missed rather than bunching samples up.
            let period = p.sample_period_us * 1000;
            while self.next_sample_ns <= sampled_ns {
                self.next_sample_ns += period;
            }
        }
        let mut out = self.held;
        out.header.seq = self.seq;
        out.header.stamp_ns = now_ns;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth(y: f64) -> PlantTruth {
        truth_at(y, 0)
    }

    fn truth_at(y: f64, stamp_ns: u64) -> PlantTruth {
        let mut t = PlantTruth::default();
        t.header.stamp_ns = stamp_ns;
        for w in t.wheelsets.iter_mut() {
            w.lateral_m = y;
        }
        t.speed_mps = 20.0;
        t.bogies[0].inertial_yaw_rate_radps = -0.07;
        t
    }

    #[test]
    fn noise_free_sensors_report_truth_with_bias_and_quantisation() {
        let p = SensorParams {
            offset_noise_m: 0.0,
            gyro_noise_radps: 0.0,
            speed_noise_mps: 0.0,
            offset_bias_a_m: 1e-4,
            offset_quantisation_m: 1e-5,
            ..SensorParams::default()
        };
        let mut s = SimSensors::new(p, 1);
        let f = s.measure(&truth(0.001234), 0);
        assert!(
            (f.offset_a_m[0] - 0.00133).abs() < 1e-12,
            "{}",
            f.offset_a_m[0]
        );
        assert!(
            (f.offset_b_m[0] - 0.00123).abs() < 1e-12,
            "{}",
            f.offset_b_m[0]
        );
        assert!((f.bogie_yaw_rate_radps[0] + 0.07).abs() < 1e-12);
        assert_eq!(f.speed_mps, 20.0);
        assert_eq!(f.valid, validity::ALL);
    }

    #[test]
    fn noise_has_the_configured_spread_and_is_repeatable_by_seed() {
        let p = SensorParams {
            offset_quantisation_m: 0.0,
            ..SensorParams::default()
        };
        let mut s = SimSensors::new(p.clone(), 7);
        let n = 20_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for k in 0..n {
            let e = s
                .measure(&truth_at(0.0, k * 1_000_000), k * 1_000_000)
                .offset_a_m[0];
            sum += e;
            sq += e * e;
        }
        let sd = (sq / n as f64 - (sum / n as f64).powi(2)).sqrt();
        assert!((sd / p.offset_noise_m - 1.0).abs() < 0.03, "sd {sd}");
        let mut a = SimSensors::new(p.clone(), 7);
        let mut b = SimSensors::new(p.clone(), 7);
        let mut c = SimSensors::new(p, 8);
        let fa = a.measure(&truth(0.0), 0);
        assert_eq!(fa, b.measure(&truth(0.0), 0));
        assert_ne!(fa.offset_a_m, c.measure(&truth(0.0), 0).offset_a_m);
    }

    /// Regression: after a stall, a node that wakes late must not stamp
    /// two samples closer than the truths they read. The plant caught up
    /// ticks 17..=19 while the sensors slept; the sensors read tick 19's
    /// truth 1.06 ms after they read tick 16's (the wake-ups' spacing), but
    /// the samples' origins are the truths' instants, 3 ms apart.
    #[test]
    fn a_sample_is_stamped_with_the_instant_of_the_truth_it_read() {
        let mut s = SimSensors::new(SensorParams::default(), 5);
        let a = s.measure(&truth_at(0.001, 16_000_000), 16_700_000);
        let b = s.measure(&truth_at(0.002, 19_000_000), 16_760_000);
        assert_eq!(a.header.origin_ns, 16_000_000);
        assert_eq!(b.header.origin_ns, 19_000_000);
        assert_eq!(b.header.stamp_ns, 16_760_000);
        // The same truth read twice is the held sample, not a new one.
        let c = s.measure(&truth_at(0.003, 19_000_000), 17_700_000);
        assert_eq!(c.offset_a_m, b.offset_a_m);
        assert_eq!(c.header.origin_ns, 19_000_000);
    }

    /// A latency of three sample periods: each frame carries the sample
    /// taken three periods before, with that sample's own instant.
    #[test]
    fn a_latency_delays_the_samples_by_whole_periods() {
        let p = SensorParams {
            offset_noise_m: 0.0,
            offset_quantisation_m: 0.0,
            latency_us: 3000,
            ..SensorParams::default()
        };
        assert!(p.validate("sensors").is_ok());
        let mut s = SimSensors::new(p.clone(), 1);
        for k in 0..10u64 {
            let t = k * 1_000_000;
            let f = s.measure(&truth_at(k as f64 * 1e-3, t), t);
            let from = k.saturating_sub(3);
            assert_eq!(f.header.origin_ns, from * 1_000_000, "tick {k}");
            assert_eq!(f.offset_a_m[0], from as f64 * 1e-3);
            assert_eq!(f.header.stamp_ns, t);
        }
        let bad = SensorParams {
            latency_us: 1500,
            ..p
        };
        assert!(bad
            .validate("sensors")
            .unwrap_err()
            .to_string()
            .contains("latency-us"));
    }

    #[test]
    fn values_are_held_between_samples() {
        let p = SensorParams {
            sample_period_us: 2000,
            ..SensorParams::default()
        };
        let mut s = SimSensors::new(p, 3);
        let f0 = s.measure(&truth_at(0.001, 0), 0);
        let f1 = s.measure(&truth_at(0.002, 1_000_000), 1_000_000);
        let f2 = s.measure(&truth_at(0.002, 2_000_000), 2_000_000);
        assert_eq!(f1.offset_a_m, f0.offset_a_m);
        assert_eq!(f1.header.origin_ns, 0);
        assert!(f1.header.seq > f0.header.seq);
        assert_ne!(f2.offset_a_m, f0.offset_a_m);
        assert_eq!(f2.header.origin_ns, 2_000_000);
    }
}
