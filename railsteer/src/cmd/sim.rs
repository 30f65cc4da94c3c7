//! `railsteer sim`: one run in simulation mode.

use anyhow::Context;
use plant::Variant;
use railsteer::runfolder::{new_run_dir, write_sim_run};
use railsteer::summary::Summary;
use stack::simrun;

/// Options of `railsteer sim`.
#[derive(clap::Args)]
pub struct Args {
    /// Which bogie the car runs on [default: the config's `run.vehicle`].
    #[arg(long, value_enum)]
    pub vehicle: Option<VehicleArg>,
    /// A fault plan (TOML, `[[fault]]` tables) to apply, exactly in ticks.
    #[arg(long)]
    pub faults: Option<std::path::PathBuf>,
    #[command(flatten)]
    pub live: super::LiveArg,
    /// With the live view: play at this many times real time.
    #[arg(
        long,
        default_value_t = 1.0,
        value_name = "X",
        allow_negative_numbers = true
    )]
    pub speed: f64,
    /// With the live view: wait for the first client before playing.
    #[arg(long)]
    pub wait: bool,
    #[command(flatten)]
    run: super::RunArgs,
}

/// The bogie variant, as typed on the command line.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum VehicleArg {
    /// Passive bogie, conicity 0.05.
    Conventional,
    /// Active steering bogie, conicity 0.2.
    Active,
}

impl From<VehicleArg> for Variant {
    fn from(v: VehicleArg) -> Self {
        match v {
            VehicleArg::Conventional => Variant::Conventional,
            VehicleArg::Active => Variant::Active,
        }
    }
}

/// Runs `railsteer sim`; returns the exit code: 0, or the launch's
/// [`EXIT_FAULT_LATCHED`](super::launch::EXIT_FAULT_LATCHED) when the
/// supervisor latched a fault (the car ran passive from then on), so a
/// script tells the two apart in either mode.
pub fn run(args: Args) -> anyhow::Result<u8> {
    let mut cfg = args.run.load()?;
    args.live.apply(&mut cfg)?;
    if let Some(v) = args.vehicle {
        cfg.run.vehicle = v.into();
    }
    let args_out = &args.run.out;
    let json = args.run.json;
    let variant = cfg.run.vehicle;
    let plan = match &args.faults {
        Some(p) => stack::faults::FaultPlan::load(p)?,
        None => Vec::new(),
    };
    if !plan.is_empty() && variant != Variant::Active {
        anyhow::bail!("a fault plan needs the active vehicle (`--vehicle active`)");
    }
    let t0 = super::wall_now();
    let mut injector = stack::faults::Injector::new(
        &plan,
        cfg.run.tick_us as f64 * 1e-6,
        cfg.run.seed,
        &cfg.actuators,
    );
    let wall_zero = stack::recording::wall_clock_ns();
    let view = start_view(&cfg, &args, wall_zero)?;
    let mut tap = stack::recording::SimTap::new(&mut injector);
    if !cfg.recording.enabled {
        tap = tap.without_recording();
    }
    if let Some(v) = &view {
        tap = tap.with_live(v.feed(), args.speed, cfg.run.tick_us * 1000);
    }
    let out = simrun::run_with(&cfg, variant, &mut tap);
    let wall_s = super::wall_seconds_since(t0);
    tap.close_live();
    let dir = new_run_dir(args_out, &format!("sim-{}", variant.name()))?;
    let summary = write_sim_run(&dir, &cfg, &out, cfg.run.duration_s / wall_s.max(1e-9))
        .with_context(|| format!("writing run folder {}", dir.display()))?;
    if cfg.recording.enabled {
        let path = dir.join(stack::recording::FILE);
        tap.write(&path, &cfg.to_toml(), wall_zero)?;
    }
    if let Some(v) = view {
        let stats = v.finish();
        railsteer::errln!(
            "live view: {} messages served, {} dropped behind, at most {} client(s)",
            stats.messages,
            stats.dropped,
            stats.clients_max
        );
        let path = dir.join("live.json");
        std::fs::write(&path, serde_json::to_string_pretty(&stats)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if json {
        railsteer::outln!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_table(&summary, &dir);
    }
    match summary.diverged(&dir) {
        Some(e) => Err(e),
        None if summary.faults.is_empty() => Ok(0),
        None => Ok(super::launch::EXIT_FAULT_LATCHED),
    }
}

/// The live view of `sim --live`, started (and its first client awaited
/// with `--wait`); `None` without the option or `[live] enabled`.
fn start_view(
    cfg: &railsteer::config::Config,
    args: &Args,
    wall_zero_ns: u64,
) -> anyhow::Result<Option<tape::live::LiveView>> {
    if !cfg.live.enabled {
        return Ok(None);
    }
    if !(args.speed.is_finite() && args.speed > 0.0 && args.speed <= 10_000.0) {
        return Err(railsteer::config::ConfigError::Range {
            path: "--speed".into(),
            error: rt_core::param::ParamError {
                key: "--speed".into(),
                value: format!("{:?}", args.speed),
                expected: "a factor of real time in (0, 10000]".into(),
            },
        }
        .into());
    }
    let name = format!("railsteer sim {}", cfg.run.vehicle.name());
    let note = format!("; playing at {}x real time", args.speed);
    let v = railsteer::live::start_view(cfg, name, wall_zero_ns, &note)?;
    if args.wait {
        railsteer::errln!("waiting for the first client (Ctrl-C stops)");
        while v.clients() == 0 {
            rt_core::exec::clock::sleep_until(rt_core::exec::clock::monotonic_ns() + 50_000_000);
        }
    }
    Ok(Some(v))
}

pub fn print_table(s: &Summary, dir: &std::path::Path) {
    railsteer::outln!(
        "{} vehicle, {} km/h, {} s simulated at {:.0}x real time",
        s.vehicle,
        s.speed_kmh,
        s.duration_s,
        s.realtime_factor
    );
    railsteer::outln!(
        "Eq. (7) reference offset {:.2} mm; means over {} s .. {} s; outer wheel = {}",
        s.reference_offset_mm,
        s.window_s[0],
        s.window_s[1],
        s.outer_wheel
    );
    railsteer::outln!();
    if s.wheelsets.is_empty() {
        railsteer::outln!(
            "no time series: the vehicle is behind the I/O link (the box keeps its own)"
        );
        railsteer::outln!();
        railsteer::outln!("run folder: {}", dir.display());
        return;
    }
    railsteer::outln!(
        "wheelset  offset mean/max (mm)  AoA mean (mrad)  flange  wear outer  wear inner"
    );
    for w in &s.wheelsets {
        railsteer::outln!(
            "{:>8}  {:>9.2} / {:>7.2}  {:>15.2}  {:>6}  {:>10.3}  {:>10.3}",
            w.wheelset,
            w.lateral_offset_mm_mean,
            w.lateral_offset_mm_max,
            w.angle_of_attack_mrad_mean,
            if w.flange_contact { "yes" } else { "no" },
            w.wear_index_outer_mean,
            w.wear_index_inner_mean
        );
    }
    if !s.faults.is_empty() {
        railsteer::outln!();
        for f in &s.faults {
            railsteer::outln!("{f}");
        }
    }
    railsteer::outln!();
    railsteer::outln!("run folder: {}", dir.display());
}
