//! `railsteer analyze stability`: eigenvalues, modes and critical speeds of
//! the passive vehicle on straight track.

use plant::stability::{critical_speed, modes};
use plant::{Variant, Vehicle};
use serde::Serialize;
use std::path::PathBuf;

/// Analyses of the vehicle model.
#[derive(clap::Subcommand)]
pub enum Analysis {
    /// Linear stability on straight track: the modes at the run speed and
    /// the critical (hunting) speed of each bogie variant.
    Stability {
        /// A config file; every key left out keeps its default.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Speed at which to list the modes [default: the config's run speed].
        #[arg(long, allow_negative_numbers = true)]
        speed_kmh: Option<f64>,
        /// Highest speed searched for the critical speed.
        #[arg(long, default_value_t = 600.0, allow_negative_numbers = true)]
        max_speed_kmh: f64,
        /// Print JSON instead of tables.
        #[arg(long)]
        json: bool,
    },
    /// The closed steering loop of each control law, linearised on straight
    /// track and in the curving state: stable or not, least damped modes.
    Control {
        /// A config file; every key left out keeps its default.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Time into the run at which the curving state is taken.
        #[arg(long, default_value_t = 20.0, allow_negative_numbers = true)]
        at_s: f64,
        /// Only this law (`paper`, `feedforward` or `two-dof`), with its timing
        /// margins: the loop delay and the actuator lag at which its gains
        /// first lose stability, with the reference from the track map
        /// (`delay_margin_ms`, `lag_margin_ms`).
        #[arg(long, value_parser = parse_kind)]
        controller: Option<controller::ControllerKind>,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// The steering loop of the configured law over the operating envelope
    /// (`[envelope]`: speeds, straight track and curves, friction,
    /// conicity): stability, gain, phase and delay margins, reference
    /// bandwidth and peak at every point. Exit code 3 when a point fails.
    Envelope {
        /// A config file; every key left out keeps its default.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Analyse this law instead of the configured one.
        #[arg(long, value_parser = parse_kind)]
        controller: Option<controller::ControllerKind>,
        /// Parent folder of the new run folder.
        #[arg(long, default_value = "runs")]
        out: PathBuf,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Analyse one slice of the points, I of N (every N-th point from
        /// the I-th), and write its partial result (`partial.json`) for
        /// `railsteer merge` instead of the report.
        #[arg(long, value_name = "I/N")]
        shard: Option<railsteer::sweep::Shard>,
        /// Points at once [default: one per core; `RAYON_NUM_THREADS` sets
        /// it too].
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..), allow_negative_numbers = true)]
        jobs: Option<u16>,
    },
    /// Searches the two-dof law's `reference-trim` (each wheelset's
    /// reference as a fraction off Eq. 7) on the configured scenario, from
    /// the configured trim: first until every wheel's wear is `--min-cut`
    /// % below the conventional car's on the same scenario, then for the
    /// least total wear (or `--objective`); a compass search of
    /// simulations. Prints the path, the best trim and its config lines.
    Trim {
        /// A config file; every key left out keeps its default (its
        /// scenario is searched on, its trim is the start).
        #[arg(long)]
        config: Option<PathBuf>,
        /// What to optimise once every wheel meets `--min-cut`.
        #[arg(long, value_enum, default_value_t = railsteer::trim::Objective::Total)]
        objective: railsteer::trim::Objective,
        /// The wear reduction against the conventional car, %, that every
        /// wheel must reach before the objective counts.
        #[arg(long, default_value_t = 95.0, allow_negative_numbers = true)]
        min_cut: f64,
        /// The first step, a fraction of Eq. (7).
        #[arg(long, default_value_t = 0.04, allow_negative_numbers = true)]
        step: f64,
        /// Stop when the step, halved each time no trim a step away is
        /// better, falls below this.
        #[arg(long, default_value_t = 0.005, allow_negative_numbers = true)]
        min_step: f64,
        /// Parent folder of the new run folder.
        #[arg(long, default_value = "runs")]
        out: PathBuf,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
        /// Runs at once [default: one per core; `RAYON_NUM_THREADS` sets
        /// it too].
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..), allow_negative_numbers = true)]
        jobs: Option<u16>,
    },
}

/// The job tag of a sharded envelope.
pub const JOB_ENVELOPE: &str = "envelope";

fn parse_kind(s: &str) -> Result<controller::ControllerKind, String> {
    match s {
        "paper" => Ok(controller::ControllerKind::Paper),
        "feedforward" => Ok(controller::ControllerKind::Feedforward),
        "two-dof" => Ok(controller::ControllerKind::TwoDof),
        _ => Err(format!(
            "`{s}`: expected `paper`, `feedforward` or `two-dof`"
        )),
    }
}

#[derive(Serialize)]
struct ControlOut {
    controller: String,
    loops: Vec<stack::control_analysis::LoopReport>,
    #[serde(flatten)]
    margins: stack::control_analysis::TimingMargins,
}

#[derive(Serialize)]
struct ModeOut {
    frequency_hz: f64,
    damping_ratio: f64,
    eigenvalue_re: f64,
    eigenvalue_im: f64,
    dominant_dof: &'static str,
    participation: f64,
}

#[derive(Serialize)]
struct VariantOut {
    vehicle: &'static str,
    conicity: f64,
    speed_kmh: f64,
    critical_speed_kmh: Option<f64>,
    hunting_frequency_hz_at_critical: Option<f64>,
    least_damped: Option<ModeOut>,
    modes: Vec<ModeOut>,
}

fn mode_out(m: &plant::stability::Mode) -> ModeOut {
    ModeOut {
        frequency_hz: m.frequency_hz,
        damping_ratio: m.damping_ratio,
        eigenvalue_re: m.eigenvalue.re,
        eigenvalue_im: m.eigenvalue.im,
        dominant_dof: m.dominant_dof,
        participation: m.participation,
    }
}

/// Runs `analyze envelope`; returns the exit code (3 when a point fails).
fn envelope(
    config: Option<PathBuf>,
    kind: Option<controller::ControllerKind>,
    out: PathBuf,
    json: bool,
    (shard, jobs): (Option<railsteer::sweep::Shard>, Option<u16>),
) -> anyhow::Result<u8> {
    use railsteer::sweep;
    let mut cfg = super::load_config(config.as_deref())?;
    if let Some(k) = kind {
        cfg.controller.kind = k;
    }
    let e = &cfg.jobs.envelope;
    let points = sweep::with_jobs(jobs.map(usize::from), || {
        railsteer::envelope::run_points(&cfg, e, shard)
    })?;
    let Some(shard) = shard else {
        let report = railsteer::envelope::report_of(&cfg, e, points);
        let dir = railsteer::runfolder::new_run_dir(&out, "envelope")?;
        return finish_envelope(&report, &dir, json);
    };
    let total = railsteer::envelope::point_count(&cfg, e);
    let dir = railsteer::runfolder::new_run_dir(&out, &shard.run_stem("envelope"))?;
    let failed = points.iter().filter(|p| !p.pass).count();
    let partial = sweep::Partial::new(JOB_ENVELOPE, shard, total, cfg.to_toml(), points);
    sweep::write_partial(&dir, &partial, ("points", failed), json)?;
    Ok(0)
}

fn trim(
    config: Option<PathBuf>,
    settings: railsteer::trim::Settings,
    out: PathBuf,
    json: bool,
    jobs: Option<u16>,
) -> anyhow::Result<u8> {
    let cfg = super::load_config(config.as_deref())?;
    let report = railsteer::sweep::with_jobs(jobs.map(usize::from), || {
        railsteer::trim::search(&cfg, settings)
    })??;
    let dir = railsteer::runfolder::new_run_dir(&out, "trim")?;
    let table = railsteer::trim::table(&report);
    std::fs::write(dir.join("trim.txt"), &table)?;
    std::fs::write(
        dir.join("trim.json"),
        serde_json::to_string_pretty(&report)?,
    )?;
    std::fs::write(dir.join("config.toml"), cfg.to_toml())?;
    if json {
        railsteer::outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        railsteer::out!("{table}");
        railsteer::outln!("report: {}", dir.display());
    }
    Ok(0)
}

/// Writes an envelope's report into `dir` (`envelope.txt`, `envelope.json`,
/// `envelope.png`), prints it, and returns its exit code (3 when a point
/// fails): what an unsharded envelope and the merge of its slices both end
/// with.
pub fn finish_envelope(
    report: &railsteer::envelope::EnvelopeReport,
    dir: &std::path::Path,
    json: bool,
) -> anyhow::Result<u8> {
    let table = railsteer::envelope::table(report);
    std::fs::write(dir.join("envelope.txt"), &table)?;
    std::fs::write(
        dir.join("envelope.json"),
        serde_json::to_string_pretty(report)?,
    )?;
    railsteer::envelope::plot(report, &dir.join("envelope.png")).map_err(anyhow::Error::msg)?;
    if json {
        railsteer::outln!("{}", serde_json::to_string_pretty(report)?);
    } else {
        railsteer::out!("{table}");
        railsteer::outln!("report: {}", dir.display());
    }
    Ok(if report.pass { 0 } else { 3 })
}

/// Runs an analysis; returns the exit code.
pub fn run(a: Analysis) -> anyhow::Result<u8> {
    let (config, speed_kmh, max_speed_kmh, json) = match a {
        Analysis::Stability {
            config,
            speed_kmh,
            max_speed_kmh,
            json,
        } => (config, speed_kmh, max_speed_kmh, json),
        Analysis::Control {
            config,
            at_s,
            controller,
            json,
        } => return control(config, at_s, controller, json).map(|()| 0),
        Analysis::Envelope {
            config,
            controller,
            out,
            json,
            shard,
            jobs,
        } => return envelope(config, controller, out, json, (shard, jobs)),
        Analysis::Trim {
            config,
            objective,
            min_cut,
            step,
            min_step,
            out,
            json,
            jobs,
        } => {
            let settings = railsteer::trim::Settings {
                objective,
                min_cut_pct: min_cut,
                step,
                min_step,
                ..Default::default()
            };
            return trim(config, settings, out, json, jobs);
        }
    };
    let cfg = super::load_config(config.as_deref())?;
    let speed_kmh = speed_kmh.unwrap_or(cfg.run.speed_kmh);
    for (name, v) in [
        ("--speed-kmh", speed_kmh),
        ("--max-speed-kmh", max_speed_kmh),
    ] {
        rt_core::param::check_range(name, v, 1.0, 2000.0)?;
    }
    let mut out = Vec::new();
    for variant in [Variant::Conventional, Variant::Active] {
        let vehicle = Vehicle::new(&cfg.vehicle, &cfg.contact, variant, speed_kmh / 3.6);
        let all = modes(&vehicle);
        let least = all
            .iter()
            .filter(|m| m.frequency_hz > 0.0)
            .min_by(|a, b| a.damping_ratio.total_cmp(&b.damping_ratio));
        let vc = critical_speed(&vehicle, 1.0, max_speed_kmh / 3.6, 2.0);
        let hunting_hz = vc.and_then(|vc| {
            modes(&vehicle.at_speed(vc))
                .into_iter()
                .filter(|m| m.frequency_hz > 0.0)
                .min_by(|a, b| a.damping_ratio.total_cmp(&b.damping_ratio))
                .map(|m| m.frequency_hz)
        });
        out.push(VariantOut {
            vehicle: variant.name(),
            conicity: vehicle.conicity,
            speed_kmh,
            critical_speed_kmh: vc.map(|v| v * 3.6),
            hunting_frequency_hz_at_critical: hunting_hz,
            least_damped: least.map(mode_out),
            modes: all.iter().map(mode_out).collect(),
        });
    }
    if json {
        railsteer::outln!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(0);
    }
    for v in &out {
        railsteer::outln!(
            "{} bogie (conicity {}): critical speed {}",
            v.vehicle,
            v.conicity,
            match (v.critical_speed_kmh, v.hunting_frequency_hz_at_critical) {
                (Some(c), Some(f)) => format!("{c:.1} km/h (hunting at {f:.2} Hz)"),
                (Some(c), None) => format!("{c:.1} km/h"),
                _ => format!("above {max_speed_kmh} km/h"),
            }
        );
        railsteer::outln!("  modes at {} km/h on straight track:", v.speed_kmh);
        railsteer::outln!(
            "  {:>9}  {:>9}  {:>12}  dominant motion (share of kinetic energy)",
            "freq (Hz)",
            "damping",
            "Re λ (1/s)"
        );
        // Modes damped above 95 % are creep-dominated decays (real
        // eigenvalue pairs that round-off may split into a complex pair).
        let overdamped = v.modes.iter().filter(|m| m.damping_ratio >= 0.95).count();
        for m in v
            .modes
            .iter()
            .filter(|m| m.damping_ratio < 0.95 && m.frequency_hz < 40.0)
        {
            railsteer::outln!(
                "  {:>9.3}  {:>8.1}%  {:>12.2}  {} ({:.0}%)",
                m.frequency_hz,
                m.damping_ratio * 100.0,
                m.eigenvalue_re,
                m.dominant_dof,
                m.participation * 100.0
            );
        }
        railsteer::outln!("  (and {overdamped} modes damped above 95 %, not listed)");
        if let Some(m) = &v.least_damped {
            railsteer::outln!(
                "  least damped: {:.3} Hz, {:.1}% damping, {}",
                m.frequency_hz,
                m.damping_ratio * 100.0,
                m.dominant_dof
            );
        }
        railsteer::outln!();
    }
    Ok(0)
}

fn control(
    config: Option<PathBuf>,
    at_s: f64,
    kind: Option<controller::ControllerKind>,
    json: bool,
) -> anyhow::Result<()> {
    let cfg = super::load_config(config.as_deref())?;
    rt_core::param::check_range("--at-s", at_s, 1.0, cfg.run.duration_s)?;
    let mut reports = stack::control_analysis::analyse(&cfg, at_s);
    let margins = kind.map(|k| {
        reports.retain(|r| r.controller == k.name());
        stack::control_analysis::timing_margins(&cfg, k, at_s)
    });
    if json {
        match margins {
            Some(margins) => railsteer::outln!(
                "{}",
                serde_json::to_string_pretty(&ControlOut {
                    controller: margins.controller.clone(),
                    loops: reports,
                    margins,
                })?
            ),
            None => railsteer::outln!("{}", serde_json::to_string_pretty(&reports)?),
        }
        return Ok(());
    }
    railsteer::outln!(
        "closed steering loop, linearised: plant, PID, curvature estimate, delay 1.5 ticks (Pade), actuator lag {} s",
        cfg.actuators.lag_s
    );
    railsteer::outln!(
        "-3 dB: offset/reference first below 1/sqrt(2) of DC; roll-off: below it for the last time"
    );
    railsteer::outln!(
        "{:<12} {:<9} {:<7} {:>19} {:>9} {:>9}  least damped modes above 0.5 Hz",
        "controller",
        "point",
        "stable",
        "rightmost eigenvalue",
        "-3 dB",
        "roll-off"
    );
    for r in &reports {
        let modes: Vec<String> = r
            .least_damped
            .iter()
            .map(|m| format!("{:.2} Hz {:+.1}%", m.frequency_hz, m.damping_ratio * 100.0))
            .collect();
        let hz = |x: Option<f64>| x.map_or("-".to_string(), |b| format!("{b:.3} Hz"));
        railsteer::outln!(
            "{:<12} {:<9} {:<7} {:>+9.3}/s {:>6.2} Hz {:>9} {:>9}  {}",
            r.controller,
            r.point,
            if r.stable { "yes" } else { "NO" },
            r.rightmost.re,
            r.rightmost.frequency_hz,
            hz(r.bandwidth_hz),
            hz(r.rolloff_hz),
            modes.join(", ")
        );
    }
    if let Some(m) = margins {
        let ms = |x: Option<f64>, at: &Option<String>| match (x, at) {
            (Some(x), Some(at)) => format!("{x:.3} ms ({at})"),
            _ if !m.stable_ideal => "none: unstable without it".into(),
            _ => "above 50 ms".into(),
        };
        railsteer::outln!();
        railsteer::outln!(
            "{} gains, reference from the track map (no estimator loop): {} with neither delay nor lag",
            m.controller,
            if m.stable_ideal { "stable" } else { "UNSTABLE" }
        );
        railsteer::outln!(
            "  delay margin (no actuator lag): {}",
            ms(m.delay_margin_ms, &m.delay_margin_point)
        );
        railsteer::outln!(
            "  lag margin (no loop delay):     {}",
            ms(m.lag_margin_ms, &m.lag_margin_point)
        );
    }
    Ok(())
}
