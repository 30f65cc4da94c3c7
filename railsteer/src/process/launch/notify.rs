//! The service manager's notify protocol (`sd_notify(3)`, through the
//! `sd-notify` crate): under systemd with `Type=notify` the launcher says
//! `READY=1` once every node is up, `WATCHDOG=1` from its supervision loop
//! at half the unit's `WatchdogSec`, a `STATUS=` line a second, and
//! `STOPPING=1` when the orderly stop begins. Without `NOTIFY_SOCKET` in
//! the environment (any launch not under systemd) it does nothing.
//!
//! The nodes inherit the variables but never notify: only the launcher's
//! loop speaks for the set, which it watches (a node that ends stops the
//! run, and a launcher that hangs stops pinging).

use sd_notify::NotifyState;

/// How often the status line goes out.
const STATUS_EVERY_NS: u64 = 1_000_000_000;

/// The launcher's side of the protocol.
pub(super) struct Notifier {
    /// Whether a service manager listens (`NOTIFY_SOCKET` is set).
    on: bool,
    /// Half the watchdog interval, when the unit has one.
    ping_ns: Option<u64>,
    last_ping: Option<u64>,
    last_status: Option<u64>,
    warned: bool,
}

impl Notifier {
    /// From the environment the service manager set.
    pub(super) fn from_env() -> Self {
        let on = std::env::var_os("NOTIFY_SOCKET").is_some();
        let ping_ns = sd_notify::watchdog_enabled()
            .map(|d| (d.as_nanos() / 2).clamp(1, u64::MAX as u128) as u64);
        if on {
            tracing::info!(
                watchdog_ms = ping_ns.map(|n| n as f64 * 2e-6),
                "telling the service manager our state (NOTIFY_SOCKET)"
            );
        }
        Self {
            on,
            ping_ns,
            last_ping: None,
            last_status: None,
            warned: false,
        }
    }

    fn send(&mut self, states: &[NotifyState]) {
        if !self.on {
            return;
        }
        if let Err(e) = sd_notify::notify(states) {
            if !self.warned {
                self.warned = true;
                tracing::warn!("cannot notify the service manager: {e}");
            }
        }
    }

    /// Every node is up and the run begins.
    pub(super) fn ready(&mut self, status: &str) {
        self.send(&[NotifyState::Ready, NotifyState::Status(status)]);
    }

    /// One turn of the supervision loop at run-clock `now_ns`: pings the
    /// watchdog when due, and the status line (`status`, built only when
    /// it goes out) once a second.
    pub(super) fn tick(&mut self, now_ns: u64, status: impl FnOnce() -> String) {
        if !self.on {
            return;
        }
        if let Some(every) = self.ping_ns {
            if self
                .last_ping
                .is_none_or(|t| now_ns.saturating_sub(t) >= every)
            {
                self.last_ping = Some(now_ns);
                self.send(&[NotifyState::Watchdog]);
            }
        }
        if self
            .last_status
            .is_none_or(|t| now_ns.saturating_sub(t) >= STATUS_EVERY_NS)
        {
            self.last_status = Some(now_ns);
            let line = status();
            self.send(&[NotifyState::Status(&line)]);
        }
    }

    /// The orderly stop begins (`why`).
    pub(super) fn stopping(&mut self, why: &str) {
        let status = format!("stopping: {why}");
        self.send(&[NotifyState::Stopping, NotifyState::Status(&status)]);
    }
}
