//! The benchmark folder's files: the summary, the merged histograms and
//! the plots.

use super::{names, report, BenchSummary, Merged};
use anyhow::Context;
use rt_core::NodeKind;
use std::path::Path;

pub(super) fn write_outputs(
    dir: &Path,
    s: &BenchSummary,
    merged: &Merged,
    floors: &[(String, NodeKind)],
    (freqs, resp): (&[f64], &[num_complex::Complex64]),
) -> anyhow::Result<()> {
    let path = dir.join("summary.json");
    std::fs::write(&path, serde_json::to_string_pretty(s)?)
        .with_context(|| format!("writing {}", path.display()))?;
    let path = dir.join("report.txt");
    std::fs::write(&path, report(s)).with_context(|| format!("writing {}", path.display()))?;

    // Latency by percentile, one curve per histogram, the budget a line.
    let curves = [
        "sensors -> controller",
        "controller -> actuators",
        "actuators -> plant",
        "end to end",
        "raw source -> relay",
        "raw relay -> sink",
        "raw end to end",
        "plant lateness",
        "sensors lateness",
        "supervisor lateness",
    ];
    let mut series = Vec::new();
    let names = names(floors);
    let key_of = |n: &str| names.iter().find(|(a, _)| a == n).map(|(_, k)| k.clone());
    let floor_names: Vec<String> = floors.iter().map(|(n, _)| format!("floor {n}")).collect();
    for (i, name) in curves
        .iter()
        .map(|s| s.to_string())
        .chain(floor_names)
        .enumerate()
    {
        let Some(h) = key_of(&name).and_then(|k| merged.get(&k)) else {
            continue;
        };
        let points: Vec<(f64, f64)> = h
            .iter_quantiles(2)
            .map(|v| {
                (
                    v.quantile_iterated_to(),
                    v.value_iterated_to() as f64 * 1e-3,
                )
            })
            .filter(|(q, _)| *q > 0.0 && *q < 1.0)
            .map(|(q, v)| (1.0 / (1.0 - q), v.max(1.0)))
            .collect();
        series.push(crate::plot::Series {
            label: name.clone(),
            points,
            dashed: name.starts_with("raw") || name.starts_with("floor"),
            colour: i,
        });
    }
    let budget = s.latency_budget_us.max(0.01);
    crate::plot::log_chart(
        &dir.join("latency.png"),
        &format!(
            "Latency by percentile ({} rounds, {:.0} s of each); budget {budget:.0} µs for {}° margin",
            s.rounds, s.duration_s, s.min_phase_margin_deg
        ),
        "1 / (1 - percentile)",
        "latency (µs)",
        &series,
        true,
        &[],
        &[(budget, "end-to-end budget".into())],
    )
    .map_err(|e| anyhow::anyhow!(e))?;

    // Bode plot of the closed loop: wheelset 1's offset against its
    // reference, in the curving state, with the verdict's delay.
    let mag: Vec<(f64, f64)> = freqs
        .iter()
        .zip(resp)
        .map(|(&f, z)| (f, 20.0 * z.norm().max(1e-9).log10()))
        .collect();
    let mut unwrapped = Vec::new();
    let mut prev = 0.0f64;
    let mut turns = 0.0;
    for (&f, z) in freqs.iter().zip(resp) {
        let mut p = z.arg().to_degrees() + turns;
        while p - prev > 180.0 {
            p -= 360.0;
            turns -= 360.0;
        }
        while p - prev < -180.0 {
            p += 360.0;
            turns += 360.0;
        }
        prev = p;
        unwrapped.push((f, p));
    }
    let req = vec![(s.requirement_hz, format!("{} Hz", s.requirement_hz))];
    crate::plot::log_chart(
        &dir.join("bode.png"),
        "Closed loop, wheelset 1: offset / reference, magnitude (curving, with the measured delay)",
        "frequency (Hz)",
        "|y / r| (dB)",
        &[crate::plot::Series {
            label: "|y / r|".into(),
            points: mag,
            dashed: false,
            colour: 0,
        }],
        false,
        &req,
        &[(-3.0 + 20.0 * resp[0].norm().log10(), "-3 dB of DC".into())],
    )
    .map_err(|e| anyhow::anyhow!(e))?;
    crate::plot::log_chart(
        &dir.join("bode-phase.png"),
        "Closed loop, wheelset 1: offset / reference, phase (curving, with the measured delay)",
        "frequency (Hz)",
        "phase (°)",
        &[crate::plot::Series {
            label: "arg y / r".into(),
            points: unwrapped,
            dashed: false,
            colour: 1,
        }],
        false,
        &req,
        &[],
    )
    .map_err(|e| anyhow::anyhow!(e))?;
    Ok(())
}
