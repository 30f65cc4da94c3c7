//! `railsteer reset`: clear the latched faults of a running launch.

use anyhow::{bail, Context};
use rt_core::exec::clock::{monotonic_ns, sleep_until};
use rt_core::exec::domain::DomainLease;
use rt_core::ipc::IpcNode;
use rt_core::msg::topic;
use rt_core::msg::{Header, Mode, Permit, ResetRequest};
use rt_core::port::{Publisher, Subscriber};

/// Options of `railsteer reset`.
#[derive(clap::Args)]
pub struct Args {
    /// The run folder of the running launch (it names the run's prefix).
    #[arg(long)]
    run: std::path::PathBuf,
}

/// Sends one reset request to the supervisor of the launch running in
/// `--run`, and reports the mode it answers with.
pub fn run(args: Args) -> anyhow::Result<u8> {
    let prefix_file = args.run.join("prefix");
    let prefix = std::fs::read_to_string(&prefix_file)
        .with_context(|| format!("{} is not a launch's run folder", args.run.display()))?;
    let prefix = prefix.trim();
    if rt_core::ipc::alive_nodes(prefix)? == 0 {
        bail!("the launch in {} is not running", args.run.display());
    }
    let lease = DomainLease::join(&args.run, prefix)?;
    let result = (|| -> anyhow::Result<Mode> {
        let ipc = IpcNode::new("reset", prefix)?;
        let mut tx = ipc.publisher::<ResetRequest>(topic::RESET)?;
        let mut permits = ipc.subscriber::<Permit>(topic::PERMIT)?;
        tx.send(&ResetRequest {
            header: Header {
                seq: 1,
                stamp_ns: monotonic_ns(),
                origin_ns: 0,
            },
        })
        .map_err(|e| anyhow::anyhow!("sending the reset request: {e}"))?;
        // The supervisor answers within a few of its periods.
        let mut mode = None;
        for _ in 0..50 {
            sleep_until(monotonic_ns() + 2_000_000);
            if let Some(p) = permits.latest() {
                mode = Some(Mode::from_u8(p.mode));
            }
        }
        mode.context("no permit from the supervisor (is it running?)")
    })();
    lease.leave();
    let mode = result?;
    println!("supervisor mode after the reset: {}", mode.name());
    Ok(0)
}
