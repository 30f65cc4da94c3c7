//! `railsteer compare`: conventional and active vehicle on one scenario.

use anyhow::Context;
use railsteer::compare::{compare, Comparison};
use railsteer::runfolder::new_run_dir;

/// Options of `railsteer compare`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    run: super::RunArgs,
}

/// Runs `railsteer compare`; returns the exit code: 0, or the launch's
/// [`EXIT_FAULT_LATCHED`](super::launch::EXIT_FAULT_LATCHED) when the
/// supervisor latched a fault on the active vehicle (its figures are then
/// those of a car that ran passive from the fault on).
pub fn run(args: Args) -> anyhow::Result<u8> {
    let args = args.run;
    let cfg = args.load()?;
    let dir = new_run_dir(&args.out, "compare")?;
    let start = super::wall_now();
    let clock = move || super::wall_seconds_since(start);
    let cmp = compare(&cfg, &dir, &clock)
        .with_context(|| format!("writing comparison folder {}", dir.display()))?;
    if args.json {
        railsteer::outln!("{}", serde_json::to_string_pretty(&cmp)?);
    } else {
        print_table(&cmp, &dir);
    }
    for (s, sub) in [(&cmp.conventional, "conventional"), (&cmp.active, "active")] {
        if let Some(e) = s.diverged(&dir.join(sub)) {
            return Err(e);
        }
    }
    Ok(if cmp.active.faults.is_empty() {
        0
    } else {
        super::launch::EXIT_FAULT_LATCHED
    })
}

fn print_table(c: &Comparison, dir: &std::path::Path) {
    let (a, v) = (&c.active, &c.conventional);
    railsteer::outln!(
        "{} km/h; means over {} s .. {} s; active controller: {}; supervisor at the end: {}",
        a.speed_kmh,
        a.window_s[0],
        a.window_s[1],
        a.controller.as_deref().unwrap_or("none"),
        a.supervisor_mode_final.as_deref().unwrap_or("none")
    );
    railsteer::outln!();
    railsteer::outln!("          offset mean (mm)           flange        wear outer              wear inner          active");
    railsteer::outln!("wheelset  conv.   active  (ref.)   conv. active  conv.  active  cut      conv.  active  cut      force kN  stroke mm  error mm rms");
    for ((wc, wa), r) in v
        .wheelsets
        .iter()
        .zip(&a.wheelsets)
        .zip(&c.wear_index_reduction_pct)
    {
        railsteer::outln!(
            "{:>8}  {:>5.2}  {:>6.2}  {:>6}   {:>5} {:>6}  {:>5.3}  {:>6.4}  {:>5.1}%  {:>5.3}  {:>6.4}  {:>5.1}%  {:>8.2}  {:>9.2}  {:>12.3}",
            wc.wheelset,
            wc.lateral_offset_mm_mean,
            wa.lateral_offset_mm_mean,
            wa.reference_offset_mm_mean
                .map_or("-".to_string(), |r| format!("({r:.2})")),
            if wc.flange_contact { "yes" } else { "no" },
            if wa.flange_contact { "yes" } else { "no" },
            wc.wear_index_outer_mean,
            wa.wear_index_outer_mean,
            r.outer,
            wc.wear_index_inner_mean,
            wa.wear_index_inner_mean,
            r.inner,
            wa.actuator_force_kn_max.unwrap_or(0.0),
            wa.actuator_stroke_mm_max.unwrap_or(0.0),
            wa.tracking_error_mm_rms.unwrap_or(f64::NAN),
        );
    }
    if let Some(wc) = v.wheelsets.first() {
        railsteer::outln!();
        railsteer::outln!(
            "track forces over the run     Y/Q max (Nadal {:.2})   dQ/Q max (limit {:.2})   sum Y kN max (Prud'homme {:.1})",
            wc.nadal_limit, wc.wheel_unloading_limit, wc.prudhomme_limit_kn
        );
        railsteer::outln!("wheelset                      conv.   active          conv.   active           conv.   active");
        for (wc, wa) in v.wheelsets.iter().zip(&a.wheelsets) {
            railsteer::outln!(
                "{:>8}                      {:>5.3}   {:>6.3}          {:>5.3}   {:>6.3}           {:>5.1}   {:>6.1}",
                wc.wheelset,
                wc.derailment_quotient_max,
                wa.derailment_quotient_max,
                wc.wheel_unloading_max,
                wa.wheel_unloading_max,
                wc.track_shift_force_kn_max,
                wa.track_shift_force_kn_max,
            );
        }
    }
    if !a.faults.is_empty() {
        railsteer::outln!();
        for f in &a.faults {
            railsteer::outln!("{f}");
        }
    }
    railsteer::outln!();
    railsteer::outln!("comparison folder: {}", dir.display());
}
