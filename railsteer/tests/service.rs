//! The stack as a systemd service: the shipped unit, the notify protocol
//! the launcher speaks under it, and `launch --check`.
//!
//! This machine's PID 1 is not systemd, so the service itself cannot run
//! here: the unit is checked with `systemd-analyze verify` (installed by
//! `scripts/tools.sh`), and the protocol against a socket the test binds
//! as `NOTIFY_SOCKET`, as systemd would.

use std::os::unix::net::UnixDatagram;
use std::path::Path;
use std::process::Command;
use std::sync::{Arc, Mutex};
use std::time::Duration;

mod common;
use common::{leftovers, processes, short_curve, spoiled_by_host, unless_spoiled};

fn unit() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/railsteer.service"),
    )
    .unwrap()
}

#[test]
fn the_shipped_unit_verifies_with_systemd_analyze_and_asks_for_the_rt_rights() {
    let text = unit();
    for line in [
        "Type=notify",
        "NotifyAccess=main",
        "WatchdogSec=",
        "LimitRTPRIO=99",
        "LimitMEMLOCK=infinity",
        "CPUAffinity=",
        "Restart=on-failure",
        "SuccessExitStatus=5",
        "ExecStartPre=/usr/local/bin/railsteer launch --check --config /etc/railsteer/railsteer.toml",
        "KillSignal=SIGTERM",
    ] {
        assert!(text.lines().any(|l| l.starts_with(line)), "no `{line}` in the unit");
    }
    // The unit as shipped, with its binary at this build's path (the
    // verifier checks that every command is an executable).
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("railsteer.service");
    std::fs::write(
        &path,
        text.replace("/usr/local/bin/railsteer", env!("CARGO_BIN_EXE_railsteer")),
    )
    .unwrap();
    let o = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&path)
        .output()
        .expect("systemd-analyze (scripts/tools.sh installs it)");
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "{said}");
    // An unknown or misplaced key is only a warning to the verifier: none.
    assert_eq!(said.trim(), "", "the verifier has something to say");
    // And the verifier does see a broken unit.
    std::fs::write(&path, text.replace("Type=notify", "Type=notifyy")).unwrap();
    let o = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&path)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(said.contains("notifyy"), "{said}");
}

#[test]
fn under_a_notify_socket_the_launch_says_ready_once_every_node_is_up_pings_and_says_stopping() {
    let dir = tempfile::tempdir().unwrap();
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let p = format!("sdn{}_", std::process::id());
    let cfg = short_curve(dir.path(), &p, 3.0, "");
    // What arrived, each message with the nodes running when it did.
    let got: Arc<Mutex<Vec<(String, usize)>>> = Arc::default();
    let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let reader = {
        let (got, done, p) = (Arc::clone(&got), Arc::clone(&done), p.clone());
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while !done.load(std::sync::atomic::Ordering::Relaxed) {
                if let Ok(n) = sock.recv(&mut buf) {
                    let msg = String::from_utf8_lossy(&buf[..n]).to_string();
                    let running = processes(&p)
                        .iter()
                        .filter(|c| c.contains(" node "))
                        .count();
                    got.lock().unwrap().push((msg, running));
                }
            }
        })
    };
    let o = unless_spoiled("a launch under a notify socket", |_| {
        got.lock().unwrap().clear();
        let _ = std::fs::remove_dir_all(dir.path().join("runs"));
        let o = Command::new(env!("CARGO_BIN_EXE_railsteer"))
            .args(["launch", "--json", "--quiet", "--config"])
            .arg(&cfg)
            .arg("--out")
            .arg(dir.path().join("runs"))
            .env("NOTIFY_SOCKET", &sock_path)
            // The unit's watchdog: a ping at least every 100 ms.
            .env("WATCHDOG_USEC", "200000")
            .output()
            .unwrap();
        let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        spoiled_by_host(&s)?;
        Ok(o)
    });
    // The last datagrams are in the socket: let the reader take them.
    common::pause(Duration::from_millis(500));
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    reader.join().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got = got.lock().unwrap().clone();
    let at = |what: &str| got.iter().position(|(m, _)| m.lines().any(|l| l == what));
    let ready = at("READY=1").unwrap_or_else(|| panic!("no READY=1 in {got:#?}"));
    let stopping = at("STOPPING=1").unwrap_or_else(|| panic!("no STOPPING=1 in {got:#?}"));
    assert_eq!(
        got.iter().filter(|(m, _)| m.contains("READY=1")).count(),
        1,
        "{got:#?}"
    );
    // Ready only once every node was up: the five were running when it
    // came.
    assert_eq!(got[ready].1, 5, "{got:#?}");
    assert!(got[ready].0.contains("STATUS=every node up"), "{got:#?}");
    // The watchdog pinged from the run's loop, between the two.
    let pings: Vec<usize> = got
        .iter()
        .enumerate()
        .filter(|(_, (m, _))| m.lines().any(|l| l == "WATCHDOG=1"))
        .map(|(i, _)| i)
        .collect();
    assert!(pings.len() >= 2, "{got:#?}");
    assert!(pings.iter().all(|&i| ready < i && i < stopping), "{got:#?}");
    // The status line names the supervisor's mode.
    assert!(
        got.iter()
            .any(|(m, _)| m.starts_with("STATUS=") && m.contains("active")),
        "{got:#?}"
    );
    assert!(got[stopping]
        .0
        .contains("STATUS=stopping: end of the scenario"));
    assert_eq!(processes(&p), Vec::<String>::new());
    assert_eq!(leftovers(&p), Vec::<String>::new());
}

#[test]
fn launch_check_passes_on_this_machine_and_names_a_set_up_it_refuses() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .args(["launch", "--check", "--json"])
        .output()
        .unwrap();
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(o.status.code(), Some(0), "{r}");
    assert_eq!(r["ok"], true);
    let checks = r["checks"].as_array().unwrap();
    for node in ["plant", "sensors", "supervisor", "actuators", "controller"] {
        let c = checks
            .iter()
            .find(|c| c["what"] == format!("node {node}: real-time set-up"))
            .unwrap_or_else(|| panic!("{node}: {r}"));
        assert!(c["detail"].as_str().unwrap().starts_with("fifo"), "{c}");
    }
    // CPU 1000 does not exist: the sensors' set-up is refused, the check
    // says so and exits 6, and nothing ran.
    let p = format!("chk{}_", std::process::id());
    let cfg = short_curve(dir.path(), &p, 3.0, "[launch.sensors]\ncpus = [1000]\n");
    let o = Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .args(["launch", "--check", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(6), "{out}");
    let line = out
        .lines()
        .find(|l| l.contains("node sensors"))
        .unwrap_or_else(|| panic!("{out}"));
    assert!(
        line.starts_with("FAIL") && line.contains("cpus [1000]"),
        "{line}"
    );
    assert!(
        out.lines().filter(|l| l.starts_with("FAIL")).count() == 1,
        "{out}"
    );
    assert!(!dir.path().join("runs").exists());
    // A config with a typo is refused before any check, naming it.
    std::fs::write(
        dir.path().join("typo.toml"),
        "[launch]\nrequire-rtt = true\n",
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_railsteer"))
        .args(["launch", "--check", "--config"])
        .arg(dir.path().join("typo.toml"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(0));
    assert!(err.contains("require-rtt"), "{err}");
}
