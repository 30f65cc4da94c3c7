//! `railsteer analyze trim`: a search for the two-dof law's
//! `reference-trim` on the configured scenario.
//!
//! Each candidate is a simulation of the active car; the conventional car
//! on the same scenario is the yardstick of the per-wheel wear reduction.
//! The search ranks a trim first by whether every wheel's wear falls by
//! at least `min-cut` % against the conventional car (the requirement),
//! then by the objective (the car's total wear by default). It is a
//! compass search: from the configured trim, each
//! wheelset's trim is tried a step either way (all eight at once, on
//! every core); the best that improves the objective is taken, and when
//! none does the step halves, down to `min_step`. A candidate whose run
//! latched a fault or ended passive is never taken. The runs are
//! deterministic, so the search is too.

use crate::compare::reduction as cut;
use crate::summary::{summarise, Summary};
use crate::sweep;
use controller::two_dof::REFERENCE_TRIM_LIMIT;
use controller::ControllerKind;
use plant::Variant;
use rt_core::msg::WHEELSETS;
use serde::Serialize;
use stack::config::Config;
use stack::simrun;

/// What the search minimises or maximises, once every wheel meets
/// [`Settings::min_cut_pct`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Objective {
    /// The least sum of the eight wheels' wear indices (the material the
    /// car loses).
    Total,
    /// The least wear index of the most worn wheel (what sets the
    /// reprofiling interval).
    MostWorn,
    /// The largest wear reduction against the conventional car of the
    /// worst wheel, inner or outer (the per-wheel requirement's own
    /// measure; flat over wide ranges of trim, so it wanders there).
    WorstCut,
}

impl Objective {
    /// The kebab-case name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Objective::Total => "total",
            Objective::MostWorn => "most-worn",
            Objective::WorstCut => "worst-cut",
        }
    }
}

/// One trim, run.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Candidate {
    /// `reference-trim`, wheelsets 1-4.
    pub trim: [f64; WHEELSETS],
    /// Whether the run stayed active without a fault: only such a run
    /// can be taken.
    pub admissible: bool,
    /// The faults the run latched (by code).
    pub faults: Vec<String>,
    /// Wear reduction against the conventional car per wheelset, outer
    /// wheel, %.
    pub cut_outer_pct: [f64; WHEELSETS],
    /// The same, inner wheel.
    pub cut_inner_pct: [f64; WHEELSETS],
    /// The smallest of the eight.
    pub worst_cut_pct: f64,
    /// The most worn wheel's wear index.
    pub most_worn: f64,
    /// The eight wheels' wear indices summed.
    pub total_wear: f64,
    /// Largest actuator force of the run, kN.
    pub force_kn_max: f64,
    /// Largest actuator stroke of the run, mm.
    pub stroke_mm_max: f64,
}

impl Candidate {
    /// The candidate's rank, larger is better, compared as a pair: a
    /// trim that meets `min_cut_pct` on every wheel ranks above every
    /// one that does not, which rank by their worst cut; those that meet
    /// it rank by the objective. An inadmissible run has none.
    pub fn score(&self, o: Objective, min_cut_pct: f64) -> Option<(u8, f64)> {
        if !self.admissible {
            return None;
        }
        if o == Objective::WorstCut {
            return Some((1, self.worst_cut_pct));
        }
        if self.worst_cut_pct < min_cut_pct {
            return Some((0, self.worst_cut_pct));
        }
        Some((
            1,
            match o {
                Objective::MostWorn => -self.most_worn,
                _ => -self.total_wear,
            },
        ))
    }

    /// Whether this candidate ranks above `other` by more than rounding.
    fn beats(&self, other: &Candidate, o: Objective, min_cut_pct: f64) -> bool {
        match (self.score(o, min_cut_pct), other.score(o, min_cut_pct)) {
            (Some(a), Some(b)) if a.0 != b.0 => a.0 > b.0,
            (Some(a), Some(b)) => a.1 > b.1 + 1e-6 * b.1.abs().max(1e-3),
            (Some(_), None) => true,
            _ => false,
        }
    }
}

/// The search's settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Settings {
    /// What is optimised once every wheel meets `min_cut_pct`.
    pub objective: Objective,
    /// The wear reduction against the conventional car every wheel must
    /// have before the objective counts, % (until then the search raises
    /// the worst wheel's).
    pub min_cut_pct: f64,
    /// The first step, as a fraction of Eq. (7).
    pub step: f64,
    /// The search stops when the step falls below this.
    pub min_step: f64,
    /// The search stops after this many candidates at most.
    pub max_runs: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            objective: Objective::Total,
            min_cut_pct: 95.0,
            step: 0.04,
            min_step: 0.005,
            max_runs: 400,
        }
    }
}

/// The search's result.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TrimReport {
    /// The settings.
    pub settings: Settings,
    /// The conventional car's wear indices per wheelset, outer and inner.
    pub conventional_wear: [(f64, f64); WHEELSETS],
    /// The configured trim, run.
    pub start: Candidate,
    /// Every trim the search took, in order, the start first.
    pub path: Vec<Candidate>,
    /// The best trim found.
    pub best: Candidate,
    /// Simulations of the active car run.
    pub runs: usize,
}

/// Why a search cannot start.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TrimError {
    /// The configured law is not the one the trim belongs to.
    #[error(
        "`controller.kind` is `{0}`: `reference-trim` is the two-dof law's (set `kind = \"two-dof\"`)"
    )]
    NotTwoDof(&'static str),
    /// A setting out of range.
    #[error("{0}")]
    Setting(rt_core::param::ParamError),
    /// The scenario gives the yardstick nothing to measure.
    #[error(
        "the conventional car does not wear on this scenario (no curve in `[track]`, or none in the \
         analysis window `run.window-s`): there is nothing to measure a trim against"
    )]
    NoWear,
}

/// A conventional wheel's wear index below this counts as none.
const NO_WEAR: f64 = 1e-6;

fn wear(s: &Summary) -> [(f64, f64); WHEELSETS] {
    std::array::from_fn(|w| {
        let x = &s.wheelsets[w];
        (x.wear_index_outer_mean, x.wear_index_inner_mean)
    })
}

/// Runs the active car with `trim` on `cfg` and measures it against the
/// conventional car's `conventional` wear.
pub fn evaluate(
    cfg: &Config,
    conventional: &[(f64, f64); WHEELSETS],
    trim: [f64; WHEELSETS],
) -> Candidate {
    let mut cfg = cfg.clone();
    cfg.controller.two_dof.reference_trim = trim;
    let out = simrun::run(&cfg, Variant::Active);
    let s = summarise(&cfg, &out, "", 0.0);
    let a = wear(&s);
    let cut_outer_pct = std::array::from_fn(|w| cut(a[w].0, conventional[w].0));
    let cut_inner_pct = std::array::from_fn(|w| cut(a[w].1, conventional[w].1));
    let all = a.iter().flat_map(|&(o, i)| [o, i]);
    let admissible = s.faults.is_empty() && s.supervisor_mode_final.as_deref() == Some("active");
    Candidate {
        trim,
        admissible,
        faults: s.faults.iter().map(|f| f.code.clone()).collect(),
        worst_cut_pct: cut_outer_pct
            .iter()
            .chain(&cut_inner_pct)
            .copied()
            .fold(f64::INFINITY, f64::min),
        cut_outer_pct,
        cut_inner_pct,
        most_worn: all.clone().fold(0.0, f64::max),
        total_wear: all.sum(),
        force_kn_max: s
            .wheelsets
            .iter()
            .filter_map(|w| w.actuator_force_kn_max)
            .fold(0.0, f64::max),
        stroke_mm_max: s
            .wheelsets
            .iter()
            .filter_map(|w| w.actuator_stroke_mm_max)
            .fold(0.0, f64::max),
    }
}

/// Searches for the best trim on `cfg`'s scenario, from `cfg`'s own trim:
/// the first to cut every wheel's wear by `settings.min_cut_pct`, then the
/// best by `settings.objective` (see [`Candidate::score`]).
pub fn search(cfg: &Config, settings: Settings) -> Result<TrimReport, TrimError> {
    if cfg.controller.kind != ControllerKind::TwoDof {
        return Err(TrimError::NotTwoDof(cfg.controller.kind.name()));
    }
    let check = |key: &str, v: f64, lo: f64, hi: f64| {
        rt_core::param::check_range(key, v, lo, hi).map_err(TrimError::Setting)
    };
    check("--step", settings.step, 1e-4, REFERENCE_TRIM_LIMIT)?;
    check("--min-step", settings.min_step, 1e-4, settings.step)?;
    check("--min-cut", settings.min_cut_pct, -1e6, 100.0)?;
    let conventional = wear(&summarise(
        cfg,
        &simrun::run(cfg, Variant::Conventional),
        "",
        0.0,
    ));
    if conventional.iter().all(|&(o, i)| o.max(i) < NO_WEAR) {
        return Err(TrimError::NoWear);
    }
    let o = settings.objective;
    let start = evaluate(cfg, &conventional, cfg.controller.two_dof.reference_trim);
    let mut runs = 1;
    let mut best = start.clone();
    let mut path = vec![start.clone()];
    let mut step = settings.step;
    while step >= settings.min_step - 1e-12 && runs < settings.max_runs {
        let trims: Vec<[f64; WHEELSETS]> = (0..WHEELSETS)
            .flat_map(|w| [step, -step].map(|s| (w, s)))
            .filter_map(|(w, s)| {
                let mut t = best.trim;
                // Rounded to a millionth, so the same trim is the same bits
                // however it was reached.
                t[w] = ((t[w] + s) * 1e6).round() / 1e6;
                (t[w].abs() <= REFERENCE_TRIM_LIMIT + 1e-12).then_some(t)
            })
            .take(settings.max_runs - runs)
            .collect();
        runs += trims.len();
        let tried = sweep::par_map("trims", &trims, |t| evaluate(cfg, &conventional, *t));
        // The first candidate that beats the best so far, and then only a
        // better one: ties keep the earlier wheelset and the plus step.
        let mut better: Option<Candidate> = None;
        for c in tried {
            if c.beats(better.as_ref().unwrap_or(&best), o, settings.min_cut_pct) {
                better = Some(c);
            }
        }
        match better {
            Some(c) => {
                best = c;
                path.push(best.clone());
            }
            None => step /= 2.0,
        }
    }
    Ok(TrimReport {
        settings,
        conventional_wear: conventional,
        start,
        path,
        best,
        runs,
    })
}

fn row(c: &Candidate) -> String {
    let t: Vec<String> = c.trim.iter().map(|t| format!("{t:+.3}")).collect();
    let cuts: Vec<String> = (0..WHEELSETS)
        .map(|w| format!("{:.1}/{:.1}", c.cut_outer_pct[w], c.cut_inner_pct[w]))
        .collect();
    format!(
        "[{}]  {:>6.2} %  {:>8.4}  {:>7.4}  {:>6.2}  {:>6.2}  {}  {}\n",
        t.join(", "),
        c.worst_cut_pct,
        c.most_worn,
        c.total_wear,
        c.force_kn_max,
        c.stroke_mm_max,
        cuts.join("  "),
        if c.admissible {
            String::new()
        } else {
            format!("not admissible: {}", c.faults.join(", "))
        }
    )
}

/// The report as a table, with the config lines of the best trim.
pub fn table(r: &TrimReport) -> String {
    let mut s = format!(
        "reference-trim search: {}, every wheel cut by at least {} % first ({} runs of the active car)\n\n",
        r.settings.objective.name(),
        r.settings.min_cut_pct,
        r.runs
    );
    s += "trim (wheelsets 1-4)                    worst cut  most worn  total   kN max  mm max  cut outer/inner %, wheelsets 1-4\n";
    for (k, c) in r.path.iter().enumerate() {
        s += &format!("{:<5}", if k == 0 { "start" } else { "" });
        s += &row(c);
    }
    s += "\nbest:\n";
    s += &row(&r.best);
    let t: Vec<String> = r.best.trim.iter().map(|t| format!("{t}")).collect();
    s += &format!(
        "\n[controller.two-dof]\nreference-trim = [{}]\n",
        t.join(", ")
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_two_dof_law_has_a_trim() {
        let mut cfg = Config::baseline();
        cfg.controller.kind = ControllerKind::Paper;
        let e = search(&cfg, Settings::default()).unwrap_err();
        assert_eq!(e, TrimError::NotTwoDof("paper"));
        assert!(e.to_string().contains("controller.kind"), "{e}");
    }

    #[test]
    fn an_inadmissible_run_scores_nothing_and_scores_order_by_objective() {
        let c = Candidate {
            trim: [0.0; 4],
            admissible: true,
            faults: vec![],
            cut_outer_pct: [99.0; 4],
            cut_inner_pct: [97.0; 4],
            worst_cut_pct: 97.0,
            most_worn: 0.02,
            total_wear: 0.1,
            force_kn_max: 10.0,
            stroke_mm_max: 20.0,
        };
        assert_eq!(c.score(Objective::WorstCut, 95.0), Some((1, 97.0)));
        assert_eq!(c.score(Objective::MostWorn, 95.0), Some((1, -0.02)));
        assert_eq!(c.score(Objective::Total, 95.0), Some((1, -0.1)));
        // Below the required cut, the worst cut ranks it, below any that
        // meets it, however much less it wears.
        let short = Candidate {
            worst_cut_pct: 94.0,
            total_wear: 0.01,
            ..c.clone()
        };
        assert_eq!(short.score(Objective::Total, 95.0), Some((0, 94.0)));
        assert!(c.beats(&short, Objective::Total, 95.0));
        assert!(!short.beats(&c, Objective::Total, 95.0));
        let bad = Candidate {
            admissible: false,
            ..c.clone()
        };
        assert_eq!(bad.score(Objective::WorstCut, 95.0), None);
        assert!(short.beats(&bad, Objective::Total, 95.0));
        assert!(!bad.beats(&short, Objective::Total, 95.0));
        // A rounding's worth is no improvement.
        let same = Candidate {
            total_wear: 0.1 * (1.0 - 1e-9),
            ..c.clone()
        };
        assert!(!same.beats(&c, Objective::Total, 95.0));
    }
}
