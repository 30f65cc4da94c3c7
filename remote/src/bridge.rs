//! `railsteer-remote bridge --run DIR`: the Zenoh bridge a launch starts
//! (`[bridge]`). It reads what the launcher writes to its stdin (each
//! topic decimated to `bridge.rate-hz`, and the supervisor's log; see
//! `railsteer::process::launch`'s bridge) and the launcher's live status
//! (the run folder's `live.sock`, as `railsteer monitor` reads it), and
//! publishes them under `railsteer/<vehicle-id>/`; it answers
//! `railsteer/<vehicle-id>/reset` for the users granted it (through the
//! launcher's control socket, as `railsteer reset` asks). It never joins
//! the nodes' services, and nothing of the run waits for it: it ends when its input ends (the launch is over, or
//! the launcher died).

use crate::zerr;
use anyhow::Context as _;
use railsteer::remote::{BridgeReady, BridgeServed, READY, RESET_KEY, SERVED, STATUS_KEY};
use rt_core::exec::clock::{monotonic_ns, sleep_until};
use std::collections::HashMap;
use std::io::BufRead as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;
use zenoh::bytes::Encoding;
use zenoh::Wait as _;

/// Runs the bridge of the launch in `run`.
pub fn run(run: &Path) -> anyhow::Result<()> {
    let cfg = stack::config::Config::load(&run.join("config.toml"))?;
    let b = cfg.bridge.clone();
    let session = zenoh::open(crate::zconfig::bridge(&b)?)
        .wait()
        .map_err(zerr)
        .with_context(|| format!("opening the bridge on {}", b.listen))?;
    let keys = b.key_prefix();
    let stop = Arc::new(AtomicBool::new(false));
    let counts = Arc::new(Counts::default());

    let resets = {
        let q = session
            .declare_queryable(format!("{keys}/{RESET_KEY}"))
            .wait()
            .map_err(zerr)
            .context("declaring the reset queryable")?;
        let (stop, counts, run) = (Arc::clone(&stop), Arc::clone(&counts), run.to_path_buf());
        let access = b.has_access_control();
        let key = format!("{keys}/{RESET_KEY}");
        std::thread::Builder::new()
            .name("resets".into())
            .spawn(move || serve_resets(&q, &key, access, &run, &stop, &counts))?
    };
    let statuses = {
        let publisher = session
            .declare_publisher(format!("{keys}/{STATUS_KEY}"))
            .encoding(Encoding::APPLICATION_JSON)
            .wait()
            .map_err(zerr)?;
        let (stop, counts, sock) = (
            Arc::clone(&stop),
            Arc::clone(&counts),
            run.join(railsteer::live::SOCKET),
        );
        std::thread::Builder::new()
            .name("statuses".into())
            .spawn(move || relay_statuses(&sock, &publisher, &stop, &counts))?
    };

    let ready = BridgeReady {
        listen: b.listen.clone(),
        keys: keys.clone(),
        access_control: b.has_access_control(),
        pid: std::process::id(),
    };
    let path = run.join(READY);
    std::fs::write(&path, serde_json::to_string_pretty(&ready)?)
        .with_context(|| format!("writing {}", path.display()))?;
    tracing::info!(
        "serving {keys}/** on {}{}",
        b.listen,
        if ready.access_control {
            ", users and grants from the config"
        } else {
            " to anyone who reaches it (watch only)"
        }
    );

    let mut served = BridgeServed::default();
    let mut publishers = HashMap::new();
    for line in std::io::stdin().lock().split(b'\n') {
        let Ok(line) = line else { break };
        let mut parts = line.splitn(3, |c| *c == b'\t');
        let (Some(topic), Some(_stamp), Some(json)) = (parts.next(), parts.next(), parts.next())
        else {
            served.bad_lines += 1;
            continue;
        };
        let Ok(topic) = std::str::from_utf8(topic) else {
            served.bad_lines += 1;
            continue;
        };
        if !publishers.contains_key(topic) {
            let p = session
                .declare_publisher(format!("{keys}/{topic}"))
                .encoding(Encoding::APPLICATION_JSON)
                .wait()
                .map_err(zerr)
                .with_context(|| format!("declaring the publisher of {keys}/{topic}"))?;
            publishers.insert(topic.to_string(), p);
        }
        if publishers[topic].put(json.to_vec()).wait().is_ok() {
            if topic == railsteer::remote::LOG_KEY {
                served.log_entries += 1;
            } else {
                *served.samples.entry(topic.to_string()).or_default() += 1;
            }
        }
    }
    // The input ended: the launch is over (or its launcher is gone).
    stop.store(true, Ordering::Release);
    let _ = statuses.join();
    let _ = resets.join();
    drop(publishers);
    served.statuses = counts.statuses.load(Ordering::Relaxed);
    served.resets = counts.resets.load(Ordering::Relaxed);
    served.resets_refused = counts.refused.load(Ordering::Relaxed);
    let _ = session.close().wait();
    let out = run.join("nodes").join(SERVED);
    let _ = std::fs::write(&out, serde_json::to_string_pretty(&served)?);
    tracing::info!(
        "the launch ended: {} samples, {} statuses, {} log entries published; {} reset(s) done, {} refused",
        served.samples.values().sum::<u64>(),
        served.statuses,
        served.log_entries,
        served.resets,
        served.resets_refused
    );
    Ok(())
}

#[derive(Default)]
struct Counts {
    statuses: AtomicU64,
    resets: AtomicU64,
    refused: AtomicU64,
}

/// Republishes each status line of the launcher's `live.sock`, connecting
/// once it exists, until it closes or the bridge stops.
fn relay_statuses(
    sock: &PathBuf,
    publisher: &zenoh::pubsub::Publisher<'_>,
    stop: &AtomicBool,
    counts: &Counts,
) {
    let stream = loop {
        if stop.load(Ordering::Acquire) {
            return;
        }
        match std::os::unix::net::UnixStream::connect(sock) {
            Ok(s) => break s,
            Err(_) => sleep_until(monotonic_ns() + 100_000_000),
        }
    };
    for line in std::io::BufReader::new(stream).lines() {
        let Ok(line) = line else { break };
        if publisher.put(line).wait().is_ok() {
            counts.statuses.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// Answers each reset query: refused without access control (anyone could
/// have sent it); otherwise, since only a user granted `reset` gets a
/// query through, passed to the supervisor, and answered with the mode it
/// answers with.
fn serve_resets(
    q: &zenoh::query::Queryable<zenoh::handlers::FifoChannelHandler<zenoh::query::Query>>,
    key: &str,
    access_control: bool,
    run: &Path,
    stop: &AtomicBool,
    counts: &Counts,
) {
    while !stop.load(Ordering::Acquire) {
        let Ok(Some(query)) = q.recv_timeout(Duration::from_millis(100)) else {
            continue;
        };
        let answer = if access_control {
            railsteer::reset::request(run)
                .map(|mode| format!("supervisor mode after the reset: {mode}"))
                .map_err(|e| format!("the reset failed: {e:#}"))
        } else {
            Err(
                "refused: this bridge has no access control (set bridge.users-file and a \
                 [[bridge.grant]] with reset = true), so it clears no fault for anyone"
                    .to_string(),
            )
        };
        let sent = match &answer {
            Ok(text) => {
                counts.resets.fetch_add(1, Ordering::Relaxed);
                tracing::info!("remote reset: {text}");
                query.reply(key, text.clone()).wait()
            }
            Err(why) => {
                counts.refused.fetch_add(1, Ordering::Relaxed);
                tracing::warn!("remote reset: {why}");
                query.reply_err(why.clone()).wait()
            }
        };
        if let Err(e) = sent {
            tracing::warn!("answering a remote reset: {e}");
        }
    }
}
