//! The second PC, for real: two network namespaces joined by a veth pair
//! (link-local addresses that exist only inside them), a launch with its
//! bridge in one, the monitor and the resets in the other.

// Tests, benchmarks and examples print to a terminal or to the test
// harness, which never goes away under them: the plain macros are fine.
#![allow(clippy::disallowed_macros)]

#[path = "../../railsteer/tests/common/mod.rs"]
mod common;

use common::{
    leftovers, pause, processes, short_curve, spoiled_by_host, tmux, tmux_session, unless_spoiled,
};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// The vehicle PC's end of the link, and the second PC's.
const VEHICLE_IP: &str = "169.254.77.1";
const SECOND_IP: &str = "169.254.77.2";

fn sh(cmd: &str, args: &[&str]) -> Output {
    Command::new(cmd)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("{cmd} (scripts/tools.sh installs it): {e}"))
}

fn ok(cmd: &str, args: &[&str]) {
    let o = sh(cmd, args);
    assert!(
        o.status.success(),
        "{cmd} {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// Two namespaces and the veth pair between them; removed on drop.
struct Net {
    vehicle: String,
    second: String,
    link: String,
}

impl Net {
    fn create() -> Self {
        let id = std::process::id();
        let net = Self {
            vehicle: format!("rs-vehicle-{id}"),
            second: format!("rs-second-{id}"),
            link: format!("rsv{id}"),
        };
        let peer = format!("rss{id}");
        ok("ip", &["netns", "add", &net.vehicle]);
        ok("ip", &["netns", "add", &net.second]);
        ok(
            "ip",
            &[
                "link", "add", &net.link, "type", "veth", "peer", "name", &peer,
            ],
        );
        ok("ip", &["link", "set", &net.link, "netns", &net.vehicle]);
        ok("ip", &["link", "set", &peer, "netns", &net.second]);
        for (ns, dev, ip) in [
            (&net.vehicle, &net.link, VEHICLE_IP),
            (&net.second, &peer, SECOND_IP),
        ] {
            ok(
                "ip",
                &["-n", ns, "addr", "add", &format!("{ip}/30"), "dev", dev],
            );
            ok("ip", &["-n", ns, "link", "set", dev, "up"]);
            ok("ip", &["-n", ns, "link", "set", "lo", "up"]);
        }
        net
    }

    /// Takes the vehicle's end of the link down or up.
    fn link(&self, up: bool) {
        ok(
            "ip",
            &[
                "-n",
                &self.vehicle,
                "link",
                "set",
                &self.link,
                if up { "up" } else { "down" },
            ],
        );
    }
}

impl Drop for Net {
    fn drop(&mut self) {
        // Deleting a namespace deletes the veth end in it, and its peer.
        let _ = sh("ip", &["netns", "del", &self.vehicle]);
        let _ = sh("ip", &["netns", "del", &self.second]);
    }
}

fn railsteer() -> PathBuf {
    common::railsteer_bin()
}

fn screen(socket: &str) -> String {
    String::from_utf8_lossy(&tmux(socket, &["capture-pane", "-p", "-t", "mon"]).stdout).into()
}

/// Polls the monitor's screen until it shows `text` (at most `tries` x
/// 100 ms); the last screen.
fn await_screen(socket: &str, text: &str, tries: u32) -> String {
    let mut s = String::new();
    for _ in 0..tries {
        s = screen(socket);
        if s.contains(text) {
            break;
        }
        pause(Duration::from_millis(100));
    }
    s
}

/// `railsteer reset --connect` from the second PC as `user` (none: a
/// stranger without credentials).
fn reset_from_second(net: &Net, dir: &Path, user: Option<&str>) -> Output {
    let bin = railsteer();
    let endpoint = format!("tcp/{VEHICLE_IP}:7447");
    let mut args = vec![
        "netns".to_string(),
        "exec".into(),
        net.second.clone(),
        bin.display().to_string(),
        "reset".into(),
        "--connect".into(),
        endpoint,
    ];
    if let Some(u) = user {
        args.extend([
            "--user".into(),
            u.into(),
            "--password-file".into(),
            dir.join(format!("{u}.pw")).display().to_string(),
        ]);
    }
    Command::new("ip").args(&args).output().unwrap()
}

/// A launch with its bridge in the vehicle's namespace; from the second
/// PC's: the monitor (a user granted the status only) shows it live; a
/// stranger cannot connect, that user's reset gets no answer, the
/// operator's reset is answered by the supervisor; then the link is cut
/// (the monitor sees no status) and restored (the statuses come again),
/// and the bridge is killed, and the launch
/// runs to its end untouched: no fault, no node allocated in its loop,
/// nothing left behind.
#[test]
fn a_second_pc_watches_and_resets_only_as_granted_and_a_dead_bridge_leaves_the_loop_alone() {
    let net = Net::create();
    let socket = format!("railsteer-remote-test-{}", std::process::id());
    let (screens, s, outs) = unless_spoiled("a launch watched from a second PC", |i| {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        std::fs::write(dir.join("users"), "diag:diag-secret\nops:ops-secret\n").unwrap();
        std::fs::write(dir.join("diag.pw"), "diag-secret\n").unwrap();
        std::fs::write(dir.join("ops.pw"), "ops-secret\n").unwrap();
        let prefix = format!("rsr{}n{i}_", std::process::id());
        let extra = format!(
            "[bridge]\nenabled = true\nlisten = \"tcp/{VEHICLE_IP}:7447\"\nvehicle-id = \"tram-7\"\n\
             users-file = \"{}\"\n\
             [[bridge.grant]]\nuser = \"diag\"\nwatch = [\"status\"]\n\
             [[bridge.grant]]\nuser = \"ops\"\nwatch = [\"**\"]\nreset = true\n",
            dir.join("users").display()
        );
        let cfg = short_curve(dir, &prefix, 16.0, &extra);
        let child = Command::new("ip")
            .args(["netns", "exec", &net.vehicle])
            .arg(railsteer())
            .args(["launch", "--json", "--quiet", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(dir.join("runs"))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let run = dir.join("runs").join("launch-active-001");
        for _ in 0..600 {
            if run.join("bridge.json").exists() {
                break;
            }
            pause(Duration::from_millis(50));
        }
        let ready: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(run.join("bridge.json")).expect("the bridge came up"),
        )
        .unwrap();
        assert_eq!(ready["keys"], "railsteer/tram-7");
        assert_eq!(ready["access_control"], true);

        // The monitor on the second PC.
        let cmd = format!(
            "ip netns exec {} {} monitor --connect tcp/{VEHICLE_IP}:7447 --user diag \
             --password-file {}",
            net.second,
            railsteer().display(),
            dir.join("diag.pw").display()
        );
        tmux_session(&socket, &cmd);
        let live = await_screen(&socket, "mode active", 150);

        // Who may clear a fault from there.
        let stranger = reset_from_second(&net, dir, None);
        let diag = reset_from_second(&net, dir, Some("diag"));
        let ops = reset_from_second(&net, dir, Some("ops"));

        // A cut link: the monitor goes without status.
        net.link(false);
        let cut = await_screen(&socket, "no status for", 60);
        net.link(true);
        // The link back: the statuses come again.
        let mut resumed = String::new();
        for _ in 0..150 {
            resumed = screen(&socket);
            if !resumed.contains("no status for") && resumed.contains("running") {
                break;
            }
            pause(Duration::from_millis(100));
        }
        // The bridge dies; the run goes on.
        let pid = ready["pid"].as_i64().unwrap().to_string();
        ok("kill", &["-KILL", &pid]);
        let _ = tmux(&socket, &["send-keys", "-t", "mon", "q"]);
        pause(Duration::from_millis(300));
        let _ = tmux(&socket, &["kill-server"]);

        let o = child.wait_with_output().unwrap();
        let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| {
            panic!(
                "no summary ({e}); stderr:\n{}",
                String::from_utf8_lossy(&o.stderr)
            )
        });
        spoiled_by_host(&s)?;
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(leftovers(&prefix), Vec::<String>::new());
        assert_eq!(processes(&prefix), Vec::<String>::new());
        Ok(([live, cut, resumed], s, [stranger, diag, ops]))
    });
    drop(net);
    let [live, cut, resumed] = screens;
    eprintln!(
        "the monitor on the second PC:\n{live}\nwith the link cut:\n{cut}\nwith it back:\n{resumed}"
    );
    for text in [
        "railsteer monitor",
        "tcp/169.254.77.1:7447, vehicle tram-7",
        "mode active",
        "fault none",
        "ws1",
        "ws4",
        "controller",
        "end to end (last second",
    ] {
        assert!(live.contains(text), "no `{text}` on the screen:\n{live}");
    }
    assert!(cut.contains("no status for"), "the cut link:\n{cut}");
    assert!(
        !resumed.contains("no status for") && resumed.contains("running"),
        "the link back:\n{resumed}"
    );

    let text = |o: &Output| {
        format!(
            "{}{}",
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )
    };
    let [stranger, diag, ops] = &outs;
    eprintln!(
        "stranger: {}diag: {}ops: {}",
        text(stranger),
        text(diag),
        text(ops)
    );
    assert!(!stranger.status.success());
    assert!(
        text(stranger).contains("cannot connect"),
        "{}",
        text(stranger)
    );
    assert!(!diag.status.success());
    assert!(
        text(diag).contains("user `diag` is not granted reset"),
        "{}",
        text(diag)
    );
    assert!(ops.status.success(), "{}", text(ops));
    assert!(
        text(ops).contains("vehicle tram-7: supervisor mode after the reset: active"),
        "{}",
        text(ops)
    );

    // The bridge's death did not reach the loop: no fault, the set ran
    // to its end, no node's loop allocated; the summary says it died.
    let b = &s["bridge"];
    eprintln!("bridge: {b}; deadline misses {}", s["deadline_misses"]);
    assert_eq!(b["exit"], "killed by SIGKILL", "{b}");
    assert!(b["gone_at_s"].as_f64().is_some(), "{b}");
    assert!(b["samples"].as_u64().unwrap() > 0, "{b}");
    assert_eq!(
        s["faults"].as_array().map(Vec::len),
        Some(0),
        "{}",
        s["faults"]
    );
    for node in ["plant", "sensors", "supervisor", "actuators", "controller"] {
        assert_eq!(s["loop_allocations_own"][node], 0, "{node}");
    }
}
