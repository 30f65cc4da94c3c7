//! `summary.json`: the figures of a run, computed from its time series.

use crate::config::Config;
use crate::record::Row;
use crate::simrun::SimOutcome;
use serde::Serialize;

/// Per-wheelset figures.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct WheelsetSummary {
    /// Wheelset number, 1 = front of the front bogie.
    pub wheelset: usize,
    /// Mean lateral offset over the window.
    pub lateral_offset_mm_mean: f64,
    /// Largest lateral offset (signed, towards the outer rail) in the window.
    pub lateral_offset_mm_max: f64,
    /// Mean angle of attack over the window.
    pub angle_of_attack_mrad_mean: f64,
    /// Whether the flange touched the rail at any time in the run.
    pub flange_contact: bool,
    /// Largest flange force in the run.
    pub flange_force_kn_max: f64,
    /// Mean wear index of the outer wheel over the window.
    pub wear_index_outer_mean: f64,
    /// Mean wear index of the inner wheel over the window.
    pub wear_index_inner_mean: f64,
}

/// The whole summary.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Summary {
    /// `conventional` or `active`.
    pub vehicle: String,
    /// `sim` (simulation runtime) or `launch` (process mode).
    pub mode: String,
    /// Running speed.
    pub speed_kmh: f64,
    /// Eq. (7), a r0 / (λ R), in the sharpest curve for this vehicle's conicity.
    pub reference_offset_mm: f64,
    /// The analysis window.
    pub window_s: [f64; 2],
    /// Simulated duration.
    pub duration_s: f64,
    /// Simulated seconds per wall-clock second.
    pub realtime_factor: f64,
    /// SHA-256 of `timeseries.csv`.
    pub digest: String,
    /// Seed of the pseudo-random generators.
    pub seed: u64,
    /// How the wheelsets were steered: `passive` (primary suspension only;
    /// the active bogie's fail-safe state).
    pub actuation: String,
    /// Whether the outer wheel is the left one.
    pub outer_wheel: String,
    /// Creep coefficients used (MN).
    pub creep_coefficients_mn: [f64; 2],
    /// Per wheelset, front to rear.
    pub wheelsets: Vec<WheelsetSummary>,
}

fn in_window(rows: &[Row], w: [f64; 2]) -> impl Iterator<Item = &Row> {
    // A small tolerance so rows at the window's ends count despite rounding.
    rows.iter()
        .filter(move |r| r.t_s >= w[0] - 1e-9 && r.t_s <= w[1] + 1e-9)
}

fn mean(it: impl Iterator<Item = f64>) -> f64 {
    let (n, s) = it.fold((0usize, 0.0), |(n, s), v| (n + 1, s + v));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

/// Builds the summary of a run.
pub fn summarise(cfg: &Config, out: &SimOutcome, digest: &str, realtime_factor: f64) -> Summary {
    let w = cfg.run.window_s;
    // Towards the outer rail is +y for a right-hand curve, -y otherwise.
    let outward = if out.outer_is_left { 1.0 } else { -1.0 };
    let kappa = cfg.build_track().dominant_curvature_1pm().abs();
    let wheelsets = (0..4)
        .map(|i| {
            let win = || in_window(&out.rows, w).map(move |r| &r.wheelsets[i]);
            WheelsetSummary {
                wheelset: i + 1,
                lateral_offset_mm_mean: mean(win().map(|x| x.lateral_m * 1e3)),
                lateral_offset_mm_max: win()
                    .map(|x| outward * x.lateral_m * 1e3)
                    .fold(f64::NEG_INFINITY, f64::max)
                    * outward,
                angle_of_attack_mrad_mean: mean(win().map(|x| x.angle_of_attack_rad * 1e3)),
                flange_contact: out.rows.iter().any(|r| r.wheelsets[i].flange_n != 0.0),
                flange_force_kn_max: out
                    .rows
                    .iter()
                    .map(|r| r.wheelsets[i].flange_n.abs() * 1e-3)
                    .fold(0.0, f64::max),
                wear_index_outer_mean: mean(win().map(|x| x.outer.wear_index)),
                wear_index_inner_mean: mean(win().map(|x| x.inner.wear_index)),
            }
        })
        .collect();
    Summary {
        vehicle: out.variant.name().to_string(),
        mode: "sim".into(),
        speed_kmh: cfg.run.speed_kmh,
        reference_offset_mm: out
            .vehicle
            .pure_rolling_offset_m(cfg.vehicle.half_gauge_m, kappa)
            * 1e3,
        window_s: w,
        duration_s: cfg.run.duration_s,
        realtime_factor,
        digest: digest.to_string(),
        seed: cfg.run.seed,
        actuation: "passive".into(),
        outer_wheel: if out.outer_is_left { "left" } else { "right" }.into(),
        creep_coefficients_mn: [
            out.vehicle.creep.f11_n * 1e-6,
            out.vehicle.creep.f22_n * 1e-6,
        ],
        wheelsets,
    }
}
