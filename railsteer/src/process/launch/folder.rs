//! The run folder of a launch: the nodes' reports gathered, the rows
//! completed from the recording, the summary, and the replay check.

use super::*;

/// Builds the run folder's contents from what the nodes wrote.
pub(super) fn gather(
    cfg: &Config,
    dir: &Path,
    mut exits: Vec<NodeExit>,
    stop: String,
    (run_start_ns, steal, load): (u64, &crate::host::Steal, Option<String>),
) -> anyhow::Result<Summary> {
    let plant: PlantReport = match (cfg.io.backend, cfg.io.peer) {
        (IoBackend::Udp, IoPeer::External) => PlantReport {
            // The vehicle is behind the link: its time series is the box's.
            rows: Vec::new(),
            outer_is_left: stack::parts::build_plant(cfg, plant::Variant::Active)
                .track()
                .dominant_curvature_1pm()
                >= 0.0,
            ticks: 0,
            run_start_ns,
        },
        (IoBackend::Udp, IoPeer::HilPeer) => {
            let mut p: PlantReport = read_json(&dir.join("peer").join("plant-rows.json"))
                .context("the hil-peer's recording (did the hil-peer end abnormally?)")?;
            fill_in_from_recording(dir, &mut p);
            p
        }
        _ => read_json(&dir.join("nodes").join("plant-rows.json"))
            .context("the plant's recording (did the plant node end abnormally?)")?,
    };
    // Every time in the summary is plant time, the rows' time axis.
    let zero_ns = plant.run_start_ns;
    for e in &mut exits {
        e.at_s = e.at_s.map(|t| t - zero_ns as f64 * 1e-9);
    }
    let sup: Option<SupervisorReport> =
        read_json(&dir.join("nodes").join("supervisor-faults.json")).ok();
    let reports: Vec<NodeReport> = NodeKind::ALL
        .iter()
        .filter_map(|&k| read_report(dir, k).ok())
        .collect();
    let mut links: std::collections::BTreeMap<String, iolink::Counters> = reports
        .iter()
        .filter_map(|r| Some((r.node.clone(), r.link?)))
        .collect();
    if let Ok(p) = read_json::<crate::hil_peer::PeerReport>(&dir.join("peer").join("peer.json")) {
        links.insert("hil-peer".into(), p.demands);
    }
    let vehicle = stack::parts::build_plant(cfg, plant::Variant::Active)
        .vehicle()
        .clone();
    let final_mode = sup.as_ref().map(|s| match s.mode_before_stop.as_str() {
        "active" => Mode::Active,
        "arming" => Mode::Arming,
        "latched" => Mode::Latched,
        _ => Mode::Passive,
    });
    let outcome = SimOutcome {
        variant: plant::Variant::Active,
        rows: plant.rows,
        outer_is_left: plant.outer_is_left,
        ticks: plant.ticks,
        vehicle,
        controller: Some(cfg.controller.kind),
        final_mode,
        faults: sup
            .map(|s| s.faults)
            .unwrap_or_default()
            .into_iter()
            .map(|mut f| {
                f.detected_ns = f.detected_ns.saturating_sub(zero_ns);
                f.evidence_ns = f.evidence_ns.saturating_sub(zero_ns);
                f
            })
            .collect(),
        final_point: None,
        final_stroke_held: [false; rt_core::msg::WHEELSETS],
    };
    let gaps: Vec<crate::host::NodeGaps> = reports
        .iter()
        .map(|r| crate::host::NodeGaps {
            node: &r.node,
            cpus: &r.attestation.cpus,
            gaps: &r.gaps,
            dropped: r.gaps_dropped,
        })
        .collect();
    let latched: Vec<(String, f64)> = outcome
        .faults
        .iter()
        .map(|f| (f.code.name().to_string(), f.detected_ns as f64 * 1e-9))
        .collect();
    let mut host = crate::host::report(
        &gaps,
        zero_ns,
        steal,
        &latched,
        cfg.supervisor.frame_timeout_ms,
    );
    let replay = replay_comparison(cfg, dir, zero_ns);
    if let Some(r) = &replay {
        crate::host::tie_to_played(&mut host, &r.frame_holes, cfg.supervisor.frame_timeout_ms);
    }
    let launch = LaunchSummary {
        deadline_misses: reports
            .iter()
            .map(|r| (r.node.clone(), r.deadline_misses))
            .collect(),
        lost_samples: reports
            .iter()
            .map(|r| (r.node.clone(), r.lost_samples))
            .collect(),
        attestation: reports.iter().map(|r| r.attestation.clone()).collect(),
        timing: reports
            .iter()
            .map(|r| (r.node.clone(), r.timing.clone()))
            .collect(),
        hops: reports
            .iter()
            .filter_map(|r| Some((r.node.clone(), r.hop.clone()?)))
            .collect(),
        loop_allocations_own: reports
            .iter()
            .map(|r| {
                let own = r.loop_allocations.saturating_sub(r.loop_loans);
                (r.node.clone(), own)
            })
            .collect(),
        loop_loans: reports
            .iter()
            .map(|r| (r.node.clone(), r.loop_loans))
            .collect(),
        cpu_s: reports.iter().map(|r| (r.node.clone(), r.cpu_s)).collect(),
        rss_mib: reports
            .iter()
            .map(|r| (r.node.clone(), r.rss_mib))
            .collect(),
        node_exits: exits,
        stop,
        io: cfg.io.backend.name().into(),
        links,
        replay,
        host,
        load,
        live: read_json(&dir.join("nodes").join("live.json")).ok(),
        bridge: read_json(&dir.join("nodes").join("bridge.json")).ok(),
        recorder: read_json(&dir.join("nodes").join("recorder.json")).ok(),
    };
    Ok(write_launch_run(dir, cfg, &outcome, launch)?)
}

/// The box knows forces and permits, not the controller's references nor
/// the supervisor's mode: a launch behind the link fills both into the
/// peer's rows from its recording (the newest command and permit at each
/// row's time). Without a recording the references stay unknown and the
/// summary gives no tracking error.
pub(super) fn fill_in_from_recording(dir: &Path, p: &mut PlantReport) {
    let Ok(tape) = stack::recording::read(&dir.join(stack::recording::FILE)) else {
        for r in &mut p.rows {
            if let Some(a) = &mut r.active {
                for w in &mut a.wheelsets {
                    w.reference_m = f64::NAN;
                }
            }
        }
        return;
    };
    let (mut c, mut q) = (0, 0);
    for r in &mut p.rows {
        let at = p.run_start_ns + (r.t_s * 1e9).round() as u64;
        while c + 1 < tape.commands.len() && tape.commands[c + 1].header.stamp_ns <= at {
            c += 1;
        }
        while q + 1 < tape.permits.len() && tape.permits[q + 1].header.stamp_ns <= at {
            q += 1;
        }
        let Some(a) = &mut r.active else { continue };
        if let Some(cmd) = tape.commands.get(c).filter(|x| x.header.stamp_ns <= at) {
            for (w, row) in a.wheelsets.iter_mut().enumerate() {
                row.reference_m = cmd.reference_m[w];
            }
        }
        if let Some(perm) = tape.permits.get(q).filter(|x| x.header.stamp_ns <= at) {
            a.mode = perm.mode;
        }
    }
}

/// With `io.backend = "replay"`: this run's commands against the played
/// recording's, and the holes in the played frames (`zero_ns` the run
/// clock's plant time zero); none when either recording cannot be read.
pub(super) fn replay_comparison(
    cfg: &Config,
    dir: &Path,
    zero_ns: u64,
) -> Option<crate::summary::ReplayComparison> {
    if cfg.io.backend != IoBackend::Replay {
        return None;
    }
    let read = |p: &Path| {
        stack::recording::read(p)
            .map_err(|e| tracing::warn!("no replay comparison: {e:#}"))
            .ok()
    };
    let recorded = read(&cfg.io.replay)?;
    let run = read(&dir.join(stack::recording::FILE))?;
    Some(crate::summary::ReplayComparison::new(
        &cfg.io.replay,
        &recorded,
        &run,
        zero_ns,
    ))
}
