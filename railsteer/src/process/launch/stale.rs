//! Iceoryx2 leftovers of earlier launches whose processes all died without
//! cleaning up.

use super::*;

/// The generated prefixes (`rs<pid>_<n>_`) that have files in /dev/shm and
/// whose launcher (the pid in the name) is no longer running.
pub(super) fn generated_prefixes_in_shm() -> Vec<String> {
    let mut found: Vec<String> = std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .filter_map(|e| {
                    let name = e.file_name().to_string_lossy().into_owned();
                    let rest = name.strip_prefix("rs")?;
                    let (pid, rest) = rest.split_once('_')?;
                    let (n, _) = rest.split_once('_')?;
                    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
                    let gone = !Path::new("/proc").join(pid).exists();
                    (digits(pid) && digits(n) && gone).then(|| format!("rs{pid}_{n}_"))
                })
                .collect()
        })
        .unwrap_or_default();
    found.sort();
    found.dedup();
    found
}

/// Removes what earlier launches left when every process of theirs died
/// without cleaning up (a power cut, the whole process group killed at
/// once): the resources of each generated prefix whose launcher is gone
/// and which has no live node.
pub(super) fn remove_stale_runs() {
    for prefix in generated_prefixes_in_shm() {
        match rt_core::ipc::live_nodes(&prefix) {
            Ok(live) if live.is_empty() => match rt_core::ipc::remove_domain_leftovers(&prefix) {
                Ok(true) => tracing::info!("removed stale iceoryx2 resources of `{prefix}`"),
                Ok(false) => {}
                Err(e) => tracing::warn!("cannot remove stale `{prefix}`: {e}"),
            },
            Ok(live) => {
                let named: Vec<String> = live
                    .iter()
                    .map(|(name, pid)| format!("`{name}` (pid {pid})"))
                    .collect();
                tracing::info!(
                    "leaving `{prefix}` alone: its launcher is gone, but iceoryx2 counts its \
                     node(s) {} alive",
                    named.join(", ")
                );
            }
            Err(e) => tracing::warn!("cannot tell whether `{prefix}` still runs: {e}"),
        }
    }
}
