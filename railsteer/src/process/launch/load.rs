//! `launch --load`: ordinary-priority load beside the run, from stress-ng
//! (the distribution's package; `scripts/tools.sh` installs it): a busy
//! loop on every CPU, memory pressure and I/O pressure, for as long as
//! the run. It runs under `setpriv --pdeathsig KILL`, so it cannot outlive
//! a launcher killed with SIGKILL, and in its own process group, which the
//! launcher stops at the end of the run.

use super::*;

/// The load process.
pub(super) struct Load {
    child: Child,
    /// Its command line, for the summary.
    pub(super) command: String,
}

/// The stress-ng arguments: `cpus` busy loops, one worker dirtying 1 GiB
/// of memory, one in `sync()` loops and one writing 128 MiB files in
/// `temp` (the run folder's `load/`), stopping by itself `timeout_s` later
/// if nothing else stops it.
fn arguments(cpus: usize, temp: &Path, timeout_s: u64) -> Vec<String> {
    [
        "--cpu",
        &cpus.to_string(),
        "--vm",
        "1",
        "--vm-bytes",
        "1G",
        "--io",
        "1",
        "--hdd",
        "1",
        "--hdd-bytes",
        "128M",
        "--temp-path",
        &temp.display().to_string(),
        "--timeout",
        &format!("{timeout_s}s"),
        "--quiet",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

impl Load {
    /// Starts the load for a run of `duration_s`, its files under `dir`.
    pub(super) fn start(dir: &Path, duration_s: f64) -> anyhow::Result<Self> {
        let temp = dir.join("load");
        std::fs::create_dir_all(&temp).with_context(|| format!("creating {}", temp.display()))?;
        let cpus = std::thread::available_parallelism().map_or(2, |n| n.get());
        let args = arguments(cpus, &temp, duration_s.ceil() as u64 + 60);
        let child = rt_core::exec::domain::without_inherited_fds(&mut Command::new("setpriv"))
            .args(["--pdeathsig", "KILL", "--", "stress-ng"])
            .args(&args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn();
        let child = match child {
            Ok(c) => c,
            Err(e) => bail!(
                "--load: cannot start `setpriv ... stress-ng` ({e}); install stress-ng with \
                 scripts/tools.sh (it runs apt-get)"
            ),
        };
        let mut load = Self {
            child,
            command: format!("stress-ng {}", args.join(" ")),
        };
        // A missing stress-ng ends setpriv at once.
        nap(200);
        if let Ok(Some(status)) = load.child.try_wait() {
            bail!(
                "--load: `setpriv ... stress-ng` ended at once ({status}); install stress-ng \
                 with scripts/tools.sh (it runs apt-get)"
            );
        }
        tracing::info!("load beside the run: {}", load.command);
        Ok(load)
    }

    /// Stops the load's process group and removes its files.
    pub(super) fn stop(mut self, dir: &Path) {
        let pgid = nix::unistd::Pid::from_raw(-(self.child.id() as i32));
        let _ = nix::sys::signal::kill(pgid, nix::sys::signal::Signal::SIGTERM);
        let t0 = monotonic_ns();
        while matches!(self.child.try_wait(), Ok(None)) {
            if monotonic_ns() - t0 > 5_000_000_000 {
                let _ = nix::sys::signal::kill(pgid, nix::sys::signal::Signal::SIGKILL);
                let _ = self.child.wait();
                break;
            }
            nap(10);
        }
        let _ = std::fs::remove_dir_all(dir.join("load"));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_load_loads_every_cpu_memory_and_io_and_ends_by_itself() {
        let a = arguments(2, Path::new("/run/x/load"), 660);
        let s = a.join(" ");
        assert!(
            s.starts_with("--cpu 2 --vm 1 --vm-bytes 1G --io 1 --hdd 1"),
            "{s}"
        );
        assert!(s.contains("--temp-path /run/x/load --timeout 660s"), "{s}");
    }
}
