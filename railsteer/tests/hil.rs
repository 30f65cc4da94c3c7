//! The vehicle behind a UDP I/O link: `railsteer launch` with
//! `io.backend = "udp"` against `railsteer hil-peer`, over real loopback
//! sockets.
//!
//! As in the launch suite, no test asserts a wall-clock bound: every
//! assertion is on what the run reports, recorded or counted.

// Tests, benchmarks and examples print to a terminal or to the test
// harness, which never goes away under them: the plain macros are fine.
#![allow(clippy::disallowed_macros)]

use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

mod common;
use common::{
    leftovers, processes, replay, same_physics, short_curve, spoiled_by_host, unless_spoiled,
};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// `n` loopback ports free now (bound together, then released).
fn free_ports(n: usize) -> Vec<u16> {
    let socks: Vec<UdpSocket> = (0..n)
        .map(|_| UdpSocket::bind("127.0.0.1:0").unwrap())
        .collect();
    socks
        .iter()
        .map(|s| s.local_addr().unwrap().port())
        .collect()
}

fn addr(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

/// The short scenario, `duration_s` long, with a prefix and an `[io]`
/// table of the test's own.
fn config(dir: &Path, name: &str, duration_s: f64, io: &str) -> PathBuf {
    let prefix = format!("rsh{}{name}_", std::process::id());
    short_curve(dir, &prefix, duration_s, &format!("\n[io]\n{io}"))
}

/// The `[io]` keys of a UDP link: `peer` (a `peer = ...` line, or none),
/// the four addresses `[sensors, actuators, box-sensors, box-actuators]`
/// on the loopback, and `extra` lines.
fn udp_io(peer: &str, [s, a, bs, ba]: [u16; 4], extra: &str) -> String {
    format!(
        "backend = \"udp\"\n{peer}sensors-addr = \"{}\"\nactuators-addr = \"{}\"\n\
         box-sensors-addr = \"{}\"\nbox-actuators-addr = \"{}\"\n{extra}",
        addr(s),
        addr(a),
        addr(bs),
        addr(ba)
    )
}

fn prefix_of(cfg: &Path) -> String {
    cfg.file_stem().unwrap().to_string_lossy().into_owned()
}

fn launch(dir: &Path, cfg: &Path) -> (std::process::Output, serde_json::Value) {
    let o = Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .args(["launch", "--json", "--quiet", "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(dir.join("runs"))
        .output()
        .unwrap();
    let s = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "no summary on stdout ({e}); stderr:\n{}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    (o, s)
}

/// The whole loop, with real sockets between the vehicle side and the
/// vehicle, runs the scenario with the physics of the simulated backends.
///
/// The tolerance is [`same_physics`]'s.
#[test]
fn the_loop_through_the_hil_peer_over_udp_has_the_simulations_physics() {
    let _turn = serial();
    // At the safety defaults: a stall of the host longer than the 15 ms
    // timeouts is a real outage over the link, and ends the run passive;
    // such a run is spoiled (the host report ties its fault to the stall)
    // and the test runs it again rather than widen the timeouts.
    let (tmp, cfg_path, s, sim) = unless_spoiled("the loop over UDP", |i| {
        let tmp = tempfile::tempdir().unwrap();
        let p = free_ports(4);
        let io = udp_io("peer = \"hil-peer\"\n", [p[0], p[1], p[2], p[3]], "");
        let cfg_path = config(tmp.path(), &format!("hil{i}"), 8.0, &io);
        let (o, s) = launch(tmp.path(), &cfg_path);
        spoiled_by_host(&s)?;
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "exit {:?}: {err}", o.status);
        assert_eq!(s["faults"], serde_json::json!([]), "{err}");
        // The physics, row by row against the simulation runtime.
        let cfg = railsteer::config::Config::load(&cfg_path).unwrap();
        let sim = stack::simrun::run(&cfg, plant::Variant::Active);
        let d = tmp.path().join("runs").join("launch-udp-001");
        same_physics(&cfg, &sim, &d.join("timeseries.csv"), &s, "over UDP")?;
        Ok((tmp, cfg_path, s, sim))
    });
    assert_eq!(s["io"], "udp");
    assert_eq!(s["supervisor_mode_final"], "active");
    let exits: Vec<&str> = s["node_exits"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            assert_eq!(e["clean"], true, "{e}");
            e["node"].as_str().unwrap()
        })
        .collect();
    assert_eq!(
        exits,
        [
            "sensors",
            "supervisor",
            "actuators",
            "controller",
            "hil-peer"
        ],
        "no plant node: the vehicle is behind the link"
    );
    let d = tmp.path().join("runs").join("launch-udp-001");
    let peer: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("peer/peer.json")).unwrap()).unwrap();
    assert_eq!(peer["ended"], "stopped by a signal");
    assert!(peer["ticks"].as_u64().unwrap() >= 8000, "{peer}");
    assert_eq!(peer["loop_allocations"], 0, "{peer}");
    assert!(d.join("peer/summary.json").exists());
    assert!(!d.join("nodes/plant.json").exists());
    // The UDP calls are the only system calls the loops add: nothing
    // allocated in them, and the end-to-end time counts from the box's
    // sample instant to the demand sent, for every demand. Counts are
    // against the box's ticks (both ends run at 1 kHz, and a stall of the
    // host slows both).
    let ticks = peer["ticks"].as_u64().unwrap();
    for node in ["sensors", "supervisor", "actuators", "controller"] {
        assert_eq!(s["loop_allocations_own"][node], 0, "{node}");
    }
    let e2e = s["timing"]["actuators"]["end-to-end"]["count"]
        .as_u64()
        .unwrap();
    assert!(2 * e2e >= ticks, "{e2e} end-to-end samples, {ticks} ticks");
    // Every datagram each way arrived intact and in order.
    for end in ["sensors", "actuators", "hil-peer"] {
        let c = &s["links"][end];
        let accepted = c["accepted"].as_u64().unwrap();
        assert!(2 * accepted >= ticks, "{end}: {c}, {ticks} ticks");
        for k in [
            "bad_length",
            "bad_magic",
            "bad_version",
            "bad_kind",
            "bad_crc",
            "bad_sender",
            "out_of_order",
            "lost",
        ] {
            assert_eq!(c[k], 0, "{end}: {k} in {c}");
        }
    }
    let cfg = railsteer::config::Config::load(&cfg_path).unwrap();
    // The references came back from the recording into the rows.
    let sim_summary = railsteer::summary::summarise(&cfg, &sim, "", 1.0);
    for (w, ws) in sim_summary.wheelsets.iter().enumerate() {
        let e = s["wheelsets"][w]["tracking_error_mm_rms"].as_f64().unwrap();
        let e_sim = ws.tracking_error_mm_rms.unwrap();
        assert!(
            (e - e_sim).abs() < 0.05,
            "wheelset {}: {e} vs {e_sim}",
            w + 1
        );
    }
    // The recording replays: every command bit for bit, and the
    // supervisor, from when the recorded one ran, finds what it found.
    let r = replay(&d);
    assert_eq!(r["identical"], r["commands_recorded"], "{r}");
    assert_eq!(
        r["supervisor"]["replayed_faults"],
        serde_json::json!([]),
        "{r}"
    );
    assert_eq!(
        r["supervisor"]["recorded_faults"],
        serde_json::json!([]),
        "{r}"
    );
    let prefix = prefix_of(&cfg_path);
    assert_eq!(leftovers(&prefix), Vec::<String>::new());
    assert_eq!(processes(&prefix), Vec::<String>::new());
}

/// Puts the calling thread (a test's proxy) at the priority of the box it
/// stands between: a starved proxy would be a real outage to the
/// supervisor, and the test's own.
fn at_link_priority() {
    use thread_priority::unix::{
        set_thread_priority_and_policy, thread_native_id, RealtimeThreadSchedulePolicy,
        ThreadSchedulePolicy,
    };
    use thread_priority::{ThreadPriority, ThreadPriorityValue};
    let _ = set_thread_priority_and_policy(
        thread_native_id(),
        ThreadPriority::Crossplatform(ThreadPriorityValue::try_from(70u8).unwrap()),
        ThreadSchedulePolicy::Realtime(RealtimeThreadSchedulePolicy::Fifo),
    );
}

/// `railsteer hil-peer --json --config CFG --out DIR/peer-runs`, started.
fn spawn_peer(dir: &Path, cfg: &Path) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .args(["hil-peer", "--json", "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(dir.join("peer-runs"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// What the test's proxy did to the measurement datagrams.
#[derive(Debug, Default, Clone)]
struct Mischief {
    corrupted: u64,
    duplicated: u64,
    overtaken: u64,
    dropped: Vec<u64>,
    truncated: u64,
    foreign_magic: u64,
    stranger: u64,
    /// The last datagram forwarded before the link was cut.
    last_forwarded: u64,
    cut: bool,
}

fn seq_of(b: &[u8]) -> u64 {
    u64::from_le_bytes(b[8..16].try_into().unwrap())
}

/// The car's track position in a measurement datagram.
fn position_of(b: &[u8]) -> f64 {
    f64::from_le_bytes(b[32 + 88..32 + 96].try_into().unwrap())
}

/// Forwards measurements from the peer to the sensors node. Once the car
/// has run 10 m it corrupts one, duplicates one, lets one overtake the
/// one before, drops three, truncates one, and sends one copy with a
/// foreign magic and one from a stranger's socket; after 40 m it drops
/// everything: the link is lost.
fn proxy(
    from_peer: UdpSocket,
    to_node: UdpSocket,
    node: SocketAddr,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Mischief> {
    std::thread::spawn(move || {
        at_link_priority();
        from_peer
            .set_read_timeout(Some(Duration::from_millis(50)))
            .unwrap();
        let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut m = Mischief::default();
        let mut buf = [0u8; 256];
        let mut k = 0u32; // datagrams since the mischief began
        let mut held: Option<Vec<u8>> = None;
        while !stop.load(Ordering::Relaxed) {
            let Ok(n) = from_peer.recv(&mut buf) else {
                continue;
            };
            let b = buf[..n].to_vec();
            let seq = seq_of(&b);
            let x = position_of(&b);
            if x >= 40.0 || m.cut {
                m.cut = true;
                continue;
            }
            if x < 10.0 {
                to_node.send_to(&b, node).unwrap();
                m.last_forwarded = seq;
                continue;
            }
            match k {
                0 => {
                    let mut bad = b.clone();
                    bad[40] ^= 0x10;
                    to_node.send_to(&bad, node).unwrap();
                    m.corrupted = seq;
                }
                2 => {
                    to_node.send_to(&b, node).unwrap();
                    to_node.send_to(&b, node).unwrap();
                    m.duplicated = seq;
                }
                3 => {
                    held = Some(b.clone());
                    m.overtaken = seq;
                }
                4 => {
                    to_node.send_to(&b, node).unwrap();
                    to_node.send_to(held.as_ref().unwrap(), node).unwrap();
                }
                5..=7 => m.dropped.push(seq),
                8 => {
                    to_node.send_to(&b[..50], node).unwrap();
                    m.truncated = seq;
                }
                9 => {
                    let mut foreign = b.clone();
                    foreign[0] = b'X';
                    to_node.send_to(&foreign, node).unwrap();
                    to_node.send_to(&b, node).unwrap();
                    m.foreign_magic = 1;
                }
                10 => {
                    stranger.send_to(&b, node).unwrap();
                    to_node.send_to(&b, node).unwrap();
                    m.stranger = 1;
                }
                _ => {
                    to_node.send_to(&b, node).unwrap();
                }
            }
            if k != 3 {
                m.last_forwarded = seq.max(m.last_forwarded);
            }
            k += 1;
        }
        m
    })
}

/// A proxy between the I/O box and the sensors node damages the link:
/// every bad datagram is counted for what it is and none reaches the
/// controller; then it cuts the link, and the supervisor withdraws the
/// actuation, which the box then confirms at zero force.
#[test]
fn a_damaged_link_is_counted_nothing_bad_is_applied_and_its_loss_ends_passive() {
    let _turn = serial();
    let tmp = tempfile::tempdir().unwrap();
    let p = free_ports(6);
    let (sensors, actuators, box_sensors, box_actuators, proxy_in, proxy_out) =
        (p[0], p[1], p[2], p[3], p[4], p[5]);
    // The box sends its measurements to the proxy; the sensors node
    // accepts them only from the proxy's sending socket. The age check is
    // off: a datagram a stall made too old would be one more drop than the
    // proxy's.
    let peer_cfg = config(
        tmp.path(),
        "peer",
        3.0,
        &udp_io(
            "",
            [proxy_in, actuators, box_sensors, box_actuators],
            "max-age-ms = 0.0\npeer-quiet-s = 1.0\n",
        ),
    );
    let node_cfg = config(
        tmp.path(),
        "node",
        3.0,
        &udp_io(
            "peer = \"external\"\n",
            [sensors, actuators, proxy_out, box_actuators],
            "max-age-ms = 0.0\n",
        ),
    );
    let stop = Arc::new(AtomicBool::new(false));
    let from_peer = UdpSocket::bind(addr(proxy_in)).unwrap();
    let to_node = UdpSocket::bind(addr(proxy_out)).unwrap();
    let mischief = proxy(from_peer, to_node, addr(sensors), Arc::clone(&stop));
    let peer = spawn_peer(tmp.path(), &peer_cfg);

    let (o, s) = launch(tmp.path(), &node_cfg);
    stop.store(true, Ordering::Relaxed);
    let m = mischief.join().unwrap();
    // The peer ends by itself once demands have stopped for 1 s.
    let po = peer.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    // The cut link latched a fault: every node ran to the end, exit 5.
    assert_eq!(o.status.code(), Some(5), "exit {:?}: {err}", o.status);
    assert!(
        po.status.success(),
        "{}",
        String::from_utf8_lossy(&po.stderr)
    );
    assert!(m.cut && m.dropped.len() == 3 && m.stranger == 1, "{m:?}");

    // Counted, each for what it is.
    let c = &s["links"]["sensors"];
    let n = |k: &str| c[k].as_u64().unwrap();
    assert_eq!(n("bad_crc"), 1, "{c}");
    assert_eq!(n("bad_length"), 1, "{c}");
    assert_eq!(n("bad_magic"), 1, "{c}");
    assert_eq!(n("bad_sender"), 1, "{c}");
    assert_eq!(n("out_of_order"), 2, "the duplicate and the overtaken: {c}");
    // Never arrived intact and in order: the corrupted, the overtaken,
    // the three dropped and the truncated.
    assert_eq!(n("lost"), 6, "{c}");
    assert_eq!(n("received"), n("accepted") + 6, "{c}");

    // None applied: the frames the controller and supervisor saw.
    let d = tmp.path().join("runs").join("launch-udp-001");
    let tape = stack::recording::read(&d.join("recording.mcap")).unwrap();
    let seqs: Vec<u64> = tape.frames.iter().map(|f| f.header.seq).collect();
    assert!(seqs.windows(2).all(|w| w[0] < w[1]), "in order, once each");
    for bad in [m.corrupted, m.overtaken, m.truncated]
        .iter()
        .chain(&m.dropped)
    {
        assert!(!seqs.contains(bad), "datagram {bad} reached the frames");
    }
    assert!(seqs.contains(&m.duplicated));
    assert_eq!(seqs.last(), Some(&m.last_forwarded), "{m:?}");

    // The lost link: the supervisor saw the frames go stale, after the
    // last one, and withdrew every permit.
    assert_eq!(
        s["faults"][0]["code"], "sensor-frame-stale",
        "{}",
        s["faults"]
    );
    let sup: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.join("nodes/supervisor-faults.json")).unwrap(),
    )
    .unwrap();
    let detected_ns = sup["faults"][0]["detected_ns"].as_u64().unwrap();
    let last_frame_ns = tape.frames.last().unwrap().header.stamp_ns;
    assert!(
        detected_ns > last_frame_ns,
        "detected {detected_ns} last frame {last_frame_ns}: {sup}"
    );
    assert_eq!(sup["mode_before_stop"], "latched");
    let after: Vec<_> = tape
        .permits
        .iter()
        .filter(|q| q.header.stamp_ns > detected_ns)
        .collect();
    assert!(!after.is_empty() && after.iter().all(|q| q.permit == [0; 4]));
    // And the box confirms it: from some state on, every actuator is
    // disabled and its measured force zero.
    let states: Vec<_> = tape
        .states
        .iter()
        .filter(|a| a.header.stamp_ns > detected_ns)
        .collect();
    let zero = |a: &&rt_core::msg::ActuatorState| {
        a.enabled == [0; 4] && a.force_n.iter().all(|&f| f == 0.0)
    };
    let first_zero = states.iter().position(zero).expect("the forces reach zero");
    assert!(states[first_zero..].iter().all(zero));
    let ms = (states[first_zero].header.stamp_ns - detected_ns) as f64 * 1e-6;
    eprintln!(
        "link cut after datagram {}: stale detected {:.1} ms after the last frame, \
         zero force confirmed {ms:.1} ms after detection",
        m.last_forwarded,
        (detected_ns - last_frame_ns) as f64 * 1e-6
    );

    // The recording replays to the same: the supervisor, rerun at its
    // recorded steps, latches the same fault at the same step.
    let r = replay(&d);
    let (rec, rep) = (
        &r["supervisor"]["recorded_faults"],
        &r["supervisor"]["replayed_faults"],
    );
    assert_eq!(rec.as_array().map(Vec::len), Some(1), "{r}");
    assert_eq!(rep.as_array().map(Vec::len), Some(1), "{r}");
    assert_eq!(
        (&rec[0]["code"], &rec[0]["target"]),
        (&rep[0]["code"], &rep[0]["target"])
    );
    let dt = rec[0]["at_s"].as_f64().unwrap() - rep[0]["at_s"].as_f64().unwrap();
    assert!(dt.abs() < 1e-9, "{r}");

    // The box's side: the demands it received were intact.
    let pr: serde_json::Value = serde_json::from_slice(&po.stdout).unwrap();
    assert_eq!(pr["demands"]["bad_crc"], 0);
    assert!(pr["demands"]["accepted"].as_u64().unwrap() > 1000, "{pr}");
    for cfg in [&peer_cfg, &node_cfg] {
        let prefix = prefix_of(cfg);
        assert_eq!(leftovers(&prefix), Vec::<String>::new());
        assert_eq!(processes(&prefix), Vec::<String>::new());
    }
}

/// Forwards demands from the actuators node to the box and the box's
/// feedback back; after `cut_after` demands (1 kHz) it drops the demands,
/// and the feedback still flows. Returns the demands forwarded.
fn demand_proxy(
    node_side: UdpSocket,
    box_side: UdpSocket,
    (node, boxed): (SocketAddr, SocketAddr),
    cut_after: u64,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<u64> {
    std::thread::spawn(move || {
        at_link_priority();
        node_side.set_nonblocking(true).unwrap();
        box_side.set_nonblocking(true).unwrap();
        let (mut forwarded, mut buf) = (0u64, [0u8; 256]);
        while !stop.load(Ordering::Relaxed) {
            let mut idle = true;
            if let Ok(n) = node_side.recv(&mut buf) {
                idle = false;
                if forwarded < cut_after {
                    box_side.send_to(&buf[..n], boxed).unwrap();
                    forwarded += 1;
                }
            }
            if let Ok(n) = box_side.recv(&mut buf) {
                idle = false;
                let _ = node_side.send_to(&buf[..n], node);
            }
            if idle {
                common::pause(Duration::from_micros(100));
            }
        }
        forwarded
    })
}

/// The box's own watchdog: a proxy between the actuators node and the I/O
/// box cuts the demands (the measurements still flow, so the node side
/// sees nothing wrong with its inputs); the box withdraws every actuator
/// by itself, within its permit timeout plus the passive budget of the
/// last demand it had.
#[test]
fn demands_cut_on_the_way_to_the_box_end_passive_by_the_boxs_own_watchdog() {
    let _turn = serial();
    let tmp = tempfile::tempdir().unwrap();
    let p = free_ports(6);
    let (sensors, actuators, box_sensors, box_actuators, proxy_node, proxy_box) =
        (p[0], p[1], p[2], p[3], p[4], p[5]);
    // The box takes demands from the proxy's box side and answers there;
    // the actuators node sends to the proxy's node side and takes the
    // feedback from it.
    let peer_cfg = config(
        tmp.path(),
        "wpeer",
        4.0,
        &udp_io(
            "",
            [sensors, proxy_box, box_sensors, box_actuators],
            "peer-quiet-s = 1.0\n",
        ),
    );
    let node_cfg = config(
        tmp.path(),
        "wnode",
        4.0,
        &udp_io(
            "peer = \"external\"\n",
            [sensors, actuators, box_sensors, proxy_node],
            "",
        ),
    );
    let stop = Arc::new(AtomicBool::new(false));
    let node_side = UdpSocket::bind(addr(proxy_node)).unwrap();
    let box_side = UdpSocket::bind(addr(proxy_box)).unwrap();
    // About 2 s of demands: the car is in the curve, steering.
    let proxy = demand_proxy(
        node_side,
        box_side,
        (addr(actuators), addr(box_actuators)),
        2000,
        Arc::clone(&stop),
    );
    let peer = spawn_peer(tmp.path(), &peer_cfg);
    let (o, _) = launch(tmp.path(), &node_cfg);
    // The peer ends by itself 1 s after the last demand it received.
    let po = peer.wait_with_output().unwrap();
    stop.store(true, Ordering::Relaxed);
    let forwarded = proxy.join().unwrap();
    assert_eq!(forwarded, 2000);
    assert!(
        po.status.success(),
        "{}",
        String::from_utf8_lossy(&po.stderr)
    );
    assert!(
        o.status.code().is_some(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let pr: serde_json::Value = serde_json::from_slice(&po.stdout).unwrap();
    assert_eq!(pr["demands"]["accepted"], 2000, "{pr}");
    assert_eq!(pr["ended"], "no demand for 1 s", "{pr}");
    // From the permit timeout on, every tick of the quiet second counts
    // as the watchdog's (the last demand permitted every actuator).
    let ticks = pr["watchdog_ticks"].as_u64().unwrap();
    assert!((900..=1000).contains(&ticks), "{pr}");
    // The box's rows: steering before the cut, passive from the timeout
    // plus the passive budget after it on.
    let dir = tmp.path().join("peer-runs").join("hil-peer-001");
    let rows: stack::node::report::PlantReport =
        stack::node::report::read_json(&dir.join("plant-rows.json")).unwrap();
    let cfg = railsteer::config::Config::load(&peer_cfg).unwrap();
    let end_s = rows.rows.last().unwrap().t_s;
    let cut_s = end_s - 1.0;
    let limit = 0.01 * cfg.actuators.force_limit_n;
    let steered = rows.rows.iter().filter(|r| r.t_s < cut_s - 0.1).any(|r| {
        r.active
            .unwrap()
            .wheelsets
            .iter()
            .any(|w| w.enabled && w.force_n.abs() > limit)
    });
    assert!(steered, "the box steered before the cut");
    let passive_from =
        cut_s + (cfg.actuators.permit_timeout_ms + cfg.jobs.campaign.passive_ms) * 1e-3;
    let after: Vec<_> = rows.rows.iter().filter(|r| r.t_s >= passive_from).collect();
    assert!(!after.is_empty());
    for r in after {
        for (w, a) in r.active.unwrap().wheelsets.iter().enumerate() {
            assert!(
                !a.enabled && a.force_n.abs() < limit,
                "t {} s ws{}: {a:?}",
                r.t_s,
                w + 1
            );
        }
    }
    for cfg in [&peer_cfg, &node_cfg] {
        let prefix = prefix_of(cfg);
        assert_eq!(leftovers(&prefix), Vec::<String>::new());
        assert_eq!(processes(&prefix), Vec::<String>::new());
    }
}
