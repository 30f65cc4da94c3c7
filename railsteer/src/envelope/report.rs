//! The envelope's report: its table and its plot.

use super::{EnvelopePoint, EnvelopeReport};

/// Wheelsets 1-4 as one word (`24`), or `-` for none.
fn wheelsets(w: &[usize]) -> String {
    if w.is_empty() {
        "-".to_string()
    } else {
        w.iter().map(|w| w.to_string()).collect()
    }
}

/// The report as a table: one row a point, then the worst of each figure.
pub fn table(r: &EnvelopeReport) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let opt = |x: Option<f64>, d: usize| x.map_or("-".to_string(), |v| format!("{v:.d$}"));
    let _ = writeln!(
        s,
        "operating envelope of the `{}` law (curvature from {}): {} points, {}",
        r.controller,
        r.curvature_source,
        r.points.len(),
        if r.pass { "PASS" } else { "FAIL" }
    );
    let c = &r.criteria;
    let _ = writeln!(
        s,
        "criteria: GM >= {} dB, PM >= {}°, delay margin >= {} ms, bandwidth >= {} Hz, peak <= {} dB \
         (no authority: creep using >= {:.0} % of friction, an actuator held short of its end stop (held: which) or a wheelset on its flange (fl: which), then stable and wear/p, each wheelset's \
         wear over that with the loop off, <= 1.02); a fault the supervisor latches fails a point",
        c.min_gain_margin_db,
        c.min_phase_margin_deg,
        c.min_delay_margin_ms,
        c.min_bandwidth_hz,
        c.max_peak_db,
        c.authority_utilisation * 100.0
    );
    let _ = writeln!(
        s,
        "{:>6} {:>7} {:>5} {:>5} {:>6} {:>5} {:>4} {:>4} {:>4} {:>6} {:>7} {:>7} {:>7} {:>6} {:>6} {:>4}  failed",
        "km/h",
        "R m",
        "mu",
        "lam",
        "a m/s2",
        "creep",
        "held",
        "fl",
        "auth",
        "GM dB",
        "PM deg",
        "DM ms",
        "bw Hz",
        "pk dB",
        "wear/p",
        "pass"
    );
    for p in &r.points {
        let _ = writeln!(
            s,
            "{:>6.0} {:>7} {:>5.2} {:>5.2} {:>6.2} {:>5.2} {:>4} {:>4} {:>4} {:>6} {:>7} {:>7} {:>7} {:>6} {:>6} {:>4}  {}",
            p.speed_kmh,
            p.radius_m.map_or("-".into(), |x| format!("{x:.0}")),
            p.mu,
            p.conicity,
            p.uncompensated_mps2,
            p.creep_utilisation_max,
            wheelsets(&p.stroke_held),
            wheelsets(&p.on_flange),
            if p.authority { "yes" } else { "no" },
            opt(p.gain_margin_db, 1),
            opt(p.phase_margin_deg, 1),
            opt(p.delay_margin_ms, 2),
            opt(p.bandwidth_hz, 2),
            opt(p.peak_db, 2),
            opt(p.wear_ratio_to_passive, 2),
            if p.pass { "ok" } else { "FAIL" },
            p.failed.join(", ")
        );
    }
    let with = || r.points.iter().filter(|p| p.authority);
    let worst = |f: &dyn Fn(&EnvelopePoint) -> Option<f64>, low: bool| {
        with()
            .filter_map(|p| f(p).map(|v| (v, p)))
            .min_by(|a, b| {
                if low {
                    a.0.total_cmp(&b.0)
                } else {
                    b.0.total_cmp(&a.0)
                }
            })
            .map_or("-".to_string(), |(v, p)| {
                format!(
                    "{v:.2} at {} km/h, {}, mu {}, conicity {}",
                    p.speed_kmh,
                    p.radius_m
                        .map_or("straight".into(), |x| format!("R {x:.0} m")),
                    p.mu,
                    p.conicity
                )
            })
    };
    let _ = writeln!(
        s,
        "worst gain margin (dB):   {}",
        worst(&|p| p.gain_margin_db, true)
    );
    let _ = writeln!(
        s,
        "worst phase margin (deg): {}",
        worst(&|p| p.phase_margin_deg, true)
    );
    let _ = writeln!(
        s,
        "worst delay margin (ms):  {}",
        worst(&|p| p.delay_margin_ms, true)
    );
    let _ = writeln!(
        s,
        "lowest bandwidth (Hz):    {}",
        worst(&|p| p.bandwidth_hz, true)
    );
    let _ = writeln!(
        s,
        "highest peak (dB):        {}",
        worst(&|p| p.peak_db, false)
    );
    s
}

/// A figure of the envelope: bandwidth and phase margin against speed, for
/// straight track and each radius the worst (solid) and the best (dashed)
/// over friction and conicity at each speed, points with authority only;
/// the criterion as a black dashed line.
pub fn plot(r: &EnvelopeReport, path: &std::path::Path) -> Result<(), String> {
    use crate::plot::{line_chart, Panel, Series};
    let mut radii: Vec<Option<f64>> = Vec::new();
    let mut speeds: Vec<f64> = Vec::new();
    for p in &r.points {
        if !radii.contains(&p.radius_m) {
            radii.push(p.radius_m);
        }
        if !speeds.contains(&p.speed_kmh) {
            speeds.push(p.speed_kmh);
        }
    }
    let (lo, hi) = speeds
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    let panel = |title: &str, unit: &str, f: &dyn Fn(&EnvelopePoint) -> Option<f64>, limit: f64| {
        let mut series = Vec::new();
        for (k, rad) in radii.iter().enumerate() {
            let name = rad.map_or("straight".to_string(), |x| format!("R {x:.0} m"));
            let spread: Vec<(f64, f64, f64)> = speeds
                .iter()
                .filter_map(|&v| {
                    let vals: Vec<f64> = r
                        .points
                        .iter()
                        .filter(|p| p.radius_m == *rad && p.speed_kmh == v && p.authority)
                        .filter_map(f)
                        .collect();
                    let min = vals.iter().copied().fold(f64::INFINITY, f64::min);
                    let max = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    (!vals.is_empty()).then_some((v, min, max))
                })
                .collect();
            series.push(Series {
                label: format!("{name}, worst"),
                points: spread.iter().map(|&(v, min, _)| (v, min)).collect(),
                dashed: false,
                colour: k,
            });
            series.push(Series {
                label: format!("{name}, best"),
                points: spread.iter().map(|&(v, _, max)| (v, max)).collect(),
                dashed: true,
                colour: k,
            });
        }
        series.push(Series {
            label: format!("criterion {limit} {unit}"),
            points: vec![(lo, limit), (hi, limit)],
            dashed: true,
            colour: 6,
        });
        Panel {
            title: title.into(),
            y_label: unit.into(),
            series,
        }
    };
    line_chart(
        path,
        "speed (km/h)",
        &[
            panel(
                "reference bandwidth (-3 dB of DC)",
                "Hz",
                &|p| p.bandwidth_hz,
                r.criteria.min_bandwidth_hz,
            ),
            panel(
                "phase margin with the loop delay",
                "deg",
                &|p| p.phase_margin_deg,
                r.criteria.min_phase_margin_deg,
            ),
        ],
    )
}
