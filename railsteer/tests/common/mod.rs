//! What the process-mode test suites share: waiting, and looking for what
//! a run left behind.

// Printed into the test harness's capture, which never goes away.
#![allow(clippy::disallowed_macros)]
#![allow(dead_code)]

pub mod foxglove;

use std::path::{Path, PathBuf};
use std::time::Duration;

/// Gives the run wall time to reach a state; nothing is asserted on it.
#[allow(clippy::disallowed_methods)]
pub fn pause(d: Duration) {
    std::thread::sleep(d);
}

/// What of `prefix` exists in shared memory and iceoryx2's folders.
pub fn leftovers(prefix: &str) -> Vec<String> {
    let mut found = Vec::new();
    for root in ["/dev/shm", "/tmp/iceoryx2"] {
        let mut stack = vec![PathBuf::from(root)];
        while let Some(d) = stack.pop() {
            let Ok(rd) = std::fs::read_dir(&d) else {
                continue;
            };
            for e in rd.flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p.clone());
                }
                if e.file_name().to_string_lossy().contains(prefix) {
                    found.push(p.display().to_string());
                }
            }
        }
    }
    found
}

/// Whether process `pid` has finished exiting: gone, or a zombie with no
/// thread left. A killed process's command line reads empty as soon as
/// the kernel has freed its memory, and its main thread can be a zombie
/// while its other threads still hold its files and their locks (an
/// iceoryx2 node's liveness lock among them).
pub fn exited(pid: i32) -> bool {
    rt_core::exec::domain::process_state(pid as u32).is_none_or(|p| p.finished())
}

/// The iceoryx2 nodes whose files process `pid` holds open (their
/// folders under /tmp/iceoryx2/nodes).
pub fn iceoryx2_nodes_held(pid: i32) -> std::collections::BTreeSet<String> {
    let mut held = std::collections::BTreeSet::new();
    for e in std::fs::read_dir(format!("/proc/{pid}/fd"))
        .into_iter()
        .flatten()
        .flatten()
    {
        if let Ok(target) = std::fs::read_link(e.path()) {
            let t = target.to_string_lossy();
            if let Some(rest) = t.strip_prefix("/tmp/iceoryx2/nodes/") {
                if let Some((node, _)) = rest.split_once('/') {
                    held.insert(node.to_string());
                }
            }
        }
    }
    held
}

/// Processes whose command line mentions `prefix`.
pub fn processes(prefix: &str) -> Vec<String> {
    let mut found = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(cmd) = std::fs::read(e.path().join("cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        if cmd.contains(prefix) && cmd.contains("railsteer") {
            found.push(format!("{}: {cmd}", e.file_name().to_string_lossy()));
        }
    }
    found
}

/// The short scenario (`config/short-curve.toml`), `duration_s` long with
/// the second half as its analysis window, under the iceoryx2 prefix
/// `prefix`, with `extra` TOML appended; written to `dir/<prefix>.toml`.
pub fn short_curve(dir: &Path, prefix: &str, duration_s: f64, extra: &str) -> PathBuf {
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/short-curve.toml"),
    )
    .unwrap();
    let text = base.replace(
        "duration-s = 12.0\nwindow-s = [6.0, 12.0]",
        &format!(
            "duration-s = {duration_s}\nwindow-s = [{}, {duration_s}]",
            duration_s / 2.0
        ),
    ) + &format!("\n[launch]\nprefix = \"{prefix}\"\n{extra}");
    let path = dir.join(format!("{prefix}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

/// `tmux -L SOCKET ARGS...`: the test's own tmux server.
pub fn tmux(socket: &str, args: &[&str]) -> std::process::Output {
    std::process::Command::new("tmux")
        .args(["-L", socket])
        .args(args)
        .output()
        .expect("tmux (scripts/tools.sh installs it)")
}

/// Starts `cmd` in a detached 130 x 40 session `mon` of the tmux server
/// `socket`.
pub fn tmux_session(socket: &str, cmd: &str) {
    let o = tmux(
        socket,
        &[
            "new-session",
            "-d",
            "-s",
            "mon",
            "-x",
            "130",
            "-y",
            "40",
            cmd,
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// The `railsteer` binary: this package's, or (for another package's tests
/// that share this module) the one beside that package's binaries, which
/// `cargo test --workspace` builds.
pub fn railsteer_bin() -> PathBuf {
    if let Some(bin) = option_env!("CARGO_BIN_EXE_railsteer") {
        return PathBuf::from(bin);
    }
    let bin = std::env::current_exe()
        .ok()
        .and_then(|e| Some(e.parent()?.parent()?.join("railsteer")))
        .unwrap_or_default();
    assert!(
        bin.is_file(),
        "{} is not built: run the tests with scripts/test (cargo test --workspace)",
        bin.display()
    );
    bin
}

/// `railsteer replay --json RUN`, which must succeed: its report.
pub fn replay(run: &Path) -> serde_json::Value {
    let o = std::process::Command::new(railsteer_bin())
        .args(["replay", "--json"])
        .arg(run)
        .output()
        .unwrap();
    let r: serde_json::Value = serde_json::from_slice(&o.stdout)
        .unwrap_or_else(|e| panic!("no report ({e}): {}", String::from_utf8_lossy(&o.stderr)));
    assert!(o.status.success(), "{r}");
    r
}

fn csv(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    (header, rows)
}

/// Runs `attempt` (numbered from 0) until one is not spoiled by the host,
/// at most three times, and returns its result. An attempt is spoiled
/// (`Err`, with the evidence) when a stall of the machine, which the run's
/// host report shows, and not the stack, explains what it saw: the same
/// rule as the process-mode campaign's. Three spoiled attempts fail the
/// test with their evidence: the host could not run the test.
pub fn unless_spoiled<T>(what: &str, mut attempt: impl FnMut(u32) -> Result<T, String>) -> T {
    let mut spoiled = Vec::new();
    for i in 0..3 {
        match attempt(i) {
            Ok(v) => {
                if !spoiled.is_empty() {
                    eprintln!("{what}: rerun after spoiled attempts: {spoiled:#?}");
                }
                return v;
            }
            Err(why) => spoiled.push(why),
        }
    }
    panic!("{what}: every attempt was spoiled by a host stall: {spoiled:#?}");
}

/// `Err` (spoiled) when the run latched faults and its host report ties
/// every one of them to a host stall (this run's, or in a launch on a
/// recording's frames the recorded run's, whose hole in the frames the
/// replay plays again); `Ok` when it latched none, or one that no stall
/// explains (the test's own assertions then fail on it).
pub fn spoiled_by_host(summary: &serde_json::Value) -> Result<(), String> {
    let causes = summary["host"]["faults"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    let explained = |c: &serde_json::Value| !c["stall"].is_null() || !c["played_hole"].is_null();
    if !causes.is_empty() && causes.iter().all(explained) {
        return Err(format!(
            "faults tied to host stalls: {}",
            causes
                .iter()
                .map(|c| format!("{} at {} s {}", c["code"], c["detected_s"], c["verdict"]))
                .collect::<Vec<_>>()
                .join("; ")
        ));
    }
    Ok(())
}

/// The plant-time stretches a host stall disturbs: from the first node's
/// stop to [`railsteer::host::TIE_WINDOW_S`] after the last one's restart.
pub fn stall_shadows(summary: &serde_json::Value) -> Vec<[f64; 2]> {
    summary["host"]["stalls"]
        .as_array()
        .map(|v| {
            v.iter()
                .map(|s| {
                    [
                        s["span_s"][0].as_f64().unwrap(),
                        s["span_s"][1].as_f64().unwrap() + railsteer::host::TIE_WINDOW_S,
                    ]
                })
                .collect()
        })
        .unwrap_or_default()
}

/// A process-mode run's rows (`run_csv`) have the simulation's physics
/// (`sim`, the same config in the simulation runtime), instant by instant.
///
/// Tolerance: over the whole run, arming transient included, every
/// wheelset's lateral offset within 1 mm of the simulation's at every
/// recorded instant; in the analysis window (the steady curve) at least
/// 95 % of the instants with every offset within 0.05 mm and every
/// actuator force within 0.5 kN. On this machine: about 0.25 mm over the
/// run (the supervisor arms a few milliseconds differently from run to
/// run) and 0.007 mm and 0.08 kN in the window.
///
/// Except around a stall of the host (`summary`'s host report): the plant
/// catches up with the forces it last had, and behind a UDP link a stall
/// of more than 15 ms is a real outage (measurements too old are dropped,
/// the box's watchdog ramps the forces down). In the 50 s paper scenario
/// over UDP one such stall moved the offsets by 0.5 mm and the forces by
/// 7 kN for about 100 ms. The instants a stall shadows
/// ([`stall_shadows`]) are counted apart and not compared; a run whose
/// window they cover by more than half is spoiled (`Err`), and the caller
/// runs it again.
pub fn same_physics(
    cfg: &railsteer::config::Config,
    sim: &stack::simrun::SimOutcome,
    run_csv: &Path,
    summary: &serde_json::Value,
    how: &str,
) -> Result<(), String> {
    let shadows = stall_shadows(summary);
    let shadowed = |t: f64| shadows.iter().any(|s| s[0] <= t && t <= s[1]);
    let sim_path = run_csv.with_file_name("simulated.csv");
    std::fs::write(&sim_path, stack::record::to_csv(&sim.rows)).unwrap();
    let (h, rows) = csv(run_csv);
    let (h_sim, sim_rows) = csv(&sim_path);
    assert_eq!(h, h_sim);
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let at = |t: f64| {
        sim_rows
            .iter()
            .find(|r| (r[0] - t).abs() < 1e-6)
            .unwrap_or_else(|| panic!("no simulated row at {t} s"))
    };
    let (mut compared, mut in_window, mut close) = (0, 0, 0);
    let (mut in_shadow, mut window_shadowed) = (0usize, 0usize);
    let mut worst = (0.0f64, 0.0f64);
    for r in rows.iter().filter(|r| r[0] <= cfg.run.duration_s) {
        let s_row = at(r[0]);
        let window = r[0] >= cfg.run.window_s[0];
        if shadowed(r[0]) {
            in_shadow += 1;
            window_shadowed += usize::from(window);
            continue;
        }
        let mut all_close = true;
        for w in 1..=4 {
            let y = col(&format!("ws{w}_lateral_mm"));
            let f = col(&format!("ws{w}_actuator_force_kn"));
            let (dy, df) = ((r[y] - s_row[y]).abs(), (r[f] - s_row[f]).abs());
            assert!(
                dy <= 1.0,
                "t {} s wheelset {w}: offset {} mm {how}, {} mm simulated",
                r[0],
                r[y],
                s_row[y]
            );
            all_close &= dy <= 0.05 && df <= 0.5;
            if window {
                worst = (worst.0.max(dy), worst.1.max(df));
            }
        }
        if window {
            in_window += 1;
            close += usize::from(all_close);
        }
        compared += 1;
    }
    let window_rows =
        (cfg.run.duration_s - cfg.run.window_s[0]) * 1e3 / cfg.run.record_interval_ms as f64;
    assert!(
        (in_window + window_shadowed) as f64 >= window_rows
            && (compared + in_shadow) as f64
                >= cfg.run.duration_s * 1e3 / cfg.run.record_interval_ms as f64,
        "{compared} rows compared and {in_shadow} shadowed, {in_window} in the window"
    );
    if window_shadowed > in_window {
        return Err(format!(
            "{window_shadowed} of {} instants of the window follow a host stall {how}: {:?}",
            window_shadowed + in_window,
            summary["host"]["stalls"]
        ));
    }
    assert!(
        close as f64 >= 0.95 * in_window as f64,
        "{close} of {in_window} instants in the window within 0.05 mm and 0.5 kN {how} \
         (worst {:.3} mm, {:.3} kN)",
        worst.0,
        worst.1
    );
    eprintln!(
        "{how}: {close} of {in_window} instants in the window within tolerance; \
         worst {:.4} mm, {:.3} kN; {in_shadow} instants after host stalls not compared",
        worst.0, worst.1
    );
    Ok(())
}

/// The recording has every sample each node published, from the start of
/// the run to its end (`duration_s` of plant time): no sequence number is
/// missing on any topic, and each topic's samples span the run. Counted
/// against the plant's clock, not against how many steps the machine
/// managed to run.
pub fn every_sample_recorded(tape: &stack::recording::Tape, duration_s: f64) {
    let stamp_at = |t_s: f64| {
        tape.truth
            .iter()
            .find(|t| t.sim_time_ns as f64 * 1e-9 >= t_s)
            .unwrap_or_else(|| panic!("the plant's truth does not reach {t_s} s"))
            .header
            .stamp_ns
    };
    let (start, end) = (stamp_at(0.05), stamp_at(duration_s));
    fn headers<T>(
        samples: &[T],
        header: fn(&T) -> rt_core::msg::Header,
    ) -> Vec<rt_core::msg::Header> {
        samples.iter().map(header).collect()
    }
    for (topic, h) in [
        ("truth", headers(&tape.truth, |m| m.header)),
        ("frames", headers(&tape.frames, |m| m.header)),
        ("commands", headers(&tape.commands, |m| m.header)),
        ("permits", headers(&tape.permits, |m| m.header)),
        ("states", headers(&tape.states, |m| m.header)),
    ] {
        // Number 0 marks what a node sends while the set holds (the
        // supervisor's passive permits), before its numbering starts.
        let seqs: Vec<u64> = h.iter().map(|x| x.seq).filter(|&q| q != 0).collect();
        assert!(!seqs.is_empty(), "{topic}: nothing recorded");
        for w in seqs.windows(2) {
            assert_eq!(
                w[1],
                w[0] + 1,
                "{topic}: a sample is missing after {}",
                w[0]
            );
        }
        let (first, last) = (h[0].stamp_ns, h[h.len() - 1].stamp_ns);
        assert!(
            first <= start && last >= end,
            "{topic}: recorded from {first} to {last} ns, the run from {start} to {end} ns"
        );
    }
}
