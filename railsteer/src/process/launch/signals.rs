//! The fault plan's node faults that are the launcher's to apply:
//! signals (a node killed, frozen and thawed) at their onsets in plant
//! time.

use super::*;

/// The faults of a plan that the launcher applies by signal: a node killed
/// (SIGKILL), frozen (SIGSTOP, then SIGCONT after its duration), the
/// supervisor killed.
pub(super) struct SignalFaults {
    pub(super) injector: stack::faults::Injector,
    pub(super) injector_tick_s: f64,
    pub(super) faults: Vec<stack::faults::Fault>,
    pub(super) done: Vec<bool>,
    /// Frozen nodes and the monotonic time to thaw them.
    pub(super) frozen: Vec<(NodeKind, u64)>,
    /// Plant time (s) at which each fault's signal went out.
    pub sent_s: Vec<Option<f64>>,
}

impl SignalFaults {
    pub(super) fn new(plan: &[stack::faults::Fault], cfg: &Config) -> Self {
        Self {
            injector: stack::faults::Injector::new(
                plan,
                cfg.run.tick_us as f64 * 1e-6,
                0,
                &cfg.actuators,
            ),
            injector_tick_s: cfg.run.tick_us as f64 * 1e-6,
            faults: plan.to_vec(),
            done: vec![false; plan.len()],
            frozen: Vec::new(),
            sent_s: vec![None; plan.len()],
        }
    }

    pub(super) fn signal(children: &[NodeChild], kind: NodeKind, sig: nix::sys::signal::Signal) {
        if let Some(c) = children.iter().find(|c| c.kind == kind && c.exit.is_none()) {
            let pid = nix::unistd::Pid::from_raw(c.child.id() as i32);
            if let Err(e) = nix::sys::signal::kill(pid, sig) {
                tracing::warn!("fault plan: {sig} to `{}`: {e}", kind.name());
            } else {
                tracing::info!("fault plan: {sig} to `{}`", kind.name());
            }
        }
    }

    pub(super) fn apply(&mut self, tick: u64, position_m: f64, children: &mut [NodeChild]) {
        let tick_s = self.injector_tick_s;
        use nix::sys::signal::Signal;
        use stack::faults::{FaultKind, Target};
        self.injector.advance(tick, position_m);
        for (i, f) in self.faults.iter().enumerate() {
            if self.done[i] || self.injector.started[i].is_none() {
                continue;
            }
            let Target::Node(kind) = f.target else {
                self.done[i] = true;
                continue;
            };
            match f.kind {
                FaultKind::Killed | FaultKind::SupervisorKilled => {
                    Self::signal(children, kind, Signal::SIGKILL);
                    self.sent_s[i] = Some(tick as f64 * tick_s);
                }
                FaultKind::Frozen => {
                    Self::signal(children, kind, Signal::SIGSTOP);
                    self.sent_s[i] = Some(tick as f64 * tick_s);
                    let d = f.duration_s.unwrap_or(0.0);
                    self.frozen.push((kind, monotonic_ns() + (d * 1e9) as u64));
                }
                _ => {}
            }
            self.done[i] = true;
        }
        let now = monotonic_ns();
        self.frozen.retain(|&(kind, until)| {
            if now >= until {
                Self::signal(children, kind, Signal::SIGCONT);
                false
            } else {
                true
            }
        });
    }

    /// Thaws every node still frozen, so the orderly stop reaches it.
    pub(super) fn release(&mut self, children: &mut [NodeChild]) {
        for (kind, _) in self.frozen.drain(..) {
            Self::signal(children, kind, nix::sys::signal::Signal::SIGCONT);
        }
    }
}
