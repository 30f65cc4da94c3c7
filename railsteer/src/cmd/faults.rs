//! `railsteer faults campaign`: the built-in fault matrix.

use anyhow::Context;
use railsteer::campaign::{self, CampaignReport};
use railsteer::config::{Config, ConfigError};
use railsteer::runfolder::new_run_dir;
use railsteer::sweep::{self, Partial, Shard};
use std::path::Path;

/// `railsteer faults ...`
#[derive(clap::Subcommand)]
pub enum FaultsCommand {
    /// Run every fault kind at an onset on straight track, in the entry
    /// transition and in the circular curve, on a front and a rear target,
    /// and report detection and reaction against the budgets. Exit code 3
    /// when any case is undetected or over its budget.
    Campaign(CampaignArgs),
}

/// Where the campaign runs.
#[derive(Clone, Copy, clap::ValueEnum)]
pub enum ModeArg {
    /// Simulation mode: exact, in ticks, in seconds of wall time.
    Sim,
    /// Process mode: each kind once (first target, transition onset)
    /// through a real launch, about 6 s per case.
    Launch,
}

/// Options of `railsteer faults campaign`.
#[derive(clap::Args)]
pub struct CampaignArgs {
    /// A config file (vehicle, track, supervisor, `[campaign]` budgets).
    #[arg(long)]
    config: Option<std::path::PathBuf>,
    /// The runtime.
    #[arg(long, value_enum, default_value = "sim")]
    mode: ModeArg,
    /// Parent folder of the new campaign folder.
    #[arg(long, default_value = "runs")]
    out: std::path::PathBuf,
    /// Print the report as JSON instead of the table.
    #[arg(long)]
    json: bool,
    /// Run one slice of the cases, I of N (every N-th case from the I-th),
    /// and write its partial result (`partial.json`) for `railsteer merge`
    /// instead of the report.
    #[arg(long, value_name = "I/N")]
    shard: Option<Shard>,
    /// Simulation cases at once [default: one per core; `RAYON_NUM_THREADS`
    /// sets it too]. The process-mode cases always run one at a time.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u16).range(1..), allow_negative_numbers = true)]
    jobs: Option<u16>,
    /// Run at this speed instead of the config's, with the onsets at the
    /// same track positions (and, where the integrator needs more there,
    /// more `run.substeps`, said on stderr).
    #[arg(long, value_name = "V", allow_negative_numbers = true)]
    speed_kmh: Option<f64>,
}

/// Exit code of a campaign with a failed case.
pub const EXIT_CASE_FAILED: u8 = 3;

/// Exit code of a campaign in which no case failed but some were spoiled by
/// the host on every run (`campaign.reruns` + 1 runs): not proven either
/// way on this machine.
pub const EXIT_INCONCLUSIVE: u8 = 4;

/// Runs `railsteer faults`.
pub fn run(c: FaultsCommand) -> anyhow::Result<u8> {
    let FaultsCommand::Campaign(args) = c;
    let mut cfg = super::load_config(args.config.as_deref())?;
    let path = args.config.clone().unwrap_or_else(|| "<defaults>".into());
    if let Some(v) = args.speed_kmh {
        at_speed(&mut cfg, v, &path)?;
    }
    let c = &cfg.jobs.campaign;
    c.check_onsets(&cfg.run, &cfg.build_track())
        .map_err(|error| railsteer::config::ConfigError::Range { path, error })?;
    let (stem, job, total) = match args.mode {
        ModeArg::Sim => ("campaign-sim", JOB_SIM, campaign::case_count(c)),
        ModeArg::Launch => ("campaign-launch", JOB_LAUNCH, campaign::launch_case_count()),
    };
    if let Some(shard) = args.shard {
        let dir = new_run_dir(&args.out, &shard.run_stem(stem))?;
        let cases = match args.mode {
            ModeArg::Sim => sweep::with_jobs(args.jobs.map(usize::from), || {
                campaign::run_cases(&cfg, c, Some(shard))
            })?,
            ModeArg::Launch => campaign::run_launch_cases(&cfg, c, &dir, Some(shard))?,
        };
        let failed = cases.iter().filter(|r| !r.pass && !r.inconclusive).count();
        let partial = Partial::new(job, shard, total, cfg.to_toml(), cases);
        sweep::write_partial(&dir, &partial, ("cases", failed), args.json)?;
        return Ok(0);
    }
    let (report, dir) = match args.mode {
        ModeArg::Sim => (
            sweep::with_jobs(args.jobs.map(usize::from), || campaign::run(&cfg, c))?,
            new_run_dir(&args.out, stem)?,
        ),
        ModeArg::Launch => {
            let dir = new_run_dir(&args.out, stem)?;
            (campaign::run_launch(&cfg, c, &dir)?, dir)
        }
    };
    finish(&report, &cfg.to_toml(), &dir, args.json)
}

/// `cfg` at `speed_kmh`, its campaign's onsets at the same track
/// positions, and its `run.substeps` raised to the fewest the integrator's
/// step check accepts there if it has fewer.
fn at_speed(cfg: &mut Config, speed_kmh: f64, path: &Path) -> anyhow::Result<()> {
    rt_core::param::check_range("--speed-kmh", speed_kmh, 1.0, 500.0)?;
    let ratio = cfg.run.speed_kmh / speed_kmh;
    cfg.run.speed_kmh = speed_kmh;
    let c = &mut cfg.jobs.campaign;
    c.onsets_s = c.onsets_s.map(|t| t * ratio);
    let given = cfg.run.substeps;
    loop {
        match cfg.validate(path) {
            Ok(()) => break,
            Err(ConfigError::Range { error, .. })
                if error.key == "run.substeps"
                    && cfg.run.substeps < stack::config::MAX_SUBSTEPS =>
            {
                cfg.run.substeps += 1;
            }
            Err(e) => return Err(e.into()),
        }
    }
    if cfg.run.substeps != given {
        railsteer::errln!(
            "at {speed_kmh} km/h the integrator needs `run.substeps` = {} (the config has {given}): the campaign runs with {}",
            cfg.run.substeps,
            cfg.run.substeps
        );
    }
    Ok(())
}

/// The job tag of a sharded simulation campaign.
pub const JOB_SIM: &str = "campaign-sim";
/// The job tag of a sharded process-mode campaign.
pub const JOB_LAUNCH: &str = "campaign-launch";

/// Writes a campaign's report into `dir` (`campaign.json`, `campaign.txt`,
/// `config.toml`), prints it, and returns the campaign's exit code: what
/// an unsharded campaign and the merge of its slices both end with.
pub fn finish(
    report: &CampaignReport,
    config_toml: &str,
    dir: &Path,
    json_out: bool,
) -> anyhow::Result<u8> {
    let json = serde_json::to_string_pretty(report)?;
    let write = |name: &str, text: &str| {
        let path = dir.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    write("campaign.json", &format!("{json}\n"))?;
    let text = campaign::table(report);
    write("campaign.txt", &text)?;
    write("config.toml", config_toml)?;
    if json_out {
        railsteer::outln!("{json}");
    } else {
        railsteer::out!("{text}");
        railsteer::outln!("report: {}", dir.display());
    }
    Ok(if report.failed > 0 {
        EXIT_CASE_FAILED
    } else if report.inconclusive > 0 {
        EXIT_INCONCLUSIVE
    } else {
        0
    })
}
