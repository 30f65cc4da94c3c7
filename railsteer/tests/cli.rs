//! The binary as a user runs it: exit codes, messages, run folders.

mod common;

use std::path::Path;
use std::process::{Command, Output};

fn railsteer(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("the binary runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn json(o: &Output) -> serde_json::Value {
    assert!(o.status.success(), "failed: {}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("stdout is JSON")
}

/// The JSON a run printed that ended with a latched fault (exit code 5):
/// its summary is written all the same.
fn json_of_latched(o: &Output) -> serde_json::Value {
    assert_eq!(o.status.code(), Some(5), "{}", stderr(o));
    serde_json::from_slice(&o.stdout).expect("stdout is JSON")
}

fn only_run_dir(parent: &Path) -> std::path::PathBuf {
    let dirs: Vec<_> = std::fs::read_dir(parent)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    dirs[0].clone()
}

#[test]
fn sim_writes_a_complete_run_folder_whose_config_reproduces_it() {
    let tmp = tempfile::tempdir().unwrap();
    let o = railsteer(
        &["sim", "--vehicle", "conventional", "--out", "a", "--json"],
        tmp.path(),
    );
    let s = json(&o);
    for key in [
        "vehicle",
        "speed_kmh",
        "reference_offset_mm",
        "window_s",
        "realtime_factor",
        "digest",
    ] {
        assert!(s.get(key).is_some(), "summary lacks {key}");
    }
    assert_eq!(s["vehicle"], "conventional");
    assert_eq!(s["window_s"], serde_json::json!([15.0, 40.0]));
    let ws = s["wheelsets"].as_array().unwrap();
    assert_eq!(ws.len(), 4);
    for w in ws {
        for key in [
            "lateral_offset_mm_mean",
            "lateral_offset_mm_max",
            "angle_of_attack_mrad_mean",
            "flange_contact",
            "wear_index_outer_mean",
            "wear_index_inner_mean",
        ] {
            assert!(w.get(key).is_some(), "wheelset lacks {key}");
        }
    }
    let dir = only_run_dir(&tmp.path().join("a"));
    for f in [
        "config.toml",
        "timeseries.csv",
        "summary.json",
        "lateral_offset.png",
        "creepage_outer.png",
        "creep_force_outer.png",
        "wear_index.png",
    ] {
        let meta = std::fs::metadata(dir.join(f)).unwrap_or_else(|_| panic!("missing {f}"));
        assert!(meta.len() > 0, "{f} is empty");
    }
    // The digest is the SHA-256 of the time series, rows every 10 ms.
    let csv = std::fs::read(dir.join("timeseries.csv")).unwrap();
    assert_eq!(s["digest"], railsteer::runfolder::sha256_hex(&csv));
    assert_eq!(csv.iter().filter(|&&b| b == b'\n').count(), 1 + 5001);
    // The stored config, passed back, reproduces the run bit for bit.
    let cfg = dir.join("config.toml");
    let again = json(&railsteer(
        &[
            "sim",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            "b",
            "--json",
        ],
        tmp.path(),
    ));
    assert_eq!(again["digest"], s["digest"]);
    assert_eq!(again["vehicle"], "conventional");
}

/// `railsteer ARGS` in `cwd` with stdout and stderr on a pipe whose reader
/// has already gone (`railsteer ... 2>&1 | head` once head has quit): its
/// exit code.
fn unread(args: &[&str], cwd: &Path) -> Option<i32> {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .args(args)
        .current_dir(cwd)
        .stdout(writer.try_clone().unwrap())
        .stderr(writer)
        .status()
        .expect("the binary runs")
        .code()
}

/// Output nobody reads changes nothing: the job runs to its end, writes
/// its run folder and exits with its own code, an error's too (a report
/// line that could not be written used to panic with exit code 101).
#[test]
fn a_job_whose_output_nobody_reads_runs_to_its_end_with_its_own_exit_code() {
    let tmp = tempfile::tempdir().unwrap();
    assert_eq!(unread(&["sim", "--out", "a"], tmp.path()), Some(0));
    let dir = only_run_dir(&tmp.path().join("a"));
    for f in [
        "summary.json",
        "timeseries.csv",
        "config.toml",
        "lateral_offset.png",
    ] {
        assert!(dir.join(f).exists(), "{} lacks {f}", dir.display());
    }
    assert_eq!(unread(&["compare", "--out", "b"], tmp.path()), Some(0));
    assert!(only_run_dir(&tmp.path().join("b"))
        .join("summary.json")
        .exists());
    assert_eq!(unread(&["config", "show"], tmp.path()), Some(0));
    // An error, whose message cannot be written either.
    assert_eq!(
        unread(&["sim", "--config", "no-such.toml"], tmp.path()),
        Some(2)
    );
}

fn refused(toml: &str, expect_in_message: &[&str]) {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("bad.toml"), toml).unwrap();
    let o = railsteer(
        &["sim", "--config", "bad.toml", "--out", "runs"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let msg = stderr(&o);
    assert!(msg.contains("bad.toml"), "{msg}");
    for e in expect_in_message {
        assert!(msg.contains(e), "message lacks {e}: {msg}");
    }
    assert!(
        !tmp.path().join("runs").exists(),
        "a refused run wrote a folder"
    );
}

#[test]
fn unknown_key_is_refused_with_exit_code_2() {
    refused("[run]\nspeed-kph = 80\n", &["run", "speed-kph"]);
}

#[test]
fn wrong_type_is_refused_with_exit_code_2() {
    refused(
        "[vehicle]\nwheelset-mass-kg = \"heavy\"\n",
        &["vehicle.wheelset-mass-kg"],
    );
}

#[test]
fn out_of_range_value_is_refused_with_exit_code_2() {
    refused(
        "[vehicle.secondary]\nlateral-stiffness-n-per-m = -5\n",
        &["vehicle.secondary.lateral-stiffness-n-per-m"],
    );
    refused(
        "[contact]\npoisson-ratio = 0.7\n",
        &["contact.poisson-ratio"],
    );
}

#[test]
fn malformed_toml_and_missing_files_are_refused_with_exit_code_2() {
    refused("[run\nspeed-kmh = 80\n", &["TOML"]);
    let tmp = tempfile::tempdir().unwrap();
    let o = railsteer(&["sim", "--config", "nowhere.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("cannot read config file nowhere.toml"),
        "{}",
        stderr(&o)
    );
}

/// A negative number is a value to judge, not a flag clap does not know:
/// the message is the option's range.
#[test]
fn a_negative_number_is_refused_by_its_range_not_taken_for_a_flag() {
    let tmp = tempfile::tempdir().unwrap();
    for (args, range) in [
        (
            &["sim", "--live", "127.0.0.1:0", "--speed", "-1"][..],
            "`--speed` = -1.0 is out of range",
        ),
        (
            &["launch", "--duration", "-1"][..],
            "`--duration` = -1.0 is out of range",
        ),
        (
            &["bench", "--duration", "-3"][..],
            "`--duration` = -3 is out of range",
        ),
        (
            &["analyze", "control", "--at-s", "-5"][..],
            "`--at-s` = -5.0 is out of range",
        ),
        (
            &["analyze", "stability", "--speed-kmh", "-10"][..],
            "`--speed-kmh` = -10.0 is out of range",
        ),
        (
            &["analyze", "trim", "--step", "-0.1"][..],
            "`--step` = -0.1 is out of range",
        ),
        (
            &["faults", "campaign", "--jobs", "-2"][..],
            "invalid value '-2' for '--jobs <N>'",
        ),
    ] {
        let o = railsteer(args, tmp.path());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).contains(range), "{args:?}: {}", stderr(&o));
    }
    assert_eq!(std::fs::read_dir(tmp.path()).unwrap().count(), 0);
}

/// `monitor` and `reset` on a folder that is not a launch's say so, before
/// they try to connect.
#[test]
fn monitor_and_reset_name_a_folder_that_is_not_a_launchs() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::create_dir(tmp.path().join("sim-active-001")).unwrap();
    for cmd in ["monitor", "reset"] {
        let o = railsteer(&[cmd, "--run", "sim-active-001"], tmp.path());
        assert_eq!(o.status.code(), Some(1), "{cmd}: {}", stderr(&o));
        assert!(
            stderr(&o).contains("sim-active-001 is not a launch's run folder"),
            "{cmd}: {}",
            stderr(&o)
        );
    }
}

#[test]
fn config_show_prints_a_config_that_loads_back() {
    let tmp = tempfile::tempdir().unwrap();
    let o = railsteer(&["config", "show"], tmp.path());
    assert!(o.status.success());
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(text.contains("speed-kmh = 75.0"), "{text}");
    std::fs::write(tmp.path().join("c.toml"), &text).unwrap();
    let o = railsteer(&["config", "show", "--config", "c.toml"], tmp.path());
    assert_eq!(String::from_utf8(o.stdout).unwrap(), text);
}

#[test]
fn analyze_stability_reports_critical_speeds_for_both_bogies() {
    let tmp = tempfile::tempdir().unwrap();
    let v = json(&railsteer(&["analyze", "stability", "--json"], tmp.path()));
    let v = v.as_array().unwrap();
    assert_eq!(v.len(), 2);
    for b in v {
        let vc = b["critical_speed_kmh"].as_f64().expect("a critical speed");
        assert!(vc > 120.0, "{b}");
        assert!(!b["modes"].as_array().unwrap().is_empty());
    }
    // Lower conicity, higher critical speed.
    assert!(v[0]["critical_speed_kmh"].as_f64() > v[1]["critical_speed_kmh"].as_f64());
    let o = railsteer(&["analyze", "stability", "--speed-kmh=-3"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--speed-kmh"));
}

/// `analyze trim` from Eq. (7) on a shorter run of the paper's scenario:
/// the untrimmed law leaves wheelset 4 short of 95 %; the search ends at a
/// trim that cuts every wheel's wear by at least 95 %, admissible, and
/// writes its report and config lines; a law without a trim, or a step out
/// of range, is refused with exit code 2.
#[test]
fn analyze_trim_finds_a_trim_that_meets_the_wear_cut_on_every_wheel() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("short.toml");
    std::fs::write(
        &cfg,
        "[run]\nduration-s = 25\nwindow-s = [15, 25]\n\
         [controller.two-dof]\nreference-trim = [0, 0, 0, 0]\n",
    )
    .unwrap();
    let c = cfg.to_str().unwrap();
    let r = json(&railsteer(
        &["analyze", "trim", "--config", c, "--out", "t", "--json"],
        tmp.path(),
    ));
    let start = &r["start"];
    assert_eq!(start["trim"], serde_json::json!([0.0, 0.0, 0.0, 0.0]));
    assert!(start["worst_cut_pct"].as_f64().unwrap() < 95.0, "{start}");
    let best = &r["best"];
    assert_eq!(best["admissible"], true);
    assert!(best["worst_cut_pct"].as_f64().unwrap() >= 95.0, "{best}");
    for key in ["cut_outer_pct", "cut_inner_pct"] {
        for v in best[key].as_array().unwrap() {
            assert!(v.as_f64().unwrap() >= 95.0, "{best}");
        }
    }
    // The path starts at the start and ends at the best.
    let path = r["path"].as_array().unwrap();
    assert_eq!(&path[0], start);
    assert_eq!(path.last().unwrap(), best);
    assert!(r["runs"].as_u64().unwrap() as usize >= path.len());
    let dir = only_run_dir(&tmp.path().join("t"));
    let table = std::fs::read_to_string(dir.join("trim.txt")).unwrap();
    assert!(
        table.contains("[controller.two-dof]\nreference-trim = ["),
        "{table}"
    );
    assert!(dir.join("trim.json").exists() && dir.join("config.toml").exists());
    // The trim belongs to the two-dof law; and a step is checked.
    std::fs::write(&cfg, "[controller]\nkind = \"paper\"\n").unwrap();
    let o = railsteer(
        &["analyze", "trim", "--config", c, "--out", "t"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("controller.kind"), "{}", stderr(&o));
    let o = railsteer(
        &["analyze", "trim", "--step", "0", "--out", "t"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--step"), "{}", stderr(&o));
    // On straight track the conventional car does not wear: nothing to
    // measure a trim against.
    std::fs::write(
        &cfg,
        "[run]\nduration-s = 4\nwindow-s = [2, 4]\n\
         [[track.segment]]\nkind = \"straight\"\nlength-m = 200.0\n",
    )
    .unwrap();
    let o = railsteer(
        &["analyze", "trim", "--config", c, "--out", "t"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("does not wear"), "{}", stderr(&o));
}

/// A comparison whose active car latched a fault compares a car that ran
/// passive from then on: exit code 5, as for `sim` and `launch`, with the
/// fault in the table and the summary.
#[test]
fn compare_says_when_the_active_car_latched_a_fault() {
    let tmp = tempfile::tempdir().unwrap();
    // An offset limit of 1 mm, which the wheelsets pass on the straight
    // already (and Eq. 7 asks 5 mm in the curve): the offset check fires.
    std::fs::write(
        tmp.path().join("tight.toml"),
        "[supervisor]\noffset-limit-m = 0.001\n",
    )
    .unwrap();
    let c = json_of_latched(&railsteer(
        &["compare", "--config", "tight.toml", "--out", "c", "--json"],
        tmp.path(),
    ));
    assert_eq!(c["active"]["supervisor_mode_final"], "latched");
    assert!(!c["active"]["faults"].as_array().unwrap().is_empty());
    let o = railsteer(
        &["compare", "--config", "tight.toml", "--out", "c"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(5), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    let code = c["active"]["faults"][0]["code"].as_str().unwrap();
    assert!(table.contains(&format!("fault: {code} on ")), "{table}");
}

#[test]
fn compare_writes_both_runs_and_the_wear_reduction() {
    let tmp = tempfile::tempdir().unwrap();
    let c = json(&railsteer(&["compare", "--out", "c", "--json"], tmp.path()));
    assert_eq!(c["conventional"]["vehicle"], "conventional");
    assert_eq!(c["active"]["vehicle"], "active");
    assert_eq!(c["active"]["controller"], "two-dof");
    assert_eq!(c["active"]["supervisor_mode_final"], "active");
    assert_eq!(c["active"]["faults"], serde_json::json!([]));
    let red = c["wear_index_reduction_pct"].as_array().unwrap();
    assert_eq!(red.len(), 4);
    for r in red {
        // The figures are consistent with the two summaries.
        let w = r["wheelset"].as_u64().unwrap() as usize - 1;
        let conv = c["conventional"]["wheelsets"][w]["wear_index_outer_mean"]
            .as_f64()
            .unwrap();
        let act = c["active"]["wheelsets"][w]["wear_index_outer_mean"]
            .as_f64()
            .unwrap();
        assert!((r["outer"].as_f64().unwrap() - 100.0 * (1.0 - act / conv)).abs() < 1e-9);
        for key in [
            "actuator_force_kn_max",
            "actuator_stroke_mm_max",
            "reference_offset_mm_mean",
            "tracking_error_mm_rms",
        ] {
            assert!(c["active"]["wheelsets"][w][key].as_f64().is_some(), "{key}");
            assert!(c["conventional"]["wheelsets"][w][key].is_null(), "{key}");
        }
    }
    let dir = only_run_dir(&tmp.path().join("c"));
    for f in [
        "summary.json",
        "lateral_offset.png",
        "wear_index.png",
        "actuators.png",
        "tracking.png",
        "conventional/timeseries.csv",
        "active/timeseries.csv",
        "active/summary.json",
        "active/actuators.png",
    ] {
        assert!(dir.join(f).exists(), "missing {f}");
    }
    let header = std::fs::read_to_string(dir.join("active/timeseries.csv")).unwrap();
    let header = header.lines().next().unwrap();
    for col in [
        "supervisor_mode",
        "ws1_stroke_mm",
        "ws4_actuator_force_kn",
        "ws2_reference_mm",
    ] {
        assert!(header.contains(col), "active CSV lacks {col}");
    }
}

#[test]
fn launch_refuses_bad_input_before_starting_anything() {
    let tmp = tempfile::tempdir().unwrap();
    let o = railsteer(&["launch", "--duration", "0"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--duration"), "{}", stderr(&o));
    std::fs::write(tmp.path().join("p.toml"), "[launch]\nprefix = \"a/b\"\n").unwrap();
    let o = railsteer(&["launch", "--config", "p.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("launch.prefix"), "{}", stderr(&o));
    std::fs::write(
        tmp.path().join("r.toml"),
        "[launch.controller]\npolicy = \"fifo\"\npriority = 120\n",
    )
    .unwrap();
    let o = railsteer(&["launch", "--config", "r.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("launch.controller.priority"),
        "{}",
        stderr(&o)
    );
    std::fs::write(
        tmp.path().join("c.toml"),
        "[run]\nvehicle = \"conventional\"\n",
    )
    .unwrap();
    let o = railsteer(&["launch", "--config", "c.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("run.vehicle"), "{}", stderr(&o));
    std::fs::write(
        tmp.path().join("s.toml"),
        "[run]\nsame-tick-actuation = true\n",
    )
    .unwrap();
    let o = railsteer(&["launch", "--config", "s.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("run.same-tick-actuation"),
        "{}",
        stderr(&o)
    );
    let o = railsteer(&["launch", "--live", "localhost"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("--live"), "{}", stderr(&o));
    // An address the view cannot listen on is refused before any node runs.
    let o = railsteer(&["launch", "--live", "192.0.2.1:8765"], tmp.path());
    assert_ne!(o.status.code(), Some(0));
    assert!(
        stderr(&o).contains("live view on 192.0.2.1:8765"),
        "{}",
        stderr(&o)
    );
    assert!(
        !tmp.path().join("runs").exists(),
        "no run folder for a refused launch"
    );
}

/// `[bridge]`: what the config says wrong is refused at load (a listener
/// other computers reach needs users and grants); what the machine says
/// wrong (the users file, a grant's user, a taken port) before the launch
/// starts anything.
#[test]
fn bridge_settings_are_checked_before_anything_starts() {
    refused(
        "[bridge]\nlisten = \"tcp/0.0.0.0:7447\"\n",
        &["bridge.listen", "bridge.users-file"],
    );
    refused(
        "[bridge]\nlisten = \"udp/127.0.0.1:7447\"\n",
        &["bridge.listen", "tcp/"],
    );
    refused(
        "[bridge]\nvehicle-id = \"tram/7\"\n",
        &["bridge.vehicle-id"],
    );
    refused(
        "[[bridge.grant]]\nuser = \"ops\"\nreset = true\n",
        &["bridge.grant", "bridge.users-file"],
    );
    refused(
        "[bridge]\nusers-file = \"u\"\n[[bridge.grant]]\nuser = \"ops\"\nwatch = [\"$*\"]\n",
        &["bridge.grant[0].watch"],
    );

    let tmp = tempfile::tempdir().unwrap();
    let on = "[bridge]\nenabled = true\nusers-file = \"users\"\n[[bridge.grant]]\nuser = \"ops\"\nreset = true\n";
    std::fs::write(tmp.path().join("b.toml"), on).unwrap();
    let o = railsteer(&["launch", "--config", "b.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("bridge.users-file: cannot read"),
        "{}",
        stderr(&o)
    );
    std::fs::write(tmp.path().join("users"), "diag:secret\n").unwrap();
    let o = railsteer(&["launch", "--config", "b.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("bridge.grant[0].user `ops` is not in bridge.users-file"),
        "{}",
        stderr(&o)
    );
    std::fs::write(tmp.path().join("users"), "ops\n").unwrap();
    let o = railsteer(&["launch", "--config", "b.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("line 1: expected `user:password`"),
        "{}",
        stderr(&o)
    );
    // A taken port.
    std::fs::write(tmp.path().join("users"), "ops:secret\n").unwrap();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    std::fs::write(
        tmp.path().join("t.toml"),
        on.replace(
            "enabled = true\n",
            &format!("enabled = true\nlisten = \"tcp/127.0.0.1:{port}\"\n"),
        ),
    )
    .unwrap();
    let o = railsteer(&["launch", "--config", "t.toml"], tmp.path());
    assert_ne!(o.status.code(), Some(0));
    assert!(
        stderr(&o).contains(&format!("the bridge cannot listen on tcp/127.0.0.1:{port}")),
        "{}",
        stderr(&o)
    );
    assert!(
        !tmp.path().join("runs").exists(),
        "no run folder for a refused launch"
    );
    // Remote commands need an endpoint of Zenoh's form.
    let o = railsteer(&["reset", "--connect", "10.0.0.5:7447"], tmp.path());
    assert_ne!(o.status.code(), Some(0));
    assert!(stderr(&o).contains("tcp/HOST:PORT"), "{}", stderr(&o));
    let o = railsteer(&["reset"], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn io_settings_are_checked_before_anything_starts() {
    refused("[io]\nsensors-addr = \"localhost\"\n", &["io.sensors-addr"]);
    refused("[io]\nbackend = \"serial\"\n", &["io.backend", "udp"]);
    refused(
        "[io]\nsensors-addr = \"127.0.0.1:0\"\n",
        &["io.sensors-addr", "fixed port"],
    );
    refused(
        "[io]\nactuators-addr = \"127.0.0.1:47101\"\n",
        &["io.actuators-addr", "io.sensors-addr"],
    );
    refused(
        "[io]\nshared-clock = false\n",
        &["io.max-age-ms", "shared-clock"],
    );
    refused("[io]\nbackend = \"replay\"\n", &["io.replay"]);

    let tmp = tempfile::tempdir().unwrap();
    let o = railsteer(&["launch", "--replay", "nowhere.mcap"], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("io.replay"), "{}", stderr(&o));
    std::fs::write(tmp.path().join("junk.mcap"), b"\x89MCAP0\r\nnot really").unwrap();
    let o = railsteer(&["launch", "--replay", "junk.mcap"], tmp.path());
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("junk.mcap"), "{}", stderr(&o));
    assert!(!tmp.path().join("runs").exists());

    // Behind a UDP link the mechanism cannot be jammed from here.
    std::fs::write(tmp.path().join("hil.toml"), "[io]\nbackend = \"udp\"\n").unwrap();
    std::fs::write(
        tmp.path().join("jam.toml"),
        "[[fault]]\nkind = \"actuator-jammed\"\ntarget = \"actuator1\"\nat-s = 2.0\n",
    )
    .unwrap();
    let o = railsteer(
        &["launch", "--config", "hil.toml", "--faults", "jam.toml"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("fault[0].kind"), "{}", stderr(&o));
    assert!(!tmp.path().join("runs").exists());

    // The box's port taken: the peer names the key and the address.
    let taken = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let port = taken.local_addr().unwrap().port();
    std::fs::write(
        tmp.path().join("peer.toml"),
        format!("[io]\nbox-sensors-addr = \"127.0.0.1:{port}\"\n"),
    )
    .unwrap();
    let o = railsteer(
        &["hil-peer", "--config", "peer.toml", "--out", "runs"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let msg = stderr(&o);
    assert!(
        msg.contains("io.box-sensors-addr") && msg.contains(&port.to_string()),
        "{msg}"
    );
}

#[test]
fn sim_applies_a_fault_plan_and_refuses_a_bad_one() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("plan.toml"),
        "[[fault]]\nkind = \"nan\"\ntarget = \"ws3-b\"\nat-s = 20.0\n",
    )
    .unwrap();
    // A latched fault is exit code 5, as in a launch.
    let s = json_of_latched(&railsteer(
        &["sim", "--faults", "plan.toml", "--out", "r", "--json"],
        tmp.path(),
    ));
    let f = &s["faults"][0];
    assert_eq!(f["code"], "non-finite");
    assert_eq!(f["target"], "wheelset 3 channel B");
    assert_eq!(f["detected_s"], 20.0);
    assert_eq!(s["supervisor_mode_final"], "latched");
    std::fs::write(
        tmp.path().join("bad.toml"),
        "[[fault]]\nkind = \"nan\"\ntarget = \"ws9-b\"\nat-s = 20.0\n",
    )
    .unwrap();
    let o = railsteer(&["sim", "--faults", "bad.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("fault[0].target"), "{}", stderr(&o));
    let o = railsteer(&["sim", "--faults", "missing.toml"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("cannot read fault plan missing.toml"),
        "{}",
        stderr(&o)
    );
}

/// A campaign whose onsets miss the track their labels name (the default
/// times at another speed) is refused before any case runs, naming the
/// onset and the times that would fit.
#[test]
fn a_campaign_whose_onsets_miss_their_track_is_refused_with_exit_code_2() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(tmp.path().join("slow.toml"), "[run]\nspeed-kmh = 40.0\n").unwrap();
    let o = railsteer(
        &["faults", "campaign", "--config", "slow.toml", "--out", "r"],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("slow.toml")
            && e.contains("campaign.onsets-s[1]")
            && e.contains("5.40 to 13.05 s"),
        "{e}"
    );
    assert!(!tmp.path().join("r").exists());
}

/// `--speed-kmh` runs the campaign at another speed with the onsets at the
/// same track positions, and with the substeps the integrator needs there
/// (said on stderr); the slice's config says so. Out of range, it is
/// refused naming the option.
#[test]
fn the_campaign_at_another_speed_keeps_its_onsets_on_the_same_track() {
    let tmp = tempfile::tempdir().unwrap();
    let o = railsteer(
        &[
            "faults",
            "campaign",
            "--speed-kmh",
            "20",
            "--shard",
            "1/117",
            "--out",
            "r",
        ],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o)
            .contains("at 20 km/h the integrator needs `run.substeps` = 2 (the config has 1)"),
        "{}",
        stderr(&o)
    );
    let dir = only_run_dir(&tmp.path().join("r"));
    let partial: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("partial.json")).unwrap()).unwrap();
    let cfg = railsteer::config::Config::parse(
        partial["config_toml"].as_str().unwrap(),
        Path::new("partial.json"),
    )
    .unwrap();
    assert_eq!((cfg.run.speed_kmh, cfg.run.substeps), (20.0, 2));
    // 31.25, 93.75 and 416.7 m, as at 75 km/h.
    let at_75 = railsteer::campaign::CampaignConfig::default().onsets_s;
    for (t, t75) in cfg.jobs.campaign.onsets_s.iter().zip(at_75) {
        assert!((t * 20.0 - t75 * 75.0).abs() < 1e-9, "{t} s");
    }
    let o = railsteer(&["faults", "campaign", "--speed-kmh", "0"], tmp.path());
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("`--speed-kmh` = 0"), "{}", stderr(&o));
}

#[test]
fn the_campaign_fails_with_exit_code_3_when_a_budget_is_missed() {
    let tmp = tempfile::tempdir().unwrap();
    // A detection budget no check can meet for loss of data (the frame
    // timeout is 10 ms).
    std::fs::write(
        tmp.path().join("tight.toml"),
        "[campaign]\ndetect-loss-ms = 5.0\n",
    )
    .unwrap();
    let o = railsteer(
        &[
            "faults",
            "campaign",
            "--config",
            "tight.toml",
            "--out",
            "c",
            "--json",
        ],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(r["failed"].as_u64().unwrap() > 0);
    let dir = only_run_dir(&tmp.path().join("c"));
    assert!(dir.join("campaign.json").exists() && dir.join("campaign.txt").exists());
}

/// `analyze envelope` on a small grid: straight track and one curve at one
/// speed, friction and conicity (the design point). Every point carries
/// the keys the issue names; the default law passes there (exit 0); the
/// feed-forward law (a P gain that holds half the offset, an integral of
/// seconds) fails the 3 Hz bandwidth, so the exit code is 3; the folder
/// holds the table, the JSON and the figure. The paper law, with the gyro
/// reference, is unstable at every point.
#[test]
fn analyze_envelope_judges_every_point_and_exits_3_when_one_fails() {
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("grid.toml"),
        "[envelope]\nspeeds-kmh = [75.0]\nradii-m = [300.0]\nfriction = [0.3]\nconicities = [0.2]\n",
    )
    .unwrap();
    let run = |extra: &[&str]| {
        let mut args = vec!["analyze", "envelope", "--config", "grid.toml", "--json"];
        args.extend_from_slice(extra);
        railsteer(&args, tmp.path())
    };
    let o = run(&["--out", "d"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["pass"], true);
    for p in r["points"].as_array().unwrap() {
        assert!(p["bandwidth_hz"].as_f64().unwrap() >= 3.0, "{p}");
        assert!(p["peak_db"].as_f64().unwrap() <= 3.0, "{p}");
        assert!(p["phase_margin_deg"].as_f64().unwrap() >= 45.0, "{p}");
    }
    let o = run(&["--out", "a", "--controller", "feedforward"]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["pass"], false);
    let points = r["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    assert!(points[0]["radius_m"].is_null());
    assert_eq!(points[1]["radius_m"], 300.0);
    for p in points {
        for key in [
            "speed_kmh",
            "mu",
            "conicity",
            "authority",
            "stable",
            "gain_margin_db",
            "phase_margin_deg",
            "delay_margin_ms",
            "bandwidth_hz",
            "peak_db",
        ] {
            assert!(p.get(key).is_some(), "point lacks {key}: {p}");
        }
        assert_eq!(p["stable"], true, "{p}");
        assert_eq!(p["authority"], true, "{p}");
        assert!(p["bandwidth_hz"].as_f64().unwrap() < 0.1, "{p}");
        assert_eq!(p["pass"], false);
    }
    let dir = only_run_dir(&tmp.path().join("a"));
    for f in ["envelope.txt", "envelope.json", "envelope.png"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    // The paper law with the gyro reference (the path its derivative on
    // the error destabilises).
    std::fs::write(
        tmp.path().join("gyro.toml"),
        "[controller]\ncurvature-source = \"gyro\"\n[envelope]\nspeeds-kmh = [75.0]\n\
         radii-m = [300.0]\nfriction = [0.3]\nconicities = [0.2]\n",
    )
    .unwrap();
    let o = railsteer(
        &[
            "analyze",
            "envelope",
            "--config",
            "gyro.toml",
            "--json",
            "--out",
            "b",
            "--controller",
            "paper",
        ],
        tmp.path(),
    );
    assert_eq!(o.status.code(), Some(3));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(r["points"]
        .as_array()
        .unwrap()
        .iter()
        .all(|p| p["stable"] == false));
}

/// `sim --live --wait --speed X`: the simulation waits for its first
/// Foxglove client, then plays every sample to it, in order, no faster
/// than X times real time; the run folder says what the view served.
#[test]
fn sim_plays_to_a_foxglove_client_at_the_asked_speed() {
    use std::io::BufRead;
    let tmp = tempfile::tempdir().unwrap();
    std::fs::write(
        tmp.path().join("c.toml"),
        "[run]\nvehicle = \"active\"\nduration-s = 2.0\nwindow-s = [1.0, 2.0]\n",
    )
    .unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .args([
            "sim",
            "--config",
            "c.toml",
            "--live",
            "127.0.0.1:0",
            "--wait",
        ])
        .args(["--speed", "4", "--out", "runs", "--json"])
        .current_dir(tmp.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let mut err = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut url = None;
    let mut line = String::new();
    while url.is_none() && err.read_line(&mut line).unwrap() > 0 {
        url = line
            .split_whitespace()
            .find(|w| w.starts_with("ws://"))
            .map(str::to_string);
        line.clear();
    }
    let url = url.expect("sim --live says where its view is");
    let mut c = common::foxglove::Client::connect(&url).unwrap();
    c.await_channels(&["sensors/frame", "supervisor/log"])
        .unwrap();
    c.subscribe_all().unwrap();
    let got = common::foxglove::read_for(&mut c, std::time::Duration::from_secs(30)).unwrap();
    let o = child.wait_with_output().unwrap();
    let s = json(&o);
    // Served at `live.rate-hz` (250 by default): every fourth frame of the
    // 1 kHz loop, in order (the first ones may go before the subscription).
    let seq = common::foxglove::seqs(&got["sensors/frame"]);
    assert!(seq.windows(2).all(|w| w[1] == w[0] + 4), "every 4th frame");
    assert!(seq.len() > 400 && seq.len() <= 500, "{} frames", seq.len());
    // Paced: it cannot have run faster than asked (a slow machine only
    // makes it slower).
    let factor = s["realtime_factor"].as_f64().unwrap();
    assert!(factor <= 4.0 * 1.02, "played at {factor}x real time");
    let dir = only_run_dir(&tmp.path().join("runs"));
    let live: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("live.json")).unwrap()).unwrap();
    // Every tick's truth, frame, command, permit and actuator state was
    // handed to the view, a quarter of them served.
    assert_eq!(live["messages"], 5 * 500, "{live}");
    assert_eq!(live["decimated"], 5 * 1500, "{live}");
    assert_eq!(live["dropped"], 0, "{live}");
}

/// How a batch system numbers the slices it starts.
#[derive(Clone, Copy)]
enum Batch {
    /// A Slurm job array `--array=1-N`.
    Slurm,
    /// A Kubernetes Indexed Job: indices from 0.
    Kubernetes,
}

fn deploy(script: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../deploy")
        .join(script)
}

/// Runs every slice of `job` (`deploy/run-shard.sh`'s `RAILSTEER_JOB`) as
/// its own process, all at once, numbered as `batch` numbers them, into
/// `cwd/sliced`; then `deploy/merge.sh`. Returns the merge's exit code.
fn run_sharded(
    cwd: &Path,
    job: &str,
    config: Option<&str>,
    slices: usize,
    batch: Batch,
) -> Option<i32> {
    let children: Vec<_> = (1..=slices)
        .map(|i| {
            let mut c = Command::new("bash");
            c.arg(deploy("run-shard.sh"))
                .env("RAILSTEER", env!("CARGO_BIN_EXE_railsteer"))
                .env("RAILSTEER_JOB", job)
                .env("RAILSTEER_JOBS", "1")
                .env("RUNS", "sliced")
                .current_dir(cwd)
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped());
            if let Some(f) = config {
                c.env("RAILSTEER_CONFIG", f);
            }
            match batch {
                Batch::Slurm => c
                    .env("SLURM_ARRAY_TASK_ID", i.to_string())
                    .env("SLURM_ARRAY_TASK_MIN", "1")
                    .env("SLURM_ARRAY_TASK_MAX", slices.to_string()),
                Batch::Kubernetes => c
                    .env("JOB_COMPLETION_INDEX", (i - 1).to_string())
                    .env("SHARDS", slices.to_string()),
            };
            c.spawn().expect("bash runs")
        })
        .collect();
    for c in children {
        let o = c.wait_with_output().unwrap();
        assert!(o.status.success(), "a slice failed: {}", stderr(&o));
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("partial result: "), "{text}");
    }
    let parts = std::fs::read_dir(cwd.join("sliced/parts")).unwrap().count();
    assert_eq!(parts, slices);
    Command::new("bash")
        .arg(deploy("merge.sh"))
        .env("RAILSTEER", env!("CARGO_BIN_EXE_railsteer"))
        .env("RUNS", "sliced")
        .current_dir(cwd)
        .output()
        .unwrap()
        .status
        .code()
}

/// The run folder the merge wrote under `cwd/sliced` (beside `parts`).
fn merged_dir(cwd: &Path) -> std::path::PathBuf {
    let dirs: Vec<_> = std::fs::read_dir(cwd.join("sliced"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| !p.ends_with("parts"))
        .collect();
    assert_eq!(dirs.len(), 1, "{dirs:?}");
    dirs[0].clone()
}

fn same_files(a: &Path, b: &Path, names: &[&str]) {
    for n in names {
        let (x, y) = (
            std::fs::read(a.join(n)).unwrap(),
            std::fs::read(b.join(n)).unwrap(),
        );
        assert!(
            x == y,
            "{n} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

/// A campaign split into three slices, each run as its own process at the
/// same time through the deploy scripts as a Slurm array numbers them,
/// merges into the report of the unsharded run (on both cores) bit for
/// bit, with its exit code; so does an envelope numbered as a Kubernetes
/// Indexed Job numbers its pods. A merge with a slice missing names it and
/// fails; the Kubernetes Job runs as many slices as it tells them there are.
#[test]
fn sharded_runs_merge_into_the_unsharded_report_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let cwd = tmp.path();
    let whole = railsteer(&["faults", "campaign", "--out", "whole"], cwd);
    let code = whole.status.code();
    // The campaign fails three cases no reaction can pass (exit code 3):
    // the merge must say the same.
    assert_eq!(code, Some(3), "{}", stderr(&whole));
    assert_eq!(run_sharded(cwd, "campaign", None, 3, Batch::Slurm), code);
    let whole = only_run_dir(&cwd.join("whole"));
    same_files(
        &whole,
        &merged_dir(cwd),
        &["campaign.json", "campaign.txt", "config.toml"],
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(whole.join("campaign.json")).unwrap()).unwrap();
    assert_eq!(report["cases"].as_array().unwrap().len(), 117);

    // Missing a slice.
    let one = std::fs::read_dir(cwd.join("sliced/parts"))
        .unwrap()
        .next()
        .unwrap();
    let o = railsteer(
        &[
            "merge",
            "--out",
            "m2",
            &one.unwrap().path().display().to_string(),
        ],
        cwd,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("slices missing"), "{}", stderr(&o));

    // An envelope of four points in three slices.
    let env = tempfile::tempdir().unwrap();
    let cwd = env.path();
    std::fs::write(
        cwd.join("small.toml"),
        "[envelope]\nspeeds-kmh = [40.0, 75.0]\nradii-m = [300.0]\nfriction = [0.3]\nconicities = [0.2]\n",
    )
    .unwrap();
    let whole = railsteer(
        &[
            "analyze",
            "envelope",
            "--config",
            "small.toml",
            "--out",
            "whole",
        ],
        cwd,
    );
    assert!(
        whole.status.code().is_some_and(|c| c == 0 || c == 3),
        "{}",
        stderr(&whole)
    );
    let code = run_sharded(cwd, "envelope", Some("small.toml"), 3, Batch::Kubernetes);
    assert_eq!(code, whole.status.code());
    let whole = only_run_dir(&cwd.join("whole"));
    same_files(
        &whole,
        &merged_dir(cwd),
        &["envelope.json", "envelope.txt", "envelope.png"],
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(whole.join("envelope.json")).unwrap()).unwrap();
    assert_eq!(report["points"].as_array().unwrap().len(), 4);

    // The Indexed Job tells its pods how many slices there are.
    let job = std::fs::read_to_string(deploy("kubernetes/slices-job.yaml")).unwrap();
    let lines: Vec<&str> = job.lines().map(str::trim).collect();
    let completions = lines
        .iter()
        .find_map(|l| l.strip_prefix("completions:"))
        .map(str::trim);
    let shards = lines
        .iter()
        .position(|l| *l == "- name: SHARDS")
        .and_then(|k| lines[k + 1].strip_prefix("value:"))
        .map(|v| v.trim().trim_matches('"'));
    assert!(completions.is_some(), "completions in the manifest");
    assert_eq!(completions, shards);
}
