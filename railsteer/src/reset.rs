//! Clearing the latched faults of a running launch. The launcher serves a
//! control socket in the run folder (`control.sock`): a client writes
//! `reset`, the launcher counts the request in the control topic it already
//! publishes to every node (`LaunchControl::reset_count`, which the
//! supervisor reads), and answers, a tenth of a second later, with the mode
//! the supervisor then reports. No client joins the nodes' iceoryx2
//! services, so a reset never makes a node's port connect (and allocate)
//! mid-run. `railsteer reset --run` asks on the vehicle PC; the bridge
//! (`railsteer-remote`) asks for a remote user granted reset.

use anyhow::{bail, Context};
use serde::{Deserialize, Serialize};
use std::io::{BufRead as _, Read as _, Write as _};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};

/// The socket's name in the run folder.
pub const SOCKET: &str = "control.sock";

/// How long after the request the answer goes out: the supervisor has seen
/// the request within a few of its periods.
const ANSWER_AFTER_NS: u64 = 100_000_000;

/// A client that sends no whole request within this is dropped.
const IDLE_NS: u64 = 5_000_000_000;

/// The answer to a request, one JSON line.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum Answer {
    /// The supervisor's mode after the reset.
    Mode(String),
    /// Why the request was not taken.
    Error(String),
}

struct Client {
    stream: UnixStream,
    buf: Vec<u8>,
    since_ns: u64,
    /// When its reset's answer is due.
    answer_at: Option<u64>,
}

/// The launcher's end.
pub struct ControlServer {
    path: PathBuf,
    listener: UnixListener,
    clients: Vec<Client>,
}

impl ControlServer {
    /// Listens on `dir/control.sock`.
    pub fn bind(dir: &Path) -> std::io::Result<Self> {
        let (path, listener) = crate::live::listen(dir, SOCKET)?;
        Ok(Self {
            path,
            listener,
            clients: Vec::new(),
        })
    }

    /// Takes new clients and their requests at `now_ns`, answers the due
    /// ones with `mode` (the supervisor's, now); returns how many resets
    /// were asked for since the last call.
    pub fn serve(&mut self, now_ns: u64, mode: &str) -> u64 {
        while let Ok((stream, _)) = self.listener.accept() {
            if stream.set_nonblocking(true).is_ok() {
                self.clients.push(Client {
                    stream,
                    buf: Vec::new(),
                    since_ns: now_ns,
                    answer_at: None,
                });
            }
        }
        let mut resets = 0;
        self.clients.retain_mut(|c| {
            if let Some(at) = c.answer_at {
                if now_ns < at {
                    return true;
                }
                let _ = send(&mut c.stream, &Answer::Mode(mode.to_string()));
                return false;
            }
            let mut chunk = [0u8; 256];
            match c.stream.read(&mut chunk) {
                Ok(0) => return false,
                Ok(n) => c.buf.extend_from_slice(&chunk[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {}
                Err(_) => return false,
            }
            let Some(end) = c.buf.iter().position(|b| *b == b'\n') else {
                // A request is one short line.
                return c.buf.len() < 256 && now_ns.saturating_sub(c.since_ns) < IDLE_NS;
            };
            let line = String::from_utf8_lossy(&c.buf[..end]).trim().to_string();
            if line == "reset" {
                resets += 1;
                c.answer_at = Some(now_ns + ANSWER_AFTER_NS);
                true
            } else {
                let _ = send(
                    &mut c.stream,
                    &Answer::Error(format!("unknown request `{line}` (expected `reset`)")),
                );
                false
            }
        });
        resets
    }
}

impl Drop for ControlServer {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

fn send(stream: &mut UnixStream, a: &Answer) -> std::io::Result<()> {
    let mut line = serde_json::to_vec(a).map_err(std::io::Error::other)?;
    line.push(b'\n');
    stream.set_nonblocking(false)?;
    stream.write_all(&line)
}

/// Asks the launch running in `run` (its run folder) to clear its latched
/// faults, and returns the supervisor's mode after the reset.
pub fn request(run: &Path) -> anyhow::Result<String> {
    let path = run.join(SOCKET);
    if !run.join(crate::runfolder::LAUNCH_PREFIX_FILE).is_file() {
        bail!("{} is not a launch's run folder", run.display());
    }
    let mut stream = UnixStream::connect(&path).with_context(|| {
        format!(
            "the launch in {} is not running (nothing answers on {})",
            run.display(),
            path.display()
        )
    })?;
    stream.set_read_timeout(Some(std::time::Duration::from_secs(5)))?;
    stream
        .write_all(b"reset\n")
        .context("sending the reset request")?;
    let mut line = String::new();
    std::io::BufReader::new(stream)
        .read_line(&mut line)
        .context("waiting for the launcher's answer")?;
    if line.is_empty() {
        bail!("the launch ended before the supervisor answered the reset");
    }
    match serde_json::from_str::<Answer>(&line)
        .with_context(|| format!("the launcher's answer `{}`", line.trim()))?
    {
        Answer::Mode(m) => Ok(m),
        Answer::Error(e) => bail!("the launcher refused the reset: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reset_is_counted_once_and_answered_when_due_and_junk_is_refused() {
        use rt_core::exec::clock::{monotonic_ns, sleep_until};
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join(crate::runfolder::LAUNCH_PREFIX_FILE), "x").unwrap();
        let mut server = ControlServer::bind(dir.path()).unwrap();
        let path = dir.path().to_path_buf();
        let client = std::thread::spawn(move || request(&path));
        let sock = dir.path().join(SOCKET);
        let junk = std::thread::spawn(move || {
            let mut s = UnixStream::connect(sock).unwrap();
            s.write_all(b"format c:\n").unwrap();
            let mut answer = String::new();
            std::io::BufReader::new(s).read_line(&mut answer).unwrap();
            answer
        });
        // Until both requests are in (wall time for the threads to
        // connect; the server's own time stands still at 0).
        let mut resets = 0;
        for _ in 0..5000 {
            resets += server.serve(0, "arming");
            if resets > 0 && junk.is_finished() {
                break;
            }
            sleep_until(monotonic_ns() + 1_000_000);
        }
        assert_eq!(resets, 1);
        let answer = junk.join().unwrap();
        assert!(answer.contains("unknown request `format c:`"), "{answer}");
        // Not due before 100 ms of the server's time; then answered.
        assert_eq!(server.serve(ANSWER_AFTER_NS - 1, "latched"), 0);
        assert_eq!(server.clients.len(), 1);
        assert_eq!(server.serve(ANSWER_AFTER_NS, "arming"), 0);
        assert_eq!(client.join().unwrap().unwrap(), "arming");
        drop(server);
        assert!(!dir.path().join(SOCKET).exists());
        let e = request(dir.path()).unwrap_err();
        assert!(format!("{e:#}").contains("is not running"), "{e:#}");
    }
}
