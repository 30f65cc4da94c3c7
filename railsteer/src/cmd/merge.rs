//! `railsteer merge`: the slices of a sharded campaign or envelope, made
//! into the report one unsharded run writes.

use super::analyze::JOB_ENVELOPE;
use super::faults::{JOB_LAUNCH, JOB_SIM};
use railsteer::campaign::{self, CaseReport};
use railsteer::config::Config;
use railsteer::envelope::EnvelopePoint;
use railsteer::runfolder::new_run_dir;
use railsteer::sweep::{self, MergeError};
use std::path::{Path, PathBuf};

/// Options of `railsteer merge`.
#[derive(clap::Args)]
pub struct Args {
    /// The slices' partial results: `partial.json` files, or the run
    /// folders of the sharded runs (every slice once, in any order).
    #[arg(required = true, value_name = "PARTIAL")]
    partials: Vec<PathBuf>,
    /// Parent folder of the new run folder (`campaign-sim-NNN`,
    /// `campaign-launch-NNN` or `envelope-NNN`, as an unsharded run).
    #[arg(long, default_value = "runs")]
    out: PathBuf,
    /// Print the report as JSON instead of the table.
    #[arg(long)]
    json: bool,
}

/// Runs `railsteer merge`; returns the exit code of the job it completes
/// (as the unsharded command would).
pub fn run(args: Args) -> anyhow::Result<u8> {
    let job = sweep::job_of(&args.partials[0])?;
    match job.as_str() {
        JOB_SIM | JOB_LAUNCH => {
            let (config_toml, cases) = sweep::merge::<CaseReport>(&job, &args.partials)?;
            let mode = if job == JOB_SIM { "sim" } else { "launch" };
            let report = campaign::report(mode, cases);
            let dir = new_run_dir(&args.out, &job)?;
            super::faults::finish(&report, &config_toml, &dir, args.json)
        }
        JOB_ENVELOPE => {
            let (config_toml, points) = sweep::merge::<EnvelopePoint>(&job, &args.partials)?;
            let cfg = Config::parse(&config_toml, Path::new("the partials' config"))?;
            let report = railsteer::envelope::report_of(&cfg, &cfg.jobs.envelope, points);
            let dir = new_run_dir(&args.out, "envelope")?;
            super::analyze::finish_envelope(&report, &dir, args.json)
        }
        other => Err(MergeError::Mismatch(format!(
            "{}: a `{other}` result; railsteer merges `{JOB_SIM}`, `{JOB_LAUNCH}` and \
             `{JOB_ENVELOPE}`",
            args.partials[0].display()
        ))
        .into()),
    }
}
