//! The real process set: `railsteer launch` with its five children over
//! iceoryx2, SCHED_FIFO where the machine allows it.
//!
//! No test asserts a wall-clock bound. The waits below only give the run
//! time to reach a state; every assertion is on what the run reports (its
//! summary, its recorded rows, its exit code) or on what it left behind.
//! The tests take turns: five real-time processes each are enough for two
//! cores.

// Tests, benchmarks and examples print to a terminal or to the test
// harness, which never goes away under them: the plain macros are fine.
#![allow(clippy::disallowed_macros)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Mutex;
use std::time::Duration;

mod common;
use common::{
    every_sample_recorded, exited, iceoryx2_nodes_held, leftovers, pause, processes, replay,
    same_physics, short_curve, spoiled_by_host, tmux, tmux_session, unless_spoiled,
};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// The short scenario with a prefix of the test's own.
fn config(dir: &Path, prefix: &str, duration_s: f64) -> PathBuf {
    short_curve(dir, prefix, duration_s, "")
}

fn prefix(name: &str) -> String {
    format!("rst{}{name}_", std::process::id())
}

fn start(dir: &Path, cfg: &Path) -> Child {
    start_with(dir, cfg, &[])
}

/// `railsteer launch --json --quiet --config CFG --out DIR/runs ARGS...`,
/// started.
fn start_with(dir: &Path, cfg: &Path, args: &[&std::ffi::OsStr]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .args(["launch", "--json", "--quiet", "--config"])
        .arg(cfg)
        .arg("--out")
        .arg(dir.join("runs"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts")
}

/// The same, to its end: its output and summary.
fn launch_with(dir: &Path, cfg: &Path, args: &[&std::ffi::OsStr]) -> (Output, serde_json::Value) {
    finish(start_with(dir, cfg, args))
}

fn finish(child: Child) -> (Output, serde_json::Value) {
    let o = child.wait_with_output().unwrap();
    let s = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "no summary on stdout ({e}); stderr:\n{}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    (o, s)
}

fn run_dir(dir: &Path) -> PathBuf {
    dir.join("runs").join("launch-active-001")
}

/// Waits until every node has reported its real-time set-up (the set is
/// up) and then `extra`; returns the pid of `node`.
fn pid_once_running(dir: &Path, node: &str, extra: Duration) -> i32 {
    let nodes = run_dir(dir).join("nodes");
    for _ in 0..6000 {
        let all = ["plant", "sensors", "supervisor", "actuators", "controller"]
            .iter()
            .all(|n| nodes.join(format!("{n}.attestation.json")).exists());
        if all {
            break;
        }
        pause(Duration::from_millis(10));
    }
    pause(extra);
    let a: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(nodes.join(format!("{node}.attestation.json"))).unwrap(),
    )
    .unwrap();
    a["pid"].as_i64().unwrap() as i32
}

fn kill(pid: i32, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill {sig} {pid}");
}

fn rows(dir: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(run_dir(dir).join("timeseries.csv")).unwrap();
    text.lines()
        .map(|l| l.split(',').map(String::from).collect())
        .collect()
}

fn column(header: &[String], name: &str) -> usize {
    header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name} in {header:?}"))
}

/// Every actuator of the row is disabled and pushes nothing.
fn assert_passive(header: &[String], row: &[String]) {
    for w in 1..=4 {
        assert_eq!(
            row[column(header, &format!("ws{w}_enabled"))],
            "0",
            "{row:?}"
        );
        let f: f64 = row[column(header, &format!("ws{w}_actuator_force_kn"))]
            .parse()
            .unwrap();
        assert_eq!(f, 0.0, "{row:?}");
    }
}

/// Passive from 50 ms after `detected_s` (plant time) to the end, on
/// `wheelsets`: every actuator state the actuators published from then on
/// has no force and no permit there, and they did publish (so it is not a
/// silent node that only looks passive). Read from the recording, which
/// has every state with its stamp; the time series keeps only the newest
/// state the plant saw at each row, which after a host stall of the
/// actuators' CPU is an old one (a test run once found a row 50 ms after
/// the detection showing the actuators' last state from before it).
fn assert_passive_from(dir: &Path, detected_s: f64, wheelsets: std::ops::Range<usize>) {
    let tape = stack::recording::read(&run_dir(dir).join("recording.mcap")).unwrap();
    let from = tape
        .truth
        .iter()
        .find(|t| t.sim_time_ns as f64 * 1e-9 >= detected_s + 0.05)
        .expect("the plant ran past the detection")
        .header
        .stamp_ns;
    let after: Vec<_> = tape
        .states
        .iter()
        .filter(|a| a.header.stamp_ns >= from)
        .collect();
    // And kept publishing to the end of the run (not a count: with its
    // input silent the node steps on its deadline, less often).
    let last_truth = tape.truth.last().expect("the plant published");
    let near_end = tape
        .truth
        .iter()
        .find(|t| t.sim_time_ns + 200_000_000 >= last_truth.sim_time_ns)
        .unwrap()
        .header
        .stamp_ns;
    assert!(
        after.last().is_some_and(|a| a.header.stamp_ns >= near_end),
        "{} states after the detection, the last at {:?} ns, the run's last 0.2 s from {near_end} ns; \
         the actuators' report: {}; the summary's node exits and lost samples: {} {}",
        after.len(),
        after.last().map(|a| a.header.stamp_ns),
        std::fs::read_to_string(run_dir(dir).join("nodes").join("actuators.json"))
            .map(|t| {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap_or_default();
                format!("steps {} misses {} lost {}", v["steps"], v["deadline_misses"], v["lost_samples"])
            })
            .unwrap_or_else(|e| format!("none ({e})")),
        std::fs::read_to_string(run_dir(dir).join("summary.json"))
            .map(|t| {
                let v: serde_json::Value = serde_json::from_str(&t).unwrap_or_default();
                format!("{} {}", v["node_exits"], v["lost_samples"])
            })
            .unwrap_or_default(),
        tape.truncated.as_deref().unwrap_or("(the recording is whole)")
    );
    for a in after {
        for w in wheelsets.clone() {
            assert_eq!(a.enabled[w], 0, "ws{}: {a:?}", w + 1);
            assert_eq!(a.force_n[w], 0.0, "ws{}: {a:?}", w + 1);
        }
    }
}

#[test]
fn an_orderly_launch_matches_the_simulation_and_leaves_nothing_behind() {
    let _turn = serial();
    // The launch, and a launch on its recorded frames (below): a stall
    // of the first run's host leaves a hole in its frames that the second
    // plays again, so a spoiled second run spoils the pair.
    let (tmp, p, cfg_path, s, played, again) = unless_spoiled("an orderly launch", |i| {
        let tmp = tempfile::tempdir().unwrap();
        let p = prefix(&format!("ok{i}"));
        let cfg_path = config(tmp.path(), &p, 8.0);
        let (o, s) = finish(start(tmp.path(), &cfg_path));
        spoiled_by_host(&s)?;
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            o.status.success(),
            "exit {:?}, faults {}, deadline misses {}: {err}",
            o.status,
            s["faults"],
            s["deadline_misses"]
        );
        assert_eq!(s["faults"], serde_json::json!([]), "{err}");
        // The supervisor's command monitor recomputed every command from
        // the inputs it named, and found each the same.
        let sup: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run_dir(tmp.path()).join("nodes/supervisor-faults.json"))
                .unwrap(),
        )
        .unwrap();
        assert_eq!(sup["commands_unchecked"], 0, "{sup}");
        // The same physics as the simulation runtime, instant by instant,
        // forces included: the plant is the same code, only the timing
        // differs (a late wake-up of the plant catches up with the forces
        // it last had).
        let cfg = railsteer::config::Config::load(&cfg_path).unwrap();
        let sim_run = stack::simrun::run(&cfg, plant::Variant::Active);
        let d = run_dir(tmp.path());
        same_physics(
            &cfg,
            &sim_run,
            &d.join("timeseries.csv"),
            &s,
            "in process mode",
        )?;
        // In process mode the recording's frames are played, at their
        // original timing, into a live set: the controller and supervisor
        // get the recorded frames, in order, with their recorded sample
        // instants shifted by one offset.
        let out = tmp.path().join("replays");
        let recording = d.join("recording.mcap");
        let args = ["--duration", "3", "--replay"].map(std::ffi::OsStr::new);
        let (o, played) = launch_with(
            &out,
            &cfg_path,
            &[&args[..], &[recording.as_os_str()]].concat(),
        );
        spoiled_by_host(&played)?;
        assert!(
            o.status.success(),
            "{:?}\n{}\n{}",
            o.status.code(),
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        );
        let again = stack::recording::read(
            &out.join("runs")
                .join("launch-replay-001")
                .join("recording.mcap"),
        )
        .unwrap();
        Ok((tmp, p, cfg_path, s, played, again))
    });
    assert_eq!(s["mode"], "launch");
    assert_eq!(s["supervisor_mode_final"], "active");
    for node in ["plant", "sensors", "supervisor", "actuators", "controller"] {
        assert!(s["deadline_misses"][node].is_u64(), "{node}");
        assert!(s["lost_samples"][node].is_u64(), "{node}");
        assert!(s["timing"][node]["step"]["count"].as_u64().unwrap() > 1000);
        // The loop's own code allocates nothing; iceoryx2 0.10 allocates
        // once inside each sample loan, counted apart.
        assert_eq!(s["loop_allocations_own"][node], 0, "{node}");
        assert!(s["loop_loans"][node].as_u64().unwrap() > 1000, "{node}");
    }
    assert_eq!(s["attestation"].as_array().unwrap().len(), 5);
    assert!(s["node_exits"]
        .as_array()
        .unwrap()
        .iter()
        .all(|e| e["clean"] == true));
    assert!(s["stop"]
        .as_str()
        .unwrap()
        .contains("actuators confirmed zero force"));
    // The host report watched every node.
    assert_eq!(
        s["host"]["nodes"].as_array().unwrap().len(),
        5,
        "{}",
        s["host"]
    );
    // The run folder has what a simulation run has, and the timing.
    let d = run_dir(tmp.path());
    for f in [
        "config.toml",
        "timeseries.csv",
        "summary.json",
        "lateral_offset.png",
        "attestation.txt",
        "timing/actuators.end-to-end.hgrm",
        "timing/plant.lateness.hgrm",
        "timing/actuators.end-to-end.hlog",
        "timing/plant.lateness.hlog",
    ] {
        assert!(d.join(f).exists(), "{f}");
    }
    let cfg = railsteer::config::Config::load(&cfg_path).unwrap();
    let sim_run = stack::simrun::run(&cfg, plant::Variant::Active);
    let sim = railsteer::summary::summarise(&cfg, &sim_run, "", 1.0);
    for (w, ws) in sim.wheelsets.iter().enumerate() {
        let l = &s["wheelsets"][w];
        let close = |key: &str, sim_v: f64, tol: f64| {
            let v = l[key].as_f64().unwrap();
            assert!(
                (v - sim_v).abs() <= tol,
                "wheelset {}: {key} launch {v} sim {sim_v} (tolerance {tol})",
                w + 1
            );
        };
        close("lateral_offset_mm_mean", ws.lateral_offset_mm_mean, 0.02);
        close(
            "angle_of_attack_mrad_mean",
            ws.angle_of_attack_mrad_mean,
            0.02,
        );
        close("wear_index_outer_mean", ws.wear_index_outer_mean, 0.002);
    }
    // Every topic was recorded, and the recording replays in simulation
    // mode to exactly the recorded commands.
    let tape = stack::recording::read(&d.join("recording.mcap")).unwrap();
    assert!(tape.truncated.is_none(), "{:?}", tape.truncated);
    every_sample_recorded(&tape, cfg.run.duration_s);
    let r = replay(&d);
    assert_eq!(
        r["commands_recorded"].as_u64(),
        Some(tape.commands.len() as u64)
    );
    assert_eq!(r["identical"], r["commands_recorded"], "{r}");
    assert_eq!(r["missing_inputs"], 0, "{r}");

    // The launch on the recorded frames (above).
    assert_eq!(played["io"], "replay");
    let rp = &played["replay"];
    // It names every hole of 5 ms or more in the frames it played.
    let holes = tape
        .frames
        .windows(2)
        .take_while(|w| again.frames.iter().any(|f| f.header.seq == w[1].header.seq))
        .filter(|w| w[1].header.stamp_ns - w[0].header.stamp_ns >= 5_000_000)
        .count();
    assert_eq!(
        rp["frame_holes"].as_array().unwrap().len(),
        holes,
        "{}",
        rp["frame_holes"]
    );
    assert_eq!(
        rp["frames_recorded"].as_u64(),
        Some(tape.frames.len() as u64)
    );
    // The played frames are the recorded ones from the first on, none
    // left out, over the 3 s of the run.
    let seqs: Vec<u64> = again.frames.iter().map(|f| f.header.seq).collect();
    assert_eq!(seqs[0], tape.frames[0].header.seq);
    assert!(
        seqs.windows(2).all(|w| w[1] == w[0] + 1),
        "a frame left out"
    );
    let span_s = (again.frames.last().unwrap().header.origin_ns - again.frames[0].header.origin_ns)
        as f64
        * 1e-9;
    assert!(
        span_s >= 2.9,
        "the frames played span {span_s} s of the 3 s run"
    );
    assert_eq!(
        rp["frames_played"].as_u64(),
        Some(again.frames.len() as u64)
    );
    // Every command of the run computed from a recorded frame that a
    // recorded command was computed from is compared.
    let recorded: std::collections::HashSet<u64> =
        tape.commands.iter().map(|c| c.frame_seq).collect();
    let comparable = again
        .commands
        .iter()
        .filter(|c| recorded.contains(&c.frame_seq))
        .count();
    assert!(comparable > 0);
    assert_eq!(
        rp["commands_compared"].as_u64(),
        Some(comparable as u64),
        "{rp}"
    );
    let shift = again.frames[0].header.origin_ns as i128 - tape.frames[0].header.origin_ns as i128;
    for (new, old) in again.frames.iter().zip(&tape.frames) {
        assert_eq!(new.header.seq, old.header.seq);
        assert_eq!(new.offset_a_m, old.offset_a_m);
        assert_eq!(new.bogie_yaw_rate_radps, old.bogie_yaw_rate_radps);
        assert_eq!(
            new.header.origin_ns as i128 - old.header.origin_ns as i128,
            shift
        );
    }
    assert_eq!(leftovers(&p), Vec::<String>::new());
    assert_eq!(processes(&p), Vec::<String>::new());
}

#[test]
fn a_killed_controller_ends_passive_and_latched_with_the_cause() {
    let _turn = serial();
    let tmp = tempfile::tempdir().unwrap();
    let p = prefix("kc");
    let child = start(tmp.path(), &config(tmp.path(), &p, 6.0));
    let pid = pid_once_running(tmp.path(), "controller", Duration::from_secs(2));
    kill(pid, "-KILL");
    let (o, s) = finish(child);
    assert_eq!(o.status.code(), Some(3), "a node ended abnormally");
    assert_eq!(s["supervisor_mode_final"], "latched");
    let faults = s["faults"].as_array().unwrap();
    assert!(!faults.is_empty());
    let f = &faults[0];
    assert!(
        f["code"] == "command-stale" || f["code"] == "node-dead",
        "{f}"
    );
    assert_eq!(f["target"], "node controller");
    let exits = s["node_exits"].as_array().unwrap();
    let c = exits.iter().find(|e| e["node"] == "controller").unwrap();
    assert_eq!(c["how"], "killed by SIGKILL");
    assert_eq!(c["clean"], false);
    // Passive from the detection to the end.
    assert_passive_from(tmp.path(), f["detected_s"].as_f64().unwrap(), 0..4);
    assert_eq!(leftovers(&p), Vec::<String>::new());
}

/// A node that does not leave its loop at the stop (here: frozen by
/// SIGSTOP) is killed at `launch.stop-timeout-s`, and what it was doing is
/// written down first: each thread's state and kernel stack, and gdb's
/// backtraces. The rest of the set stops in order, passive.
#[test]
fn a_node_that_does_not_exit_is_recorded_then_killed_at_the_stop_timeout() {
    let _turn = serial();
    let tmp = tempfile::tempdir().unwrap();
    let p = prefix("st");
    let cfg = short_curve(tmp.path(), &p, 3.0, "stop-timeout-s = 1.0\n");
    let child = start(tmp.path(), &cfg);
    let pid = pid_once_running(tmp.path(), "controller", Duration::from_secs(1));
    kill(pid, "-STOP");
    let (o, s) = finish(child);
    assert_eq!(o.status.code(), Some(3), "a node ended abnormally");
    assert_eq!(s["supervisor_mode_final"], "latched");
    let exits = s["node_exits"].as_array().unwrap();
    let c = exits.iter().find(|e| e["node"] == "controller").unwrap();
    let how = c["how"].as_str().unwrap();
    assert!(
        how.starts_with("killed by SIGKILL at the stop timeout (it was state T, in ")
            && how.ends_with(": see nodes/controller.stuck.txt)"),
        "{how}"
    );
    for e in exits.iter().filter(|e| e["node"] != "controller") {
        assert_eq!(e["how"], "exit code 0", "{e}");
    }
    let text =
        std::fs::read_to_string(run_dir(tmp.path()).join("nodes/controller.stuck.txt")).unwrap();
    assert!(text.starts_with(&format!("process {pid}: ")), "{text}");
    assert!(
        text.contains(&format!("== thread {pid} `railsteer`: state T")),
        "{text}"
    );
    // gdb attached and walked the main thread down to the executor's wait.
    let bt = text.split("== user-space backtraces").nth(1).unwrap();
    assert!(bt.contains("Thread 1"), "{bt}");
    assert!(bt.contains("rt_core::exec::executor"), "{bt}");
    assert_eq!(leftovers(&p), Vec::<String>::new());
    assert_eq!(processes(&p), Vec::<String>::new());
}

#[test]
fn a_killed_supervisor_ends_passive_through_the_actuators_own_timeout() {
    let _turn = serial();
    let tmp = tempfile::tempdir().unwrap();
    let p = prefix("ks");
    let child = start(tmp.path(), &config(tmp.path(), &p, 6.0));
    let pid = pid_once_running(tmp.path(), "supervisor", Duration::from_secs(2));
    kill(pid, "-KILL");
    let (o, s) = finish(child);
    assert_eq!(o.status.code(), Some(3));
    let exits = s["node_exits"].as_array().unwrap();
    let sup = exits.iter().find(|e| e["node"] == "supervisor").unwrap();
    assert_eq!(sup["how"], "killed by SIGKILL");
    let killed_at = sup["at_s"].as_f64().unwrap();
    // The rows are in plant time, which started with the run: from shortly
    // after the kill, every actuator is disabled and pushes nothing.
    let r = rows(tmp.path());
    let t = column(&r[0], "t_s");
    let active_before = r[1..].iter().any(|row| {
        row[t].parse::<f64>().unwrap() < killed_at && row[column(&r[0], "ws1_enabled")] == "1"
    });
    assert!(active_before, "the bogie steered before the kill");
    let late: Vec<_> = r[1..]
        .iter()
        .filter(|row| row[t].parse::<f64>().unwrap() > killed_at + 0.2)
        .collect();
    assert!(!late.is_empty());
    for row in late {
        assert_passive(&r[0], row);
    }
    assert_eq!(leftovers(&p), Vec::<String>::new());
}

/// Stops `pids` with SIGSTOP, all at once, for `ms`, then continues them.
fn freeze(pids: &[i32], ms: u64) {
    use nix::sys::signal::{kill, Signal};
    use nix::unistd::Pid;
    for &p in pids {
        kill(Pid::from_raw(p), Signal::SIGSTOP).unwrap();
    }
    pause(Duration::from_millis(ms));
    for &p in pids {
        kill(Pid::from_raw(p), Signal::SIGCONT).unwrap();
    }
}

/// A stall of the whole machine, made by freezing every node at once, is
/// reported as a host stall with each node's gap; freezing one node is
/// not one, and the fault it causes is the vehicle's side's, not tied to
/// the host.
#[test]
fn every_node_frozen_at_once_is_a_host_stall_and_one_frozen_node_is_not() {
    let _turn = serial();
    let nodes = ["plant", "sensors", "supervisor", "actuators", "controller"];
    let (p, s) = unless_spoiled("freezing the nodes", |i| {
        let tmp = tempfile::tempdir().unwrap();
        let p = prefix(&format!("hs{i}"));
        let child = start(tmp.path(), &config(tmp.path(), &p, 6.0));
        pid_once_running(tmp.path(), "plant", Duration::from_secs(2));
        let pids: Vec<i32> = nodes
            .iter()
            .map(|n| pid_once_running(tmp.path(), n, Duration::ZERO))
            .collect();
        freeze(&pids, 80);
        pause(Duration::from_millis(1000));
        // Then the sensors alone, long past the frame timeout.
        freeze(&pids[1..2], 80);
        let (_, s) = finish(child);
        // An outage of the machine itself just before the sensors' fault
        // would explain it too: that run shows nothing, run it again.
        let freeze_end = s["host"]["stalls"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|st| st["all_stopped_ms"].as_f64().unwrap() >= 60.0)
            .map(|st| st["to_s"].as_f64().unwrap())
            .next()
            .unwrap_or(0.0);
        let natural = s["host"]["faults"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|c| c["detected_s"].as_f64().unwrap() > freeze_end + 0.5)
            .filter(|c| !c["stall"].is_null())
            .count();
        if natural > 0 {
            return Err(format!(
                "an outage of the host before the sensors' fault: {}",
                s["host"]
            ));
        }
        Ok((p, s))
    });
    let h = &s["host"];
    // The machine may stall by itself too; the freeze is the one stall of
    // every node for most of the 80 ms (SIGSTOP and SIGCONT reach the five
    // a few microseconds apart), each node's gap as long.
    let stalls = h["stalls"].as_array().unwrap();
    let frozen: Vec<(usize, &serde_json::Value)> = stalls
        .iter()
        .enumerate()
        .filter(|(_, st)| st["all_stopped_ms"].as_f64().unwrap() >= 60.0)
        .collect();
    assert_eq!(frozen.len(), 1, "{h}");
    let (index, st) = frozen[0];
    assert_eq!(st["scope"], "every node", "{st}");
    for n in nodes {
        assert!(st["gaps_ms"][n].as_f64().unwrap() >= 60.0, "{n}: {st}");
    }
    assert_eq!(st["outage"], true, "{st}");
    // The sensors alone: not a stall of the host (whatever else it is).
    assert!(
        stalls
            .iter()
            .all(|x| x["gaps_ms"]["sensors"].as_f64().unwrap_or(0.0) < 60.0
                || x["gaps_ms"]["plant"].as_f64().unwrap_or(0.0) >= 60.0),
        "{h}"
    );
    // The sensors' freeze latched the stale-frame fault, and no host
    // stall explains it.
    let causes = h["faults"].as_array().unwrap();
    let stale = causes
        .iter()
        .find(|c| c["code"] == "sensor-frame-stale")
        .unwrap_or_else(|| panic!("{h}"));
    assert!(stale["stall"].is_null(), "{stale}");
    assert!(
        stale["detected_s"].as_f64().unwrap() > st["to_s"].as_f64().unwrap() + 0.5,
        "{h}"
    );
    // Any fault the machine-wide freeze latched is tied to it.
    let t = |c: &serde_json::Value| c["detected_s"].as_f64().unwrap();
    for c in causes.iter().filter(|c| {
        t(c) >= st["span_s"][0].as_f64().unwrap() && t(c) < st["to_s"].as_f64().unwrap() + 0.25
    }) {
        assert!(c["stall"].as_u64().unwrap() >= index as u64, "{c}");
    }
    assert_eq!(leftovers(&p), Vec::<String>::new());
}

/// Under ordinary-priority load on every CPU, with memory and I/O
/// pressure (`--load`, stress-ng), the loop keeps its physics where the
/// host lets it run, and every fault it latches is one the host report
/// ties to a stall of the machine: none that the report cannot explain.
#[test]
fn under_load_every_latched_fault_is_tied_to_a_host_stall() {
    let _turn = serial();
    let tmp = tempfile::tempdir().unwrap();
    let p = prefix("ld");
    let cfg = config(tmp.path(), &p, 20.0);
    let (_, s) = launch_with(tmp.path(), &cfg, &["--load".as_ref()]);
    assert!(
        s["load"].as_str().unwrap().starts_with("stress-ng --cpu"),
        "{}",
        s["load"]
    );
    assert!(s["node_exits"]
        .as_array()
        .unwrap()
        .iter()
        .all(|e| e["clean"] == true));
    let h = &s["host"];
    assert_eq!(h["nodes"].as_array().unwrap().len(), 5, "{h}");
    for c in h["faults"].as_array().unwrap() {
        assert!(!c["stall"].is_null(), "a fault no host stall explains: {c}");
    }
    assert_eq!(
        h["faults"].as_array().unwrap().len(),
        s["faults"].as_array().unwrap().len()
    );
    eprintln!(
        "under load: {} stalls, worst {} ms, steal {} ms, faults {}",
        h["stalls"].as_array().unwrap().len(),
        h["worst_stall_ms"],
        h["steal_ms"],
        s["faults"]
    );
    // The load ended with the run: no stress-ng left, no files.
    assert!(!run_dir(tmp.path()).join("load").exists());
    let left = Command::new("pgrep").arg("stress-ng").output().unwrap();
    assert!(
        left.stdout.is_empty(),
        "{}",
        String::from_utf8_lossy(&left.stdout)
    );
    assert_eq!(leftovers(&p), Vec::<String>::new());
    assert_eq!(processes(&p), Vec::<String>::new());
}

/// A NaN on one laser channel: the recording keeps every NaN bit for bit
/// (it used to write `null`, which could not be read back), and `railsteer
/// replay` of that recording latches the same fault at the same step.
#[test]
fn a_nan_fault_is_recorded_bit_for_bit_and_its_replay_latches_it_at_its_step() {
    let _turn = serial();
    let onset_s = 3.0;
    let (tmp, s) = unless_spoiled("a launch with a NaN", |i| {
        let tmp = tempfile::tempdir().unwrap();
        let p = prefix(&format!("nan{i}"));
        let cfg = config(tmp.path(), &p, 5.0);
        let plan = tmp.path().join("nan.toml");
        std::fs::write(
            &plan,
            format!("[[fault]]\nkind = \"nan\"\ntarget = \"ws2-a\"\nat-s = {onset_s}\n"),
        )
        .unwrap();
        let (o, s) = launch_with(tmp.path(), &cfg, &["--faults".as_ref(), plan.as_os_str()]);
        // A fault before the NaN's onset: the host's, if an outage
        // explains it; the run then shows nothing of the NaN.
        let early = s["host"]["faults"]
            .as_array()
            .unwrap()
            .iter()
            .any(|c| c["detected_s"].as_f64().unwrap() < onset_s && !c["stall"].is_null());
        if early {
            return Err(format!(
                "a host outage latched a fault first: {}",
                s["host"]
            ));
        }
        assert_eq!(
            o.status.code(),
            Some(5),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert_eq!(leftovers(&p), Vec::<String>::new());
        Ok((tmp, s))
    });
    assert_eq!(s["faults"][0]["code"], "non-finite", "{}", s["faults"]);
    assert!(s["faults"][0]["detected_s"].as_f64().unwrap() >= onset_s);
    let d = run_dir(tmp.path());
    // The recording reads back whole, with the NaN frames as they were.
    let tape = stack::recording::read(&d.join("recording.mcap")).unwrap();
    assert!(tape.truncated.is_none(), "{:?}", tape.truncated);
    let nan_frames: Vec<_> = tape
        .frames
        .iter()
        .filter(|f| f.offset_a_m[1].is_nan())
        .collect();
    assert!(!nan_frames.is_empty(), "no NaN recorded");
    for f in &nan_frames {
        assert_eq!(f.offset_a_m[1].to_bits(), f64::NAN.to_bits(), "{f:?}");
        assert!(f.offset_b_m[1].is_finite() && f.offset_a_m[0].is_finite());
    }
    // The first NaN frame is the onset's.
    // Plant time zero on the run clock: the plant stamps each truth when
    // it steps, at its plant time or (late) after it.
    let t0 = tape
        .truth
        .iter()
        .filter(|t| t.sim_time_ns > 0)
        .map(|t| t.header.stamp_ns - t.sim_time_ns)
        .min()
        .unwrap();
    let first_s = (nan_frames[0].header.origin_ns - t0) as f64 * 1e-9;
    assert!((first_s - onset_s).abs() < 0.01, "first NaN at {first_s} s");
    // The replay's supervisor latches the same fault at the same step.
    let r = replay(&d);
    let (rec, rep) = (
        &r["supervisor"]["recorded_faults"],
        &r["supervisor"]["replayed_faults"],
    );
    assert_eq!(rec[0]["code"], "non-finite", "{r}");
    assert_eq!(
        (&rec[0]["code"], &rec[0]["target"]),
        (&rep[0]["code"], &rep[0]["target"]),
        "{r}"
    );
    let dt = rec[0]["at_s"].as_f64().unwrap() - rep[0]["at_s"].as_f64().unwrap();
    assert!(dt.abs() < 1e-9, "{r}");
    // And the controller, fed the recorded NaN frames, computed the
    // recorded commands.
    assert_eq!(r["identical"], r["commands_recorded"], "{r}");
}

/// A reader that goes away (`railsteer launch 2>&1 | head`) costs the run
/// nothing: the launch goes on to the end of its scenario, stops in order,
/// writes its run folder and exits with the run's own code. (A report line
/// that cannot be written used to panic the launcher at its first one, the
/// real-time table on stderr, and the set stopped with it, 150 ms in.)
#[test]
fn a_launch_whose_output_nobody_reads_runs_to_its_end() {
    let _turn = serial();
    unless_spoiled("a launch with its output closed", |i| {
        let tmp = tempfile::tempdir().unwrap();
        let p = prefix(&format!("cl{i}"));
        let cfg = config(tmp.path(), &p, 3.0);
        let (reader, writer) = std::io::pipe().unwrap();
        drop(reader);
        let status = Command::new(env!("CARGO_BIN_EXE_railsteer"))
            .args(["launch", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(tmp.path().join("runs"))
            .stdout(writer.try_clone().unwrap())
            .stderr(writer)
            .status()
            .unwrap();
        let summary = run_dir(tmp.path()).join("summary.json");
        let text = std::fs::read_to_string(&summary)
            .unwrap_or_else(|e| panic!("{}: {e} (exit {status})", summary.display()));
        let s: serde_json::Value = serde_json::from_str(&text).unwrap();
        spoiled_by_host(&s)?;
        assert!(status.success(), "exit {status}, faults {}", s["faults"]);
        let stop = s["stop"].as_str().unwrap();
        assert!(stop.starts_with("end of the scenario; "), "{stop}");
        assert_eq!(s["duration_s"], 3.0);
        assert_eq!(leftovers(&p), Vec::<String>::new());
        Ok(())
    });
}

#[test]
fn a_launcher_killed_with_sigkill_leaves_no_process_and_no_shared_memory() {
    let _turn = serial();
    let tmp = tempfile::tempdir().unwrap();
    let p = prefix("kl");
    let mut child = start(tmp.path(), &config(tmp.path(), &p, 30.0));
    pid_once_running(tmp.path(), "plant", Duration::from_millis(500));
    assert_eq!(processes(&p).len(), 6, "launcher and five nodes run");
    assert!(!leftovers(&p).is_empty(), "the run lives in /dev/shm");
    // Each node holds its own iceoryx2 node's files, none of the
    // launcher's (iceoryx2 opens them without close-on-exec: before, every
    // node held the launcher's and its recorder's too).
    for node in ["plant", "sensors", "supervisor", "actuators", "controller"] {
        let pid = pid_once_running(tmp.path(), node, Duration::ZERO);
        let held = iceoryx2_nodes_held(pid);
        assert_eq!(held.len(), 1, "{node} holds the files of nodes {held:?}");
    }
    child.kill().unwrap();
    child.wait().unwrap();
    // What the nodes say on their way out (they share the launcher's
    // stderr), to show with a failure; it ends when the last one exits.
    let mut stderr = child.stderr.take().unwrap();
    let said = std::thread::spawn(move || {
        let mut text = String::new();
        let _ = std::io::Read::read_to_string(&mut stderr, &mut text);
        text
    });
    // The children get the parent-death signal, stop and clean up; give
    // them time (not asserted: only the end state is).
    for _ in 0..1000 {
        if processes(&p).is_empty() && leftovers(&p).is_empty() {
            break;
        }
        pause(Duration::from_millis(10));
    }
    let left = (processes(&p), leftovers(&p));
    let said = if left.0.is_empty() {
        said.join().unwrap()
    } else {
        "(a node still runs)".into()
    };
    assert_eq!(left.0, Vec::<String>::new(), "{said}");
    assert_eq!(left.1, Vec::<String>::new(), "{said}");
    // The recording of the killed run reads up to its last complete chunk.
    let tape = stack::recording::read(&run_dir(tmp.path()).join("recording.mcap")).unwrap();
    assert!(tape.truncated.is_some());
    assert!(!tape.frames.is_empty() && !tape.commands.is_empty());
}

#[test]
fn sigterm_to_the_launcher_stops_in_order_and_exits_zero() {
    let _turn = serial();
    let tmp = tempfile::tempdir().unwrap();
    let p = prefix("st");
    let child = start(tmp.path(), &config(tmp.path(), &p, 30.0));
    pid_once_running(tmp.path(), "plant", Duration::from_secs(1));
    kill(child.id() as i32, "-TERM");
    let (o, s) = finish(child);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stop = s["stop"].as_str().unwrap();
    assert!(stop.starts_with("stop requested"), "{stop}");
    assert!(stop.contains("actuators confirmed zero force"), "{stop}");
    assert_eq!(s["faults"], serde_json::json!([]), "a stop is not a fault");
    // The last recorded row: nothing pushes, nothing is permitted.
    let r = rows(tmp.path());
    assert_passive(&r[0], r.last().unwrap());
    assert_eq!(processes(&p), Vec::<String>::new());
    assert_eq!(leftovers(&p), Vec::<String>::new());
}

#[test]
fn a_refused_rt_setup_warns_and_goes_on_and_with_require_rt_the_node_is_named() {
    let _turn = serial();
    let tmp = tempfile::tempdir().unwrap();
    let p = prefix("rt");
    let cfg = config(tmp.path(), &p, 5.0);
    // CPU 1000 does not exist: the sensors' affinity is refused. Without
    // `require-rt` the launch warns, attests the refusal and goes on.
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(&cfg, format!("{text}[launch.sensors]\ncpus = [1000]\n")).unwrap();
    // The sensors, unpinned, share the plant's CPU: a stall of the host
    // spoils the run as anywhere else.
    let (o, s) = unless_spoiled("a launch with a refused affinity", |_| {
        let _ = std::fs::remove_dir_all(tmp.path().join("runs"));
        let (o, s) = finish(start(tmp.path(), &cfg));
        spoiled_by_host(&s)?;
        Ok((o, s))
    });
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("node `sensors` runs without part of its real-time set-up"),
        "{err}"
    );
    let sensors = s["attestation"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["node"] == "sensors")
        .unwrap()
        .clone();
    assert!(
        sensors["refused"][0]
            .as_str()
            .unwrap()
            .contains("cpus [1000]"),
        "{sensors}"
    );
    assert_eq!(sensors["policy"], "fifo", "what was granted still is");
    // With `require-rt`, the node refuses to run and the launch fails.
    std::fs::remove_dir_all(tmp.path().join("runs")).unwrap();
    std::fs::write(
        &cfg,
        text.replace("[launch]\n", "[launch]\nrequire-rt = true\n")
            + "[launch.sensors]\ncpus = [1000]\n",
    )
    .unwrap();
    let o = start(tmp.path(), &cfg).wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("node `sensors` ended while coming up: exit code 4"),
        "{err}"
    );
    assert!(err.contains("require-rt"), "{err}");
    assert_eq!(processes(&p), Vec::<String>::new());
    assert_eq!(leftovers(&p), Vec::<String>::new());
}

#[test]
fn a_launch_removes_what_a_run_killed_all_at_once_left_behind() {
    let _turn = serial();
    let tmp = tempfile::tempdir().unwrap();
    // The generated form `rs<launcher pid>_<n>_`, with a pid no process has
    // (above the kernel's pid_max): the launcher a later launch must
    // recognise as gone.
    let stale = "rs99999999_1_";
    let mut child = start(tmp.path(), &config(tmp.path(), stale, 30.0));
    pid_once_running(tmp.path(), "plant", Duration::from_millis(300));
    // Everything dies at once, as at a power cut: nobody cleans up.
    let pids: Vec<i32> = ["plant", "sensors", "supervisor", "actuators", "controller"]
        .iter()
        .map(|n| pid_once_running(tmp.path(), n, Duration::ZERO))
        .collect();
    // The nodes first, in one signal call, so none lives on to get the
    // parent-death signal and clean up; then the launcher.
    let mut all = Command::new("kill");
    all.arg("-KILL");
    for pid in &pids {
        all.arg(pid.to_string());
    }
    assert!(all.status().unwrap().success());
    child.kill().unwrap();
    child.wait().unwrap();
    // Until every node has finished dying: a node whose main thread is a
    // zombie, or whose memory is freed, can still hold its files in its
    // other threads, its iceoryx2 liveness lock among them, and a launch
    // then rightly counts it alive and leaves its run alone (seen: three
    // killed nodes counted alive).
    for _ in 0..500 {
        if pids.iter().all(|&pid| exited(pid)) {
            break;
        }
        pause(Duration::from_millis(10));
    }
    let dying: Vec<_> = pids.iter().filter(|&&pid| !exited(pid)).collect();
    assert!(dying.is_empty(), "still exiting after 5 s: {dying:?}");
    assert_eq!(processes(stale), Vec::<String>::new());
    assert!(!leftovers(stale).is_empty(), "the dead run left its files");
    // The next launch, with a prefix of its own, removes them first.
    let next = tempfile::tempdir().unwrap();
    let (o, _) = finish(start(next.path(), &config(next.path(), &prefix("nx"), 1.0)));
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{said}");
    assert_eq!(leftovers(stale), Vec::<String>::new(), "{said}");
}

/// Runs the short scenario for `duration_s` with the fault plan `plan`.
fn launch_with_plan(tmp: &Path, name: &str, duration_s: f64, plan: &str) -> Child {
    let cfg = config(tmp, &prefix(name), duration_s);
    let plan_path = tmp.join("plan.toml");
    std::fs::write(&plan_path, plan).unwrap();
    start_with(tmp, &cfg, &["--faults".as_ref(), plan_path.as_os_str()])
}

/// Watches the run of `prefix` (its plant's truth and the supervisor's
/// permits) until `until` holds for the newest of each; panics if the
/// plant's time stops moving for 10 s (the run ended or hangs).
fn wait_for_plant(
    prefix: &str,
    mut until: impl FnMut(&rt_core::msg::PlantTruth, Option<&rt_core::msg::Permit>) -> bool,
) {
    use rt_core::port::Subscriber;
    let ipc = rt_core::ipc::IpcNode::new("test-watcher", prefix).unwrap();
    let mut truth = ipc
        .subscriber::<rt_core::msg::PlantTruth>(rt_core::msg::topic::TRUTH)
        .unwrap();
    let mut permits = ipc
        .subscriber::<rt_core::msg::Permit>(rt_core::msg::topic::PERMIT)
        .unwrap();
    let (mut last_truth, mut last_permit) = (None, None);
    let mut still = 0;
    loop {
        let t = truth.latest();
        if let Some(p) = permits.latest() {
            last_permit = Some(p);
        }
        match t {
            Some(t) => {
                still = 0;
                last_truth = Some(t);
            }
            None => still += 1,
        }
        if let Some(t) = &last_truth {
            if until(t, last_permit.as_ref()) {
                return;
            }
        }
        assert!(still < 2000, "the plant stopped at {last_truth:?}");
        pause(Duration::from_millis(5));
    }
}

fn first_fault(s: &serde_json::Value) -> serde_json::Value {
    s["faults"][0].clone()
}

#[test]
fn injected_faults_in_process_mode_end_passive_with_the_right_code() {
    let _turn = serial();
    let cases: [(&str, &str, &[&str], &str); 3] = [
        (
            "fs",
            "[[fault]]\nkind = \"killed\"\ntarget = \"sensors\"\nat-s = 1.5\n",
            &["sensor-frame-stale", "node-dead"],
            "sensors",
        ),
        (
            "fc",
            "[[fault]]\nkind = \"frozen\"\ntarget = \"controller\"\nat-s = 1.5\nduration-s = 0.2\n",
            &["command-stale"],
            "controller",
        ),
        (
            "fn",
            "[[fault]]\nkind = \"nan\"\ntarget = \"ws2-a\"\nat-s = 1.5\n",
            &["non-finite"],
            "",
        ),
    ];
    for (name, plan, codes, node) in cases {
        let tmp = tempfile::tempdir().unwrap();
        let (o, s) = finish(launch_with_plan(tmp.path(), name, 4.0, plan));
        let err = String::from_utf8_lossy(&o.stderr);
        let f = first_fault(&s);
        assert!(
            codes.iter().any(|c| f["code"] == *c),
            "{name}: {f} (expected one of {codes:?}); stderr:\n{err}"
        );
        let detected = f["detected_s"].as_f64().unwrap();
        assert!(detected >= 1.5, "{name}: not before the onset: {f}");
        assert_eq!(s["supervisor_mode_final"], "latched", "{name}");
        if node == "sensors" {
            assert_eq!(o.status.code(), Some(3), "{name}: a node was killed");
        } else {
            // Every node ran to the end, but a fault latched: exit 5.
            assert_eq!(o.status.code(), Some(5), "{name}: {err}");
        }
        if name == "fn" {
            assert_eq!(f["target"], "wheelset 2 channel A");
        }
        // Passive from shortly after the detection to the end, on the
        // bogie(s) the fault concerns. The recording of the NaN run cannot
        // be read back yet (serde_json writes NaN as null: issue 15, part
        // 3), so that case checks the time series, as before.
        if name == "fn" {
            let r = rows(tmp.path());
            let t = column(&r[0], "t_s");
            for row in r[1..]
                .iter()
                .filter(|row| row[t].parse::<f64>().unwrap() > detected + 0.05)
            {
                for w in 1..=2 {
                    assert_eq!(
                        row[column(&r[0], &format!("ws{w}_enabled"))],
                        "0",
                        "{name} {row:?}"
                    );
                }
            }
        } else {
            assert_passive_from(tmp.path(), detected, 0..4);
        }
        assert_eq!(leftovers(&prefix(name)), Vec::<String>::new());
    }
}

#[test]
fn after_a_latched_fault_railsteer_reset_rearms_once_the_data_is_healthy() {
    let _turn = serial();
    let tmp = tempfile::tempdir().unwrap();
    let child = launch_with_plan(
        tmp.path(),
        "rs",
        8.0,
        "[[fault]]\nkind = \"nan\"\ntarget = \"ws2-a\"\nat-s = 1.5\nduration-s = 0.5\n",
    );
    // Once the supervisor has latched and the fault has ended (plant time
    // past 2.1 s), reset: watched on the run's own topics, as any
    // subscriber would.
    pid_once_running(tmp.path(), "plant", Duration::ZERO);
    wait_for_plant(&prefix("rs"), |truth, permit| {
        truth.sim_time_ns >= 2_100_000_000
            && permit.is_some_and(|p| p.mode == rt_core::msg::Mode::Latched as u8)
    });
    let o = Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .arg("reset")
        .arg("--run")
        .arg(run_dir(tmp.path()))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(said.contains("supervisor mode after the reset:"), "{said}");
    let (o, s) = finish(child);
    // A fault latched during the run (reset or not): exit 5.
    assert_eq!(
        o.status.code(),
        Some(5),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    // One fault, the injected one, and active control again at the end.
    let faults = s["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 1, "{faults:?}");
    assert_eq!(faults[0]["code"], "non-finite", "{faults:?}");
    assert_eq!(s["supervisor_mode_final"], "active");
    // The mode went latched, then (after the reset) arming, then active.
    let r = rows(tmp.path());
    let m = column(&r[0], "supervisor_mode");
    let modes: Vec<&str> = r[1..].iter().map(|row| row[m].as_str()).collect();
    let first = |x: &str| modes.iter().position(|&v| v == x);
    let latched = first("latched").expect("latched");
    let rearming = modes[latched..]
        .iter()
        .position(|&v| v == "arming")
        .expect("re-arming")
        + latched;
    assert!(modes[rearming..].contains(&"active"), "active again");
}

/// The rows of an `.hgrm` file: (value µs, percentile, total count), and its
/// `#[Max = .., Total count = ..]` footer.
fn hgrm_rows(path: &Path) -> (Vec<(f64, f64, u64)>, f64, u64) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut rows = Vec::new();
    let (mut max, mut count) = (f64::NAN, 0);
    for line in text.lines() {
        if let Some(rest) = line.strip_prefix("#[Max     =") {
            let (m, c) = rest.split_once(", Total count    =").unwrap();
            max = m.trim().parse().unwrap();
            count = c.trim_end_matches(']').trim().parse().unwrap();
            continue;
        }
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() >= 3 {
            if let (Ok(v), Ok(q), Ok(n)) = (f[0].parse(), f[1].parse(), f[2].parse()) {
                rows.push((v, q, n));
            }
        }
    }
    (rows, max, count)
}

#[test]
fn a_bench_reports_what_its_histogram_files_hold_and_judges_the_loop() {
    let _g = serial();
    let tmp = tempfile::tempdir().unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .args(["bench", "--json", "--duration", "3", "--out"])
        .arg(tmp.path().join("runs"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let generated = format!("rs{}_", child.id());
    let o = child.wait_with_output().unwrap();
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
        panic!(
            "no summary ({e}); stderr:\n{}",
            String::from_utf8_lossy(&o.stderr)
        )
    });
    // The exit code is the verdict's (which one it is depends on the
    // machine: not asserted).
    let verdict = s["verdict"].as_str().unwrap();
    assert_eq!(o.status.code(), Some(if verdict == "PASS" { 0 } else { 3 }));
    assert!(
        s["reason"].as_str().unwrap().contains("phase margin"),
        "{s}"
    );
    // 3 s in rounds of 2 s at most: two rounds of 1.5 s, each its three
    // parts in a shuffled order, each a ratio of its own; the interval
    // holds the rounds' spread, and the overhead check judges its upper
    // bound.
    assert_eq!(s["rounds"].as_u64(), Some(2));
    let order = s["round_order"].as_array().unwrap();
    assert_eq!(order.len(), 2);
    for o in order {
        let mut parts: Vec<&str> = o.as_str().unwrap().split(", ").collect();
        parts.sort();
        assert_eq!(parts, ["chain", "floor", "stack"], "{o}");
    }
    let p99 = &s["ratio_interval_vs_raw_iceoryx2"]["p99"];
    let (low, high) = (p99["low"].as_f64().unwrap(), p99["high"].as_f64().unwrap());
    let rounds: Vec<f64> = p99["per_round"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_f64().unwrap())
        .collect();
    assert_eq!(rounds.len(), 2);
    assert!(0.0 < low && low <= high, "{p99}");
    assert_eq!(s["overhead_ratio_p99_high"].as_f64(), Some(high));
    assert_eq!(
        s["overhead_check"].as_str(),
        Some(if high <= 1.25 { "PASS" } else { "FAIL" }),
        "{s}"
    );
    if s["overhead_check"] == "FAIL" {
        assert_eq!(verdict, "FAIL");
    }
    let dir = tmp.path().join("runs").join("bench-001");

    // Every histogram: the summary's numbers are the .hgrm file's, and the
    // binary .hdr decodes to exactly the summary's percentiles.
    let hists = s["histograms"].as_object().unwrap();
    // Each iceoryx2 call is one value: the controller drains its three
    // subscribers (permit, actuator state, frame) at every step and
    // publishes one command per frame it took (its hop); the bare relay
    // drains once per wake-up and publishes once per frame too.
    let n = |name: &str| hists[name]["count"].as_u64().unwrap();
    assert_eq!(n("controller receive"), 3 * n("controller step"));
    assert_eq!(n("controller send"), n("sensors -> controller"));
    assert_eq!(n("raw relay send"), n("raw source -> relay"));
    assert!(n("raw relay receive") >= n("raw relay send"));
    for name in [
        "sensors -> controller",
        "controller -> actuators",
        "actuators -> plant",
        "end to end",
        "raw end to end",
        "plant lateness",
        "sensors lateness",
        "supervisor lateness",
        "controller step",
        "controller receive",
        "controller send",
        "raw relay receive",
        "raw relay send",
    ] {
        let h = &hists[name];
        let file = dir.join(h["file"].as_str().unwrap());
        let (rows, max, count) = hgrm_rows(&file);
        assert_eq!(count, h["count"].as_u64().unwrap(), "{name}");
        assert!(count > 1000, "{name}: {count}");
        assert!((max - h["max_us"].as_f64().unwrap()).abs() < 1e-3, "{name}");
        for (key, q) in [("p50_us", 0.5), ("p99_us", 0.99), ("p999_us", 0.999)] {
            // The file's rows step through the percentiles; the summary's
            // value lies between the rows either side of q.
            let k = rows.iter().position(|r| r.1 >= q).unwrap();
            let (lo, hi) = (rows[k.saturating_sub(1)].0, rows[k].0);
            let want = h[key].as_f64().unwrap();
            let tol = 1e-3 * want.max(1.0);
            assert!(
                lo - tol <= want && want <= hi + tol,
                "{name} {key}: summary {want} outside the file's {lo}..{hi}"
            );
        }
        let back = rt_core::exec::timing::read_hdr(&file.with_extension("hdr")).unwrap();
        let pc = rt_core::exec::timing::percentiles(&back);
        for (key, v) in [
            ("p50_us", pc.p50_us),
            ("p99_us", pc.p99_us),
            ("max_us", pc.max_us),
        ] {
            let want = h[key].as_f64().unwrap();
            assert!(
                (v - want).abs() <= 1e-9 * want,
                "{name} {key}: {v} vs {want}"
            );
        }
        assert_eq!(pc.count, count, "{name}");
        // The worst one-second interval is one of a round's interval log
        // (HdrHistogram's `.hlog`), read back with HdrHistogram's reader:
        // no interval of any round holds a larger value, and its largest
        // is the whole histogram's.
        let w = &h["worst_interval"];
        let log = dir.join(w["log"].as_str().unwrap());
        assert_eq!(log.extension().unwrap(), "hlog", "{name}: {w}");
        let intervals = rt_core::exec::timing::read_hlog(&log).unwrap();
        let iv = intervals
            .iter()
            .find(|iv| (iv.start_s - w["start_s"].as_f64().unwrap()).abs() < 1e-3)
            .unwrap_or_else(|| panic!("{name}: no interval at {w}"));
        let ipc = rt_core::exec::timing::percentiles(&iv.histogram);
        assert_eq!(ipc.count, w["count"].as_u64().unwrap(), "{name}");
        assert_eq!(ipc.max_us, w["max_us"].as_f64().unwrap(), "{name}");
        assert!(
            intervals
                .iter()
                .all(|x| x.histogram.max() <= iv.histogram.max()),
            "{name}"
        );
        assert_eq!(ipc.max_us, h["max_us"].as_f64().unwrap(), "{name}: {w}");
    }
    for key in ["p50", "p90", "p99", "p999", "p9999", "max"] {
        assert!(
            s["ratio_vs_raw_iceoryx2"][key].as_f64().unwrap() > 0.0,
            "{key}"
        );
        assert!(
            s["phase_lag_deg_at_3hz"][key].as_f64().unwrap() > 0.0,
            "{key}"
        );
        for node in ["plant", "sensors", "supervisor"] {
            assert!(s["ratio_vs_sleep_floor"][node][key].as_f64().unwrap() > 0.0);
        }
    }
    // The phase lag is the latency plus half a period, at 3 Hz.
    let p999 = hists["end to end"]["p999_us"].as_f64().unwrap();
    let lag = s["phase_lag_deg_at_3hz"]["p999"].as_f64().unwrap();
    assert!(
        (lag - 360.0 * 3.0 * (p999 + 500.0) * 1e-6).abs() < 1e-9,
        "{lag}"
    );
    // Each crossover's margin left is its margin less the phase of the
    // verdict's delay, and the verdict is whether the worst keeps the
    // margin asked and the overhead check passed.
    let margins = s["phase_margin_deg"].as_array().unwrap();
    assert!(!margins.is_empty());
    let delay_s = s["delay_us"].as_f64().unwrap() * 1e-6;
    assert!(delay_s > 0.0005, "{s}");
    let mut worst = f64::INFINITY;
    for m in margins {
        let pm = m["phase_margin_deg"].as_f64().unwrap();
        let f = m["frequency_hz"].as_f64().unwrap();
        let left = m["margin_left_deg"].as_f64().unwrap();
        assert!(
            (left - (pm - 360.0 * f * delay_s)).abs() < 1e-6,
            "{m} with {delay_s} s"
        );
        worst = worst.min(left);
    }
    let asked = s["min_phase_margin_deg"].as_f64().unwrap();
    assert_eq!(
        verdict == "PASS",
        worst >= asked && s["overhead_check"] == "PASS",
        "worst {worst}, asked {asked}: {s}"
    );
    assert!(s["bandwidth_hz"].as_f64().unwrap() > 0.0);
    // Resources, and no allocation in any loop beyond iceoryx2's loans.
    for (node, u) in s["nodes"].as_object().unwrap() {
        assert!(u["cpu_pct"].as_f64().unwrap() > 0.0, "{node}");
        assert!(u["rss_mib"].as_f64().unwrap() > 1.0, "{node}");
        assert_eq!(u["loop_allocations"], 0, "{node}");
    }
    for (name, b) in s["baseline_loops"].as_object().unwrap() {
        assert_eq!(b["loop_allocations"], b["loop_loans"], "{name}");
    }
    for png in ["latency.png", "bode.png", "bode-phase.png"] {
        assert!(
            std::fs::metadata(dir.join(png)).unwrap().len() > 10_000,
            "{png}"
        );
    }
    assert!(std::fs::read_to_string(dir.join("report.txt"))
        .unwrap()
        .contains(verdict));
    assert!(
        leftovers(&generated).is_empty(),
        "{:?}",
        leftovers(&generated)
    );
    assert!(
        processes(&generated).is_empty(),
        "{:?}",
        processes(&generated)
    );
}

/// `railsteer monitor` in a tmux pane beside a launch: it shows the run
/// live (mode, every wheelset, every node, the latency), `q` quits it, and
/// the launch, which it only read from the launcher's live socket, runs on
/// undisturbed: no node's loop allocated.
#[test]
fn the_monitor_shows_a_running_launch_in_tmux_and_q_quits_it() {
    let _turn = serial();
    let socket = format!("railsteer-test-{}", std::process::id());
    let (screen, s) = unless_spoiled("a launch watched by the monitor", |i| {
        let tmp = tempfile::tempdir().unwrap();
        let p = prefix(&format!("mon{i}"));
        let child = start(tmp.path(), &config(tmp.path(), &p, 10.0));
        let live = run_dir(tmp.path());
        for _ in 0..600 {
            if live.join("live.sock").exists() {
                break;
            }
            pause(Duration::from_millis(50));
        }
        assert!(
            live.join("live.sock").exists(),
            "no live socket in {}",
            live.display()
        );
        let cmd = format!(
            "{} monitor --run {}",
            env!("CARGO_BIN_EXE_railsteer"),
            live.display()
        );
        tmux_session(&socket, &cmd);
        // Until the supervisor has armed the bogies (or the run ended).
        let mut screen = String::new();
        for _ in 0..200 {
            pause(Duration::from_millis(50));
            let o = tmux(&socket, &["capture-pane", "-p", "-t", "mon"]);
            screen = String::from_utf8_lossy(&o.stdout).to_string();
            if screen.contains("mode active") || screen.contains("run ended") {
                break;
            }
        }
        let o = tmux(&socket, &["send-keys", "-t", "mon", "q"]);
        assert!(o.status.success());
        let mut quit = false;
        for _ in 0..100 {
            pause(Duration::from_millis(50));
            if !tmux(&socket, &["has-session", "-t", "mon"])
                .status
                .success()
            {
                quit = true;
                break;
            }
        }
        let _ = tmux(&socket, &["kill-server"]);
        assert!(quit, "q did not quit the monitor:\n{screen}");
        let (o, s) = finish(child);
        spoiled_by_host(&s)?;
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(leftovers(&p), Vec::<String>::new());
        assert!(!live.join("live.sock").exists(), "the socket is removed");
        Ok((screen, s))
    });
    eprintln!("the monitor's screen:\n{screen}");
    for text in [
        "railsteer monitor",
        "mode active",
        "fault none",
        "offset mm",
        "reference mm",
        "force kN",
        "ws1",
        "ws4",
        "plant",
        "sensors",
        "supervisor",
        "actuators",
        "controller",
        "end to end (last second",
        "q quits",
    ] {
        assert!(
            screen.contains(text),
            "no `{text}` on the screen:\n{screen}"
        );
    }
    // The monitor read the launcher's socket, not the nodes' services: no
    // node's loop allocated, none missed a step for it.
    for node in ["plant", "sensors", "supervisor", "actuators", "controller"] {
        assert_eq!(s["loop_allocations_own"][node], 0, "{node}");
    }
}

/// `launch --live`: a Foxglove WebSocket client connects during the run,
/// sees every recorded topic advertised under its recording name and
/// schema (plus the supervisor's log channel and the config as server
/// info), subscribes, and decodes the samples in order; a second client
/// that subscribes and then stops reading costs the view nothing: the
/// recorder hands on every sample, the reader keeps receiving to the end,
/// and no node's loop allocated.
#[test]
fn a_foxglove_client_watches_a_launch_live_and_a_stalled_one_slows_nothing() {
    use common::foxglove::{read_for, seqs, Client};
    let _turn = serial();
    let (got, s) = unless_spoiled("a launch served live", |i| {
        let tmp = tempfile::tempdir().unwrap();
        let p = prefix(&format!("fox{i}"));
        let child = start_with(
            tmp.path(),
            // Every sample served (1 kHz a topic, about 20 MB in the run),
            // so the stalled client's socket buffers cannot hold it all.
            &short_curve(tmp.path(), &p, 8.0, "[live]\nrate-hz = 0\n"),
            &["--live".as_ref(), "127.0.0.1:0".as_ref()],
        );
        let url_file = run_dir(tmp.path()).join("live-view.url");
        for _ in 0..600 {
            if url_file.exists() {
                break;
            }
            pause(Duration::from_millis(20));
        }
        let url = std::fs::read_to_string(&url_file).expect("the launch says where its view is");
        let topics = [
            "plant/truth",
            "sensors/frame",
            "controller/command",
            "supervisor/permit",
            "actuators/state",
            "supervisor/log",
        ];
        let mut stalled = Client::connect(&url).unwrap();
        stalled.await_channels(&topics).unwrap();
        stalled.subscribe_all().unwrap();
        let mut c = Client::connect(&url).unwrap();
        assert!(
            c.info["metadata"]["config"]
                .as_str()
                .unwrap_or_default()
                .contains("[live]"),
            "the config is in the server info: {}",
            c.info
        );
        c.await_channels(&topics).unwrap();
        for ch in c.channels.values() {
            if ch.topic == "supervisor/log" {
                assert_eq!(ch.schema_name, "foxglove.Log");
                assert_eq!(ch.encoding, "protobuf");
                continue;
            }
            assert_eq!(ch.encoding, "json", "{}", ch.topic);
            assert_eq!(ch.schema_encoding, "jsonschema", "{}", ch.topic);
            assert!(ch.schema_name.starts_with("railsteer."), "{}", ch.topic);
            let schema: serde_json::Value = serde_json::from_str(&ch.schema).unwrap();
            assert!(schema["properties"]["header"].is_object(), "{}", ch.topic);
        }
        c.subscribe_all().unwrap();
        // Read to the end of the run (the server closes then).
        let got = read_for(&mut c, Duration::from_secs(40)).unwrap();
        let (o, s) = finish(child);
        // What the stalled client can still read now that the run is over:
        // less than the reader got, as the server dropped its oldest.
        let mut stalled_got = 0usize;
        while let Ok(Some(_)) = stalled.next_message() {
            stalled_got += 1;
        }
        let reader_got: usize = got.values().map(Vec::len).sum();
        assert!(
            stalled_got < reader_got,
            "the stalled client got {stalled_got} of {reader_got}: it was not stalled"
        );
        eprintln!("stalled client: {stalled_got} of the reader's {reader_got} messages");
        spoiled_by_host(&s)?;
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(leftovers(&p), Vec::<String>::new());
        Ok((got, s))
    });
    let l = &s;
    for topic in [
        "plant/truth",
        "sensors/frame",
        "controller/command",
        "supervisor/permit",
        "actuators/state",
    ] {
        let msgs = got.get(topic).map_or(&[][..], Vec::as_slice);
        // The supervisor's permits while the set comes up carry seq 0
        // (`SupervisorNode::idle`); every other sample counts from 1.
        let all = seqs(msgs);
        let seq: Vec<u64> = all.iter().copied().skip_while(|&q| q == 0).collect();
        assert!(seq.len() > 1000, "{topic}: {} samples", seq.len());
        let back: Vec<_> = seq.windows(2).filter(|w| w[1] <= w[0]).take(5).collect();
        assert!(back.is_empty(), "{topic}: out of order at {back:?}");
        assert!(
            msgs.windows(2).all(|w| w[1].log_time >= w[0].log_time),
            "{topic}: log times go back"
        );
    }
    // The reader kept up to the run's end, beside the stalled client: its
    // last frame is from the last second of the 8 s run.
    let frames = &got["sensors/frame"];
    let last: serde_json::Value = serde_json::from_slice(&frames[frames.len() - 1].data).unwrap();
    let first: serde_json::Value = serde_json::from_slice(&frames[0].data).unwrap();
    let span_s = (last["header"]["stamp_ns"].as_f64().unwrap()
        - first["header"]["stamp_ns"].as_f64().unwrap())
        * 1e-9;
    assert!(span_s > 5.0, "the reader saw {span_s} s of frames");
    // The mode changes as log entries (passive, arming, active).
    let log = &got["supervisor/log"];
    let text: Vec<String> = log
        .iter()
        .map(|m| String::from_utf8_lossy(&m.data).to_string())
        .collect();
    assert!(text.iter().any(|t| t.contains("mode active")), "{text:?}");
    // The recorder handed the view every sample it recorded, none dropped
    // behind, and it missed none itself.
    assert_eq!(l["live"]["messages"], l["recorder"]["messages"], "{l}");
    assert_eq!(l["live"]["decimated"], 0, "{l}");
    assert_eq!(l["live"]["dropped"], 0, "{l}");
    assert_eq!(l["recorder"]["lost"], 0, "{l}");
    assert!(l["live"]["clients_max"].as_u64().unwrap() >= 2, "{l}");
    for node in ["plant", "sensors", "supervisor", "actuators", "controller"] {
        assert_eq!(l["loop_allocations_own"][node], 0, "{node}");
    }
    eprintln!(
        "with the live view and two clients (one stalled): deadline misses {}; view {}",
        l["deadline_misses"], l["live"]
    );
}
