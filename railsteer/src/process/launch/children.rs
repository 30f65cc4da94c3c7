//! The launcher's children: how a node's exit reads, the HIL peer's
//! start and stop, readiness, and the orderly shut-down.

use super::*;

/// The launcher's view of one child.
pub(super) struct NodeChild {
    pub(super) kind: NodeKind,
    pub(super) child: Child,
    pub(super) exit: Option<NodeExit>,
}

pub(super) fn describe_status(s: std::process::ExitStatus) -> (String, bool) {
    if let Some(code) = s.code() {
        let what = if code == EXIT_RT_REFUSED {
            format!("exit code {code} (real-time set-up refused and launch.require-rt = true)")
        } else {
            format!("exit code {code}")
        };
        (what, code == 0)
    } else if let Some(sig) = s.signal() {
        let name = nix::sys::signal::Signal::try_from(sig)
            .map(|s| s.as_str().to_string())
            .unwrap_or_else(|_| format!("signal {sig}"));
        (format!("killed by {name}"), false)
    } else {
        ("ended".into(), false)
    }
}

/// Starts `railsteer hil-peer` for a launch: outside the iceoryx2 set, in
/// the run folder's `peer/`, on the run's clock.
pub(super) fn spawn_peer(
    exe: &Path,
    config_path: &Path,
    dir: &Path,
    epoch: u64,
) -> anyhow::Result<Child> {
    rt_core::exec::domain::without_inherited_fds(&mut Command::new(exe))
        .arg("hil-peer")
        .arg("--config")
        .arg(config_path)
        .arg("--dir")
        .arg(dir.join("peer"))
        .arg("--epoch-ns")
        .arg(epoch.to_string())
        .arg("--launcher-pid")
        .arg(std::process::id().to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .process_group(0)
        .spawn()
        .context("cannot start `railsteer hil-peer`")
}

/// Waits up to `limit_s` for `child` (named `what` in the warning) to
/// exit, then kills it; how it ended, if that can be known.
pub(super) fn wait_or_kill(
    child: &mut Child,
    limit_s: f64,
    what: &str,
) -> Option<std::process::ExitStatus> {
    let t0 = monotonic_ns();
    let limit = (limit_s * 1e9) as u64;
    loop {
        match child.try_wait() {
            Ok(Some(s)) => return Some(s),
            Ok(None) if monotonic_ns() - t0 < limit => nap(5),
            _ => {
                tracing::warn!("{what} did not exit within {limit_s} s: killing it");
                let _ = child.kill();
                return child.wait().ok();
            }
        }
    }
}

/// Stops the peer once the nodes are gone: SIGTERM (it writes its run
/// folder), then SIGKILL after `launch.stop-timeout-s`.
pub(super) fn stop_peer(peer: &mut Child, cfg: &Config) -> NodeExit {
    let pid = nix::unistd::Pid::from_raw(peer.id() as i32);
    let _ = nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM);
    let status = wait_or_kill(peer, cfg.launch.stop_timeout_s, "hil-peer");
    let (how, clean) = status.map_or(("killed".into(), false), describe_status);
    NodeExit {
        node: "hil-peer".into(),
        how,
        clean,
        at_s: None,
    }
}

pub(super) fn ready_topic(kind: NodeKind) -> &'static str {
    match kind {
        NodeKind::Plant => topic::TRUTH,
        NodeKind::Sensors => topic::FRAME,
        NodeKind::Supervisor => topic::PERMIT,
        NodeKind::Actuators => topic::STATE,
        NodeKind::Controller => topic::COMMAND,
    }
}

/// The orderly stop: withdraw, confirm zero force, exit, reap; kill what
/// does not exit in time, after writing down what it was doing
/// (`<dir>/nodes/<node>.stuck.txt`). Returns a note of how it went.
pub(super) fn shut_down(
    obs: &mut Observer,
    children: &mut [NodeChild],
    (cfg, dir): (&Config, &Path),
    now: &dyn Fn() -> u64,
    ended: u8,
) -> String {
    let alive = |children: &mut [NodeChild], kind: NodeKind| {
        children
            .iter_mut()
            .find(|c| c.kind == kind)
            .is_some_and(|c| matches!(c.child.try_wait(), Ok(None)))
    };
    let mut note = String::new();
    // 1. Withdraw: the supervisor goes passive; the actuators ramp down.
    let t0 = now();
    let mut confirmed = !alive(children, NodeKind::Actuators);
    let withdraw_limit = 1_000_000_000u64;
    while !confirmed && now() - t0 < withdraw_limit {
        obs.publish(Phase::Withdraw, ended, now());
        if let Some(s) = obs.poll() {
            // A state stamped after the withdrawal began, with no permit
            // and no force, is the confirmation.
            confirmed = s.enabled.iter().all(|&e| e == 0) && s.force_n.iter().all(|&f| f == 0.0);
        }
        if !alive(children, NodeKind::Actuators) {
            break;
        }
        nap(2);
    }
    if confirmed {
        note.push_str(&format!(
            "actuators confirmed zero force {:.0} ms after the withdrawal",
            (now() - t0) as f64 * 1e-6
        ));
    } else if !alive(children, NodeKind::Actuators) {
        note.push_str("actuators had ended (their drives de-energised)");
    } else {
        note.push_str("actuators did not confirm zero force within 1 s");
    }
    // 2. Exit: every node leaves its loop and writes its report.
    let t1 = now();
    let limit = (cfg.launch.stop_timeout_s * 1e9) as u64;
    loop {
        obs.publish(Phase::Exit, ended, now());
        let mut all = true;
        for c in children.iter_mut() {
            if c.exit.is_none() {
                match c.child.try_wait() {
                    Ok(Some(status)) => {
                        let (how, clean) = describe_status(status);
                        c.exit = Some(NodeExit {
                            node: c.kind.name().into(),
                            how,
                            clean,
                            at_s: None,
                        });
                    }
                    _ => all = false,
                }
            }
        }
        if all {
            break;
        }
        if now() - t1 > limit {
            for c in children.iter_mut().filter(|c| c.exit.is_none()) {
                let name = c.kind.name();
                tracing::warn!(
                    "node `{name}` did not exit within {} s: killing it",
                    cfg.launch.stop_timeout_s
                );
                let file = format!("{name}.stuck.txt");
                let seen = super::stuck::record(c.child.id(), &dir.join("nodes").join(&file))
                    .map_or(String::new(), |d| {
                        format!(" (it was {d}: see nodes/{file})")
                    });
                let _ = c.child.kill();
                let status = c.child.wait();
                c.exit = Some(NodeExit {
                    node: name.into(),
                    how: status.map_or("killed".into(), |s| {
                        format!("{} at the stop timeout{seen}", describe_status(s).0)
                    }),
                    clean: false,
                    at_s: None,
                });
            }
            break;
        }
        nap(2);
    }
    note
}
