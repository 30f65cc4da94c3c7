//! `railsteer compare`: both vehicles on one scenario, side by side.

use crate::runfolder::{write_plots, write_sim_run, RunFolderError};
use crate::summary::Summary;
use plant::Variant;
use serde::Serialize;
use stack::config::Config;
use stack::simrun;
use std::path::Path;

/// The wear index reduction of one wheelset's wheels.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct WearReduction {
    /// Wheelset number, 1 = front.
    pub wheelset: usize,
    /// 100 (1 - active / conventional) for the outer wheel.
    pub outer: f64,
    /// The same for the inner wheel.
    pub inner: f64,
}

/// The comparison summary.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Comparison {
    /// The conventional vehicle's summary.
    pub conventional: Summary,
    /// The active vehicle's summary.
    pub active: Summary,
    /// Wear index reduction per wheel, in percent.
    pub wear_index_reduction_pct: Vec<WearReduction>,
}

/// 100 (1 - active / conventional): a wear index's reduction in percent
/// (0 where the conventional wheel does not wear).
pub fn reduction(active: f64, conventional: f64) -> f64 {
    if conventional > 0.0 {
        100.0 * (1.0 - active / conventional)
    } else {
        0.0
    }
}

/// Runs both vehicles, one per core, and writes `dir/conventional/`,
/// `dir/active/` (full run folders), the figures with both vehicles and
/// `dir/summary.json`. `wall_clock` times each run for its realtime factor.
pub fn compare(
    cfg: &Config,
    dir: &Path,
    wall_clock: &(dyn Fn() -> f64 + Sync),
) -> Result<Comparison, RunFolderError> {
    let one = |variant: Variant| {
        let t0 = wall_clock();
        let out = simrun::run(cfg, variant);
        let factor = cfg.run.duration_s / (wall_clock() - t0).max(1e-9);
        let sub = dir.join(variant.name());
        std::fs::create_dir_all(&sub).map_err(|error| RunFolderError::Io {
            path: sub.clone(),
            error,
        })?;
        let summary = write_sim_run(&sub, cfg, &out, factor)?;
        Ok::<_, RunFolderError>((summary, out))
    };
    let (conventional, active) =
        rayon::join(|| one(Variant::Conventional), || one(Variant::Active));
    let ((conventional, conventional_out), (active, active_out)) = (conventional?, active?);
    let mut summaries = vec![conventional, active];
    let outcomes = [conventional_out, active_out];
    write_plots(
        dir,
        &[
            ("conventional", &outcomes[0].rows),
            ("active", &outcomes[1].rows),
        ],
    )?;
    let active = summaries.pop().expect("two runs");
    let conventional = summaries.pop().expect("two runs");
    let wear_index_reduction_pct = conventional
        .wheelsets
        .iter()
        .zip(&active.wheelsets)
        .map(|(c, a)| WearReduction {
            wheelset: c.wheelset,
            outer: reduction(a.wear_index_outer_mean, c.wear_index_outer_mean),
            inner: reduction(a.wear_index_inner_mean, c.wear_index_inner_mean),
        })
        .collect();
    let cmp = Comparison {
        conventional,
        active,
        wear_index_reduction_pct,
    };
    let path = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&cmp).expect("a comparison always serialises");
    std::fs::write(&path, json + "\n").map_err(|error| RunFolderError::Io { path, error })?;
    Ok(cmp)
}
