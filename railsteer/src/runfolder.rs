//! The run folder: one new directory per run, holding the effective config,
//! the time series, the plots and the summary.

use crate::plot::{line_chart, Panel, Series};
use crate::summary::{summarise, Summary};
use sha2::{Digest, Sha256};
use stack::config::Config;
use stack::record::{to_csv, Row, WheelsetRow};
use stack::simrun::SimOutcome;
use std::path::{Path, PathBuf};

/// The file a launch writes into its run folder with its iceoryx2 prefix:
/// what marks a folder as a launch's (`reset` finds the run's services by
/// it, `monitor` and `reset` refuse a folder without it).
pub const LAUNCH_PREFIX_FILE: &str = "prefix";

/// Why a run folder could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RunFolderError {
    /// A file or directory could not be written.
    #[error("cannot write {path}: {error}")]
    Io {
        /// The path.
        path: PathBuf,
        /// What the OS said.
        error: std::io::Error,
    },
    /// A plot could not be drawn.
    #[error("cannot draw plot: {0}")]
    Plot(String),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> RunFolderError + '_ {
    move |error| RunFolderError::Io {
        path: path.to_path_buf(),
        error,
    }
}

/// Creates `parent/<stem>-NNN` with the first free NNN.
pub fn new_run_dir(parent: &Path, stem: &str) -> Result<PathBuf, RunFolderError> {
    std::fs::create_dir_all(parent).map_err(io(parent))?;
    for n in 1..100_000 {
        let dir = parent.join(format!("{stem}-{n:03}"));
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io(&dir)(e)),
        }
    }
    Err(io(parent)(std::io::Error::other("no free run folder name")))
}

/// SHA-256 of some bytes, as lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn write(path: &Path, text: &str) -> Result<(), RunFolderError> {
    std::fs::write(path, text).map_err(io(path))
}

/// Writes config, time series, plots and summary of a simulation run into
/// `dir`, and returns the summary.
pub fn write_sim_run(
    dir: &Path,
    cfg: &Config,
    out: &SimOutcome,
    realtime_factor: f64,
) -> Result<Summary, RunFolderError> {
    write(&dir.join("config.toml"), &cfg.to_toml())?;
    let csv = to_csv(&out.rows);
    write(&dir.join("timeseries.csv"), &csv)?;
    let summary = summarise(cfg, out, &sha256_hex(csv.as_bytes()), realtime_factor);
    write_plots(dir, &[(out.variant.name(), &out.rows)])?;
    let json = serde_json::to_string_pretty(&summary).expect("a summary always serialises");
    write(&dir.join("summary.json"), &(json + "\n"))?;
    Ok(summary)
}

/// Writes time series, plots, attestation and summary of a launch into
/// `dir` (the config and the nodes' files are there already), and returns
/// the summary.
pub fn write_launch_run(
    dir: &Path,
    cfg: &Config,
    out: &SimOutcome,
    launch: crate::summary::LaunchSummary,
) -> Result<Summary, RunFolderError> {
    // Behind a UDP link to an external box there are no plant rows: the
    // vehicle's time series is the box's, and the summary has the nodes'.
    let plant = !out.rows.is_empty();
    let csv = to_csv(&out.rows);
    if plant {
        write(&dir.join("timeseries.csv"), &csv)?;
    }
    // A launch runs in real time by construction.
    let mut summary = summarise(cfg, out, &sha256_hex(csv.as_bytes()), 1.0);
    summary.mode = "launch".into();
    if !plant {
        summary.wheelsets.clear();
    }
    let att = serde_json::to_string_pretty(&launch.attestation).expect("plain data serialises");
    write(&dir.join("attestation.json"), &(att + "\n"))?;
    summary.launch = Some(launch);
    if plant {
        write_plots(dir, &[(out.variant.name(), &out.rows)])?;
    }
    let json = serde_json::to_string_pretty(&summary).expect("a summary always serialises");
    write(&dir.join("summary.json"), &(json + "\n"))?;
    Ok(summary)
}

/// The paper-style figures of one or more runs (several runs: the second is
/// dashed, so two vehicles compare on one figure).
pub fn write_plots(dir: &Path, runs: &[(&str, &[Row])]) -> Result<(), RunFolderError> {
    type Pick = fn(&WheelsetRow) -> f64;
    let panel = |title: &str, y_label: &str, pick: Pick| Panel {
        title: title.to_string(),
        y_label: y_label.to_string(),
        series: runs
            .iter()
            .enumerate()
            .flat_map(|(k, (name, rows))| {
                (0..4).map(move |i| Series {
                    label: if runs.len() > 1 {
                        format!("{name} ws{}", i + 1)
                    } else {
                        format!("wheelset {}", i + 1)
                    },
                    points: rows
                        .iter()
                        .map(|r| (r.t_s, pick(&r.wheelsets[i])))
                        .collect(),
                    dashed: k > 0,
                    colour: i,
                })
            })
            .collect(),
    };
    let figures: [(&str, Vec<Panel>); 4] = [
        (
            "lateral_offset.png",
            vec![
                panel(
                    "Lateral displacement of the wheelsets (Fig. 7a / 10a)",
                    "lateral offset (mm)",
                    |w| w.lateral_m * 1e3,
                ),
                panel(
                    "Angle of attack of the wheelsets (Fig. 7b / 10b)",
                    "angle of attack (mrad)",
                    |w| w.angle_of_attack_rad * 1e3,
                ),
            ],
        ),
        (
            "creepage_outer.png",
            vec![
                panel(
                    "Lateral creepage, outer wheels (Fig. 8a / 11a)",
                    "lateral creepage (-)",
                    |w| w.outer.xi_y,
                ),
                panel(
                    "Longitudinal creepage, outer wheels (Fig. 8b / 11b)",
                    "longitudinal creepage (-)",
                    |w| w.outer.xi_x,
                ),
            ],
        ),
        (
            "creep_force_outer.png",
            vec![
                panel(
                    "Lateral creep force, outer wheels (Fig. 9a / 12a)",
                    "lateral creep force (kN)",
                    |w| w.outer.fy_n * 1e-3,
                ),
                panel(
                    "Longitudinal creep force, outer wheels (Fig. 9b / 12b)",
                    "longitudinal creep force (kN)",
                    |w| w.outer.fx_n * 1e-3,
                ),
            ],
        ),
        (
            "wear_index.png",
            vec![
                panel(
                    "Wear index, outer wheels (Fig. 13)",
                    "wear index (-)",
                    |w| w.outer.wear_index,
                ),
                panel(
                    "Wear index, inner wheels (Fig. 13)",
                    "wear index (-)",
                    |w| w.inner.wear_index,
                ),
            ],
        ),
    ];
    for (name, panels) in figures {
        line_chart(&dir.join(name), "time (s)", &panels).map_err(RunFolderError::Plot)?;
    }
    // The active bogie's actuators (the paper's Fig. 14 and 15), and its
    // offsets against their references.
    if let Some((name, rows)) = runs
        .iter()
        .find(|(_, r)| r.first().is_some_and(|x| x.active.is_some()))
    {
        let series = |pick: fn(&stack::record::ActuationRow) -> f64| -> Vec<Series> {
            (0..4)
                .map(|i| Series {
                    label: format!("actuator {}", i + 1),
                    points: rows
                        .iter()
                        .filter_map(|r| r.active.map(|a| (r.t_s, pick(&a.wheelsets[i]))))
                        .collect(),
                    dashed: false,
                    colour: i,
                })
                .collect()
        };
        let stroke = Panel {
            title: format!("Actuator stroke, {name} (Fig. 14)"),
            y_label: "stroke (mm)".into(),
            series: series(|a| a.stroke_m * 1e3),
        };
        let force = Panel {
            title: format!("Actuator force, {name} (Fig. 15)"),
            y_label: "force (kN)".into(),
            series: series(|a| a.force_n.abs() * 1e-3),
        };
        line_chart(&dir.join("actuators.png"), "time (s)", &[stroke, force])
            .map_err(RunFolderError::Plot)?;
        let mut tracking = Vec::new();
        for i in 0..4 {
            tracking.push(Series {
                label: format!("wheelset {}", i + 1),
                points: rows
                    .iter()
                    .map(|r| (r.t_s, r.wheelsets[i].lateral_m * 1e3))
                    .collect(),
                dashed: false,
                colour: i,
            });
            tracking.push(Series {
                label: format!("reference {}", i + 1),
                points: rows
                    .iter()
                    .filter_map(|r| r.active.map(|a| (r.t_s, a.wheelsets[i].reference_m * 1e3)))
                    .collect(),
                dashed: true,
                colour: i,
            });
        }
        let panel = Panel {
            title: format!("Lateral offset against the Eq. (7) reference, {name} (Fig. 10a)"),
            y_label: "lateral offset (mm)".into(),
            series: tracking,
        };
        line_chart(&dir.join("tracking.png"), "time (s)", &[panel])
            .map_err(RunFolderError::Plot)?;
    }
    Ok(())
}
