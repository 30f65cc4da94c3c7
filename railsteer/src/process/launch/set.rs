//! The process set of one launch: its nodes started in dependency order,
//! each once the one before is up; watched until the scenario ends, a node
//! or the HIL peer ends, or a signal asks to stop; then stopped in order.

use super::children::{describe_status, ready_topic, shut_down, stop_peer, NodeChild};
use super::nap;
use super::observer::Observer;
use super::signals::SignalFaults;
use crate::summary::NodeExit;
use rt_core::exec::clock::{monotonic_ns, sleep_until};
use rt_core::msg::Phase;
use rt_core::NodeKind;
use stack::config::Config;
use std::io::{IsTerminal, Write as _};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// What every node of the run is started with.
pub(super) struct NodeCommand<'a> {
    /// The railsteer binary.
    pub(super) exe: PathBuf,
    /// The run's effective config.
    pub(super) config_path: &'a Path,
    /// The run's iceoryx2 prefix.
    pub(super) prefix: &'a str,
    /// The run folder.
    pub(super) dir: &'a Path,
    /// The run's fault plan, if any.
    pub(super) plan_path: Option<&'a Path>,
}

/// The launcher's side of a running process set.
pub(super) struct ProcessSet<'a> {
    pub(super) cfg: &'a Config,
    pub(super) command: NodeCommand<'a>,
    /// The run's zero on the monotonic clock.
    pub(super) epoch: u64,
    /// Set by SIGINT and SIGTERM.
    pub(super) stop: Arc<AtomicBool>,
    pub(super) obs: Observer,
    pub(super) children: Vec<NodeChild>,
    /// `railsteer hil-peer`, when the launch started it.
    pub(super) peer: Option<Child>,
}

/// How the run phase ended.
pub(super) struct Watched {
    /// Why it stopped.
    pub(super) reason: String,
    /// The nodes' ends seen during the run.
    pub(super) exits: Vec<NodeExit>,
    /// The nodes that ended, as `launch/control` bits.
    pub(super) ended: u8,
    /// The HIL peer's end, when it ended first.
    pub(super) peer_exit: Option<NodeExit>,
    /// The run clock's time when the run phase began.
    pub(super) run_start_ns: u64,
    /// The kernel's steal time over the run.
    pub(super) steal: crate::host::Steal,
}

impl ProcessSet<'_> {
    /// Nanoseconds since the run's zero.
    pub(super) fn now(&self) -> u64 {
        monotonic_ns().saturating_sub(self.epoch)
    }

    /// Starts node `kind` and waits until it is up.
    pub(super) fn start(&mut self, kind: NodeKind) -> anyhow::Result<()> {
        let c = &self.command;
        let mut cmd = Command::new(&c.exe);
        cmd.arg("node").arg(kind.name());
        if let Some(p) = c.plan_path {
            cmd.arg("--faults").arg(p);
        }
        let child = rt_core::exec::domain::without_inherited_fds(&mut cmd)
            .arg("--config")
            .arg(c.config_path)
            .arg("--prefix")
            .arg(c.prefix)
            .arg("--epoch-ns")
            .arg(self.epoch.to_string())
            .arg("--dir")
            .arg(c.dir)
            .arg("--launcher-pid")
            .arg(std::process::id().to_string())
            .stdin(Stdio::null())
            .process_group(0)
            .spawn()
            .map_err(|e| anyhow::anyhow!("cannot start node `{}`: {e}", kind.name()))?;
        tracing::debug!(node = kind.name(), pid = child.id(), "started");
        self.children.push(NodeChild {
            kind,
            child,
            exit: None,
        });
        self.await_ready(kind)
    }

    /// Holds the set in its hold phase until `kind` (the child started
    /// last) publishes on its topic; an error says why it did not.
    fn await_ready(&mut self, kind: NodeKind) -> anyhow::Result<()> {
        let cfg = self.cfg;
        let hil = cfg.io.backend == stack::config::IoBackend::Udp;
        let ready_timeout_ns = (cfg.launch.ready_timeout_s * 1e9) as u64;
        let since = self.now();
        loop {
            let now = self.now();
            self.obs.publish(Phase::Hold, 0, now);
            self.obs.poll();
            if self.obs.ready[kind as usize] {
                return Ok(());
            }
            let c = self.children.last_mut().expect("started before awaited");
            if let Ok(Some(status)) = c.child.try_wait() {
                let (what, _) = describe_status(status);
                anyhow::bail!("node `{}` ended while coming up: {what}", kind.name());
            }
            if let Some(Ok(Some(status))) = self.peer.as_mut().map(|p| p.try_wait()) {
                let (what, _) = describe_status(status);
                anyhow::bail!(
                    "`railsteer hil-peer` ended while the set came up: {what} (see its log above)"
                );
            }
            if self.now() - since > ready_timeout_ns {
                let hint = match (hil, kind) {
                    (true, NodeKind::Sensors) => format!(
                        "; is the I/O box sending measurements from {} to {}?",
                        cfg.io.box_sensors_addr, cfg.io.sensors_addr
                    ),
                    (true, NodeKind::Actuators) => format!(
                        "; is the I/O box sending feedback from {} to {}?",
                        cfg.io.box_actuators_addr, cfg.io.actuators_addr
                    ),
                    _ => String::new(),
                };
                anyhow::bail!(
                    "node `{}` did not come up within {} s (no sample on `{}`){hint}",
                    kind.name(),
                    cfg.launch.ready_timeout_s,
                    ready_topic(kind)
                );
            }
            if self.stop.load(Ordering::Relaxed) {
                anyhow::bail!("interrupted while starting `{}`", kind.name());
            }
            nap(2);
        }
    }

    /// Stops what a failed start-up has started, nodes first.
    pub(super) fn abort(&mut self) {
        let epoch = self.epoch;
        let now = move || monotonic_ns().saturating_sub(epoch);
        shut_down(
            &mut self.obs,
            &mut self.children,
            (self.cfg, self.command.dir),
            &now,
            0,
        );
        if let Some(p) = &mut self.peer {
            stop_peer(p, self.cfg);
        }
    }

    /// The run phase: publishes `run`, applies the plan's signal faults,
    /// notes every node that ends, shows the status line on a terminal
    /// (`status`) and tells a service manager (`notifier`: the watchdog,
    /// the status), until the scenario's end or another reason to stop.
    pub(super) fn watch(
        &mut self,
        signals: &mut SignalFaults,
        status: bool,
        notifier: &mut super::notify::Notifier,
        live: &mut Option<crate::live::LiveServer>,
        control: &mut Option<crate::reset::ControlServer>,
    ) -> Watched {
        let mut window = crate::live::Window::default();
        let mut last_live: Option<u64> = None;
        let cfg = self.cfg;
        let hil = cfg.io.backend == stack::config::IoBackend::Udp;
        let duration_ns = (cfg.run.duration_s * 1e9) as u64;
        let run_start = self.now();
        let mut ended: u8 = 0;
        let mut exits = Vec::new();
        let show_status = status && std::io::stderr().is_terminal();
        let mut last_status = 0u64;
        let mut next = monotonic_ns();
        let tick_ns = cfg.run.tick_us * 1000;
        let mut peer_exit = None;
        let mut steal = crate::host::Steal::default();
        let mut last_steal = None;
        let reason = loop {
            if last_steal.is_none_or(|t| self.now() - t >= 100_000_000) {
                last_steal = Some(self.now());
                steal.sample(self.now());
            }
            if hil {
                self.obs.clock_time_ns = Some(self.now() - run_start);
            }
            let now = self.now();
            self.obs.publish(Phase::Run, ended, now);
            if let Some(a) = self.obs.poll() {
                let e2e_ns = a.header.stamp_ns.saturating_sub(a.header.origin_ns);
                window.push(now, e2e_ns as f64 * 1e-3);
            }
            if let Some(server) = live.as_mut() {
                if last_live.is_none_or(|t| now.saturating_sub(t) >= crate::live::EVERY_NS) {
                    last_live = Some(now);
                    let elapsed_s = (now - run_start) as f64 * 1e-9;
                    let mut st = self.obs.live_status(elapsed_s, self.command.dir, &window);
                    server.serve(&mut st);
                }
            }
            if let Some(c) = control.as_mut() {
                let mode = self
                    .obs
                    .last_permit
                    .map_or("unknown", |p| rt_core::msg::Mode::from_u8(p.mode).name());
                let asked = c.serve(now, mode);
                if asked > 0 {
                    self.obs.resets += asked;
                    tracing::info!("reset requested: the supervisor clears its latched faults");
                }
            }
            if let Some(t) = self.obs.clock_time_ns {
                signals.apply(t / tick_ns, 0.0, &mut self.children);
            } else if let Some(t) = self.obs.last_truth {
                signals.apply(t.sim_time_ns / tick_ns, t.position_m, &mut self.children);
            }
            let at_s = self.now() as f64 * 1e-9;
            for c in self.children.iter_mut().filter(|c| c.exit.is_none()) {
                if let Ok(Some(status)) = c.child.try_wait() {
                    let (what, ok) = describe_status(status);
                    let e = NodeExit {
                        node: c.kind.name().into(),
                        how: what.clone(),
                        clean: ok,
                        // Run-clock seconds here; plant time once gathered.
                        at_s: Some(at_s),
                    };
                    if show_status {
                        crate::err!("\r\x1b[2K");
                    }
                    tracing::warn!("node `{}` ended during the run: {what}", c.kind.name());
                    ended |= c.kind.bit();
                    c.exit = Some(e.clone());
                    exits.push(e);
                }
            }
            let sim_ns = self
                .obs
                .clock_time_ns
                .unwrap_or(self.obs.last_truth.map_or(0, |t| t.sim_time_ns));
            if sim_ns >= duration_ns {
                break "end of the scenario".to_string();
            }
            if let Some(Ok(Some(status))) = self.peer.as_mut().map(|p| p.try_wait()) {
                // Ending before the launch told it to is never clean.
                let (how, _) = describe_status(status);
                peer_exit = Some(NodeExit {
                    node: "hil-peer".into(),
                    how: how.clone(),
                    clean: false,
                    at_s: Some(self.now() as f64 * 1e-9),
                });
                break format!("the hil-peer ended: {how}");
            }
            if self.stop.load(Ordering::Relaxed) {
                break "stop requested (signal)".to_string();
            }
            if ended & NodeKind::Plant.bit() != 0 {
                break "the plant ended".to_string();
            }
            if self.now() - run_start > duration_ns + 10_000_000_000 {
                break "the scenario did not end within 10 s of its duration".to_string();
            }
            notifier.tick(self.now(), || {
                self.obs.status_line((self.now() - run_start) as f64 * 1e-9)
            });
            if show_status && self.now() - last_status >= 100_000_000 {
                last_status = self.now();
                let line = self.obs.status_line((self.now() - run_start) as f64 * 1e-9);
                crate::err!("\r\x1b[2K{line}");
                let _ = std::io::stderr().flush();
            }
            next += 5_000_000;
            sleep_until(next);
        };
        if show_status {
            crate::errln!();
        }
        if let Some(server) = live.as_mut() {
            let elapsed_s = (self.now() - run_start) as f64 * 1e-9;
            let mut st = self.obs.live_status(elapsed_s, self.command.dir, &window);
            st.ended = Some(reason.clone());
            server.serve(&mut st);
        }
        steal.sample(self.now());
        Watched {
            reason,
            exits,
            ended,
            peer_exit,
            run_start_ns: run_start,
            steal,
        }
    }

    /// The orderly stop after the run: the nodes (permits withdrawn, force
    /// at zero, then exit), then the HIL peer. Returns every end, and how
    /// the stop went.
    pub(super) fn stop(&mut self, run: &mut Watched) -> String {
        let epoch = self.epoch;
        let now = move || monotonic_ns().saturating_sub(epoch);
        let note = shut_down(
            &mut self.obs,
            &mut self.children,
            (self.cfg, self.command.dir),
            &now,
            run.ended,
        );
        for c in &self.children {
            if let Some(e) = &c.exit {
                if !run.exits.iter().any(|x: &NodeExit| x.node == e.node) {
                    run.exits.push(e.clone());
                }
            }
        }
        if let Some(p) = &mut self.peer {
            // After the nodes: the box's watchdog has seen the demands stop.
            let e = run
                .peer_exit
                .take()
                .unwrap_or_else(|| stop_peer(p, self.cfg));
            run.exits.push(e);
        }
        note
    }
}
