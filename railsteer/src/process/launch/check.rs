//! `railsteer launch --check`: whether this machine gives the process set
//! what the config asks, without running it. Each node's real-time set-up
//! (policy, priority, CPUs, memory locking, the DMA latency request) is
//! applied, exactly as the node applies it, to a scratch thread of this
//! process, and the kernel's answer read back; the limits a service
//! manager sets (`LimitRTPRIO`, `LimitMEMLOCK`) and the shared-memory
//! folder iceoryx2 needs are checked beside it, and with `[bridge]` its
//! binary and its users.

use super::started_kinds;
use rt_core::exec::rt;
use stack::config::Config;

/// One line of the check.
#[derive(Debug, Clone, serde::Serialize)]
pub struct CheckItem {
    /// What was checked.
    pub what: String,
    /// Whether it is as the config asks.
    pub ok: bool,
    /// What the machine said.
    pub detail: String,
}

/// Checks `cfg` against this machine.
pub fn check(cfg: &Config) -> Vec<CheckItem> {
    let mut out = Vec::new();
    for k in started_kinds(cfg) {
        let p = cfg.launch.rt(k);
        let dma = cfg.launch.dma_latency;
        let name = k.name();
        // A scratch thread takes the set-up and ends: the process keeps
        // only the memory lock, released below.
        let a = std::thread::scope(|s| {
            s.spawn(|| {
                let (a, hold) = rt::apply(name, p, dma);
                drop(hold);
                a
            })
            .join()
        });
        out.push(match a {
            Ok(a) => CheckItem {
                what: format!("node {name}: real-time set-up"),
                ok: a.refused.is_empty(),
                detail: a.describe(),
            },
            Err(_) => CheckItem {
                what: format!("node {name}: real-time set-up"),
                ok: false,
                detail: "the check's thread panicked".into(),
            },
        });
    }
    let _ = nix::sys::mman::munlockall();
    for (what, res) in [
        ("RLIMIT_RTPRIO", nix::sys::resource::Resource::RLIMIT_RTPRIO),
        (
            "RLIMIT_MEMLOCK",
            nix::sys::resource::Resource::RLIMIT_MEMLOCK,
        ),
    ] {
        let detail = match nix::sys::resource::getrlimit(res) {
            Ok((soft, _)) if soft == nix::sys::resource::RLIM_INFINITY => "unlimited".to_string(),
            Ok((soft, _)) => format!("{soft} (root and CAP_SYS_NICE/CAP_IPC_LOCK go beyond it)"),
            Err(e) => format!("unknown: {e}"),
        };
        // Information: whether the limit suffices is what the set-ups
        // above found out.
        out.push(CheckItem {
            what: what.into(),
            ok: true,
            detail,
        });
    }
    let shm = std::path::Path::new("/dev/shm");
    let probe = shm.join(format!(".railsteer-check-{}", std::process::id()));
    let shm_ok = std::fs::write(&probe, b"x").and_then(|()| std::fs::remove_file(&probe));
    out.push(CheckItem {
        what: "shared memory (/dev/shm, for iceoryx2)".into(),
        ok: shm_ok.is_ok(),
        detail: match shm_ok {
            Ok(()) => "writable".into(),
            Err(e) => format!("cannot write: {e}"),
        },
    });
    if cfg.bridge.enabled {
        let r = super::bridge::check(cfg);
        out.push(CheckItem {
            what: format!("bridge on {}", cfg.bridge.listen),
            ok: r.is_ok(),
            detail: match r {
                Ok(()) => format!(
                    "railsteer-remote found; {}",
                    if cfg.bridge.has_access_control() {
                        format!(
                            "{} grant(s), users in {}",
                            cfg.bridge.grant.len(),
                            cfg.bridge.users_file.display()
                        )
                    } else {
                        "no access control: watch only, on loopback".into()
                    }
                ),
                Err(e) => format!("{e:#}"),
            },
        });
    }
    out
}
