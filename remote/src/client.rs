//! `railsteer-remote monitor` and `railsteer-remote reset` (what `railsteer
//! monitor --connect` and `railsteer reset --connect` run): a launch on
//! another computer, reached through its bridge as a Zenoh client.

use anyhow::{bail, Context as _};
use railsteer::live::LiveStatus;
use railsteer::monitor::Update;
use railsteer::remote::{RemoteArgs, RESET_KEY, STATUS_KEY};
use rt_core::exec::clock::monotonic_ns;
use std::collections::BTreeSet;
use std::time::Duration;
use zenoh::Wait as _;

/// How long the client waits for a vehicle's first status, or for the
/// answer to a reset.
const WAIT: Duration = Duration::from_secs(3);

/// The password of `--user`: `--password-file`'s first line, or
/// `RAILSTEER_PASSWORD`.
fn password(a: &RemoteArgs) -> anyhow::Result<String> {
    if let Some(f) = &a.password_file {
        let text = std::fs::read_to_string(f)
            .with_context(|| format!("--password-file {}", f.display()))?;
        let first = text.lines().next().unwrap_or_default().trim().to_string();
        if first.is_empty() {
            bail!("--password-file {}: its first line is empty", f.display());
        }
        return Ok(first);
    }
    std::env::var("RAILSTEER_PASSWORD").map_err(|_| {
        anyhow::anyhow!("--user needs a password: --password-file FILE or RAILSTEER_PASSWORD")
    })
}

/// A client session at `--connect`, authenticated as `--user` if given.
fn open(a: &RemoteArgs) -> anyhow::Result<(zenoh::Session, String)> {
    let Some(endpoint) = a.connect.clone() else {
        bail!("--connect ENDPOINT is required (the bridge's `tcp/HOST:PORT`)");
    };
    if !endpoint.starts_with("tcp/") {
        bail!("--connect `{endpoint}`: expected a Zenoh TCP endpoint, `tcp/HOST:PORT`");
    }
    let pw = a.user.as_ref().map(|_| password(a)).transpose()?;
    let user = a.user.as_deref().zip(pw.as_deref());
    let session = zenoh::open(crate::zconfig::client(&endpoint, user)?)
        .wait()
        .map_err(crate::zerr)
        .with_context(|| {
            format!(
                "cannot connect to {endpoint}: no bridge listens there, or it refused {}",
                match &a.user {
                    Some(u) => format!("user `{u}` with that password"),
                    None => "a client without a user (give --user)".into(),
                }
            )
        })?;
    Ok((session, endpoint))
}

/// The vehicle id of a key `railsteer/<id>/...`.
fn vehicle_of(key: &str) -> Option<&str> {
    key.strip_prefix("railsteer/")?.split('/').next()
}

/// `--vehicle`, or the one vehicle whose status arrives within [`WAIT`].
fn vehicle(session: &zenoh::Session, a: &RemoteArgs, endpoint: &str) -> anyhow::Result<String> {
    if let Some(v) = &a.vehicle {
        return Ok(v.clone());
    }
    let sub = session
        .declare_subscriber(format!("railsteer/*/{STATUS_KEY}"))
        .wait()
        .map_err(crate::zerr)?;
    let mut seen = BTreeSet::new();
    let t0 = monotonic_ns();
    while monotonic_ns() - t0 < WAIT.as_nanos() as u64 {
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(100)) {
            if let Some(v) = vehicle_of(s.key_expr().as_str()) {
                seen.insert(v.to_string());
                if seen.len() == 1 {
                    // Give a second vehicle a moment to show itself.
                    if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(300)) {
                        if let Some(v) = vehicle_of(s.key_expr().as_str()) {
                            seen.insert(v.to_string());
                        }
                    }
                    break;
                }
            }
        }
    }
    match seen.len() {
        1 => Ok(seen.into_iter().next().unwrap_or_default()),
        0 => bail!(
            "no vehicle's status came from {endpoint} within {} s: is a launch with [bridge] \
             running there, and is this user granted `status`? (or name the vehicle with --vehicle)",
            WAIT.as_secs()
        ),
        _ => bail!(
            "{endpoint} serves several vehicles ({}): choose one with --vehicle",
            seen.into_iter().collect::<Vec<_>>().join(", ")
        ),
    }
}

/// `railsteer-remote monitor`: the monitor's screen, fed with the
/// vehicle's status over Zenoh.
pub fn monitor(a: &RemoteArgs) -> anyhow::Result<()> {
    let (session, endpoint) = open(a)?;
    let id = vehicle(&session, a, &endpoint)?;
    let sub = session
        .declare_subscriber(format!("railsteer/{id}/{STATUS_KEY}"))
        .wait()
        .map_err(crate::zerr)?;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("statuses".into())
        .spawn(move || {
            while let Ok(s) = sub.recv() {
                let Ok(text) = s.payload().try_to_string() else {
                    continue;
                };
                match serde_json::from_str::<LiveStatus>(&text) {
                    Ok(st) => {
                        if tx.send(Update::Status(Box::new(st))).is_err() {
                            return;
                        }
                    }
                    Err(e) => tracing::warn!("a status that does not parse: {e}"),
                }
            }
        })?;
    railsteer::monitor::show(&format!("{endpoint}, vehicle {id}"), rx)?;
    let _ = session.close().wait();
    Ok(())
}

/// `railsteer-remote reset`: asks the bridge to clear the latched faults;
/// prints the supervisor's answer, or fails with why it was refused.
pub fn reset(a: &RemoteArgs) -> anyhow::Result<()> {
    let (session, endpoint) = open(a)?;
    let vehicle = a.vehicle.as_deref().unwrap_or("*");
    let replies = session
        .get(format!("railsteer/{vehicle}/{RESET_KEY}"))
        .timeout(WAIT)
        .wait()
        .map_err(crate::zerr)?;
    let mut answers = Vec::new();
    while let Ok(r) = replies.recv() {
        match r.result() {
            Ok(sample) => answers.push(Ok((
                vehicle_of(sample.key_expr().as_str())
                    .unwrap_or(vehicle)
                    .to_string(),
                sample
                    .payload()
                    .try_to_string()
                    .unwrap_or_default()
                    .into_owned(),
            ))),
            Err(e) => answers.push(Err(e
                .payload()
                .try_to_string()
                .unwrap_or_default()
                .into_owned())),
        }
    }
    let _ = session.close().wait();
    if answers.is_empty() {
        bail!(
            "reset refused: no answer from {endpoint} within {} s: {} is not granted reset{}, \
             or no launch with [bridge] runs there",
            WAIT.as_secs(),
            a.user
                .as_deref()
                .map_or("a client without a user".to_string(), |u| format!(
                    "user `{u}`"
                )),
            a.vehicle
                .as_deref()
                .map_or(String::new(), |v| format!(" on vehicle `{v}`"))
        );
    }
    let mut failed = None;
    for answer in answers {
        match answer {
            Ok((v, text)) => railsteer::outln!("vehicle {v}: {text}"),
            Err(why) => failed = Some(why),
        }
    }
    match failed {
        Some(why) => bail!("the bridge at {endpoint} answered: {why}"),
        None => Ok(()),
    }
}
