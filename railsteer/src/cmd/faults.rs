//! `railsteer faults campaign`: the built-in fault matrix.

use anyhow::Context;
use railsteer::campaign;
use railsteer::runfolder::new_run_dir;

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
    let cfg = super::load_config(args.config.as_deref())?;
    let (report, dir) = match args.mode {
        ModeArg::Sim => (
            campaign::run(&cfg, &cfg.jobs.campaign),
            new_run_dir(&args.out, "campaign-sim")?,
        ),
        ModeArg::Launch => {
            let dir = new_run_dir(&args.out, "campaign-launch")?;
            (campaign::run_launch(&cfg, &cfg.jobs.campaign, &dir)?, dir)
        }
    };
    let json = serde_json::to_string_pretty(&report)?;
    std::fs::write(dir.join("campaign.json"), format!("{json}\n"))
        .with_context(|| format!("writing {}", dir.display()))?;
    let text = campaign::table(&report);
    std::fs::write(dir.join("campaign.txt"), &text)
        .with_context(|| format!("writing {}", dir.display()))?;
    std::fs::write(dir.join("config.toml"), cfg.to_toml())
        .with_context(|| format!("writing {}", dir.display()))?;
    if args.json {
        println!("{json}");
    } else {
        print!("{text}");
        println!("report: {}", dir.display());
    }
    Ok(if report.failed > 0 {
        EXIT_CASE_FAILED
    } else if report.inconclusive > 0 {
        EXIT_INCONCLUSIVE
    } else {
        0
    })
}
