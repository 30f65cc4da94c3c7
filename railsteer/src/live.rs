//! The live status of a running launch, for `railsteer monitor`: the
//! launcher serves it on a Unix socket in the run folder (`live.sock`), a
//! JSON line ten times a second to every client, from its supervision loop,
//! off the nodes' paths (the launcher observes the topics it already
//! subscribed to before any node published; a monitor never joins the
//! nodes' iceoryx2 services, so it cannot make their publishers connect,
//! and allocate, mid-run). A client that does not keep up is dropped, and
//! counted, rather than slowing the launcher.

use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::io::Write as _;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};

/// The socket's name in the run folder.
pub const SOCKET: &str = "live.sock";

/// How often the status goes out, ns.
pub const EVERY_NS: u64 = 100_000_000;

/// One wheelset, now.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct LiveWheelset {
    /// Lateral offset, mm (the plant's truth; behind a UDP link, the
    /// measured one).
    pub offset_mm: f64,
    /// The controller's reference, mm.
    pub reference_mm: f64,
    /// The force the actuator applies, kN.
    pub force_kn: f64,
}

/// One node's counters, from its health topic.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct LiveNode {
    /// Its name.
    pub node: String,
    /// Steps run.
    pub steps: u64,
    /// Deadlines missed.
    pub deadline_misses: u64,
    /// Input samples lost.
    pub lost_samples: u64,
}

/// End-to-end latency (sensor sample to applied force) over the last
/// second, from the newest actuator state at each turn of the launcher's
/// loop (every 5 ms): a sample of the distribution, not every value.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct LiveLatency {
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Largest, µs.
    pub max_us: f64,
    /// Values in the second.
    pub count: usize,
}

/// What the launcher serves.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct LiveStatus {
    /// The run folder.
    pub run: String,
    /// Since the run began, s.
    pub elapsed_s: f64,
    /// Plant time, s (none behind a UDP link).
    pub plant_time_s: Option<f64>,
    /// Track position, m (none behind a UDP link).
    pub position_m: Option<f64>,
    /// The supervisor's mode (`passive`, `arming`, `active`, `latched`).
    pub mode: String,
    /// The latched fault, `code at source`, if any.
    pub fault: Option<String>,
    /// Per wheelset.
    pub wheelsets: [LiveWheelset; 4],
    /// Per node.
    pub nodes: Vec<LiveNode>,
    /// End to end, if actuator states came in the last second.
    pub end_to_end: Option<LiveLatency>,
    /// Clients dropped for not reading.
    pub clients_dropped: u64,
    /// Set in the last status: why the run stopped.
    pub ended: Option<String>,
}

/// The last second of end-to-end values (run-clock time, µs).
#[derive(Debug, Default)]
pub struct Window(VecDeque<(u64, f64)>);

impl Window {
    /// One value at `now_ns`.
    pub fn push(&mut self, now_ns: u64, us: f64) {
        self.0.push_back((now_ns, us));
        while self
            .0
            .front()
            .is_some_and(|(t, _)| now_ns.saturating_sub(*t) > 1_000_000_000)
        {
            self.0.pop_front();
        }
    }

    /// Its percentiles, if it holds any value.
    pub fn latency(&self) -> Option<LiveLatency> {
        let mut v: Vec<f64> = self.0.iter().map(|x| x.1).collect();
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Some(LiveLatency {
            p50_us: at(0.5),
            p99_us: at(0.99),
            max_us: v[v.len() - 1],
            count: v.len(),
        })
    }
}

/// The launcher's end: a listening socket and its clients.
pub struct LiveServer {
    path: PathBuf,
    listener: UnixListener,
    clients: Vec<UnixStream>,
    dropped: u64,
}

/// A non-blocking listener on the socket `dir/name` (one a dead run left
/// there replaced): the launcher's sockets for the tools beside a run.
pub(crate) fn listen(dir: &Path, name: &str) -> std::io::Result<(PathBuf, UnixListener)> {
    let path = dir.join(name);
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path)?;
    listener.set_nonblocking(true)?;
    Ok((path, listener))
}

impl LiveServer {
    /// Listens on `dir/live.sock`.
    pub fn bind(dir: &Path) -> std::io::Result<Self> {
        let (path, listener) = listen(dir, SOCKET)?;
        Ok(Self {
            path,
            listener,
            clients: Vec::new(),
            dropped: 0,
        })
    }

    /// Takes new clients and sends `status` to every one; a client whose
    /// socket is full (it stopped reading) or gone is dropped.
    pub fn serve(&mut self, status: &mut LiveStatus) {
        while let Ok((c, _)) = self.listener.accept() {
            if c.set_nonblocking(true).is_ok() {
                self.clients.push(c);
            }
        }
        status.clients_dropped = self.dropped;
        let Ok(mut line) = serde_json::to_vec(status) else {
            return;
        };
        line.push(b'\n');
        let before = self.clients.len();
        // A partial write would leave a broken line: a client that cannot
        // take a whole line at once is dropped.
        self.clients
            .retain_mut(|c| matches!(c.write(&line), Ok(n) if n == line.len()));
        self.dropped += (before - self.clients.len()) as u64;
    }

    /// Clients dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// A latched fault's readable text from its `Permit` code and source
/// (the live view's log channel says it so).
pub fn describe_fault(code: u16, source: u16) -> String {
    let what = supervisor::fault::FaultCode::from_u16(code)
        .map_or_else(|| format!("fault code {code}"), |c| c.name().to_string());
    format!("{what} at {}", supervisor::fault::source::describe(source))
}

/// Starts the Foxglove live view of a run named `name` with `cfg`'s
/// `[live]`, and tells the user where it is (`note` added to the line).
pub fn start_view(
    cfg: &stack::config::Config,
    name: String,
    wall_zero_ns: u64,
    note: &str,
) -> anyhow::Result<tape::live::LiveView> {
    let v = tape::live::LiveView::start(tape::live::LiveOptions {
        address: cfg.live.address,
        backlog: cfg.live.backlog,
        rate_hz: cfg.live.rate_hz,
        name,
        config: cfg.to_toml(),
        wall_zero_ns,
        describe_fault,
    })?;
    crate::errln!(
        "live view: {} (open it in the Foxglove app: Open connection, Foxglove WebSocket; \
         docs/foxglove-layout.json has the panels){note}",
        v.url()
    );
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::BufRead as _;

    #[test]
    fn clients_get_whole_lines_and_one_that_stops_reading_is_dropped() {
        let dir = tempfile::tempdir().unwrap();
        let mut server = LiveServer::bind(dir.path()).unwrap();
        let reader = UnixStream::connect(dir.path().join(SOCKET)).unwrap();
        let stuck = UnixStream::connect(dir.path().join(SOCKET)).unwrap();
        let mut lines = std::io::BufReader::new(reader.try_clone().unwrap()).lines();
        let mut s = LiveStatus {
            mode: "active".into(),
            ..LiveStatus::default()
        };
        // Until the stuck client's socket buffer is full, reading the
        // other's lines as they come.
        let mut sent = 0;
        while server.dropped() == 0 && sent < 100_000 {
            s.elapsed_s = sent as f64;
            server.serve(&mut s);
            sent += 1;
            let got: LiveStatus = serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap();
            assert_eq!(got.elapsed_s, s.elapsed_s);
        }
        assert_eq!(server.dropped(), 1, "the stuck client, after {sent} lines");
        // The other goes on, and sees the count.
        server.serve(&mut s);
        let got: LiveStatus = serde_json::from_str(&lines.next().unwrap().unwrap()).unwrap();
        assert_eq!(got.clients_dropped, 1);
        drop(stuck);
        drop(server);
        assert!(!dir.path().join(SOCKET).exists(), "the socket is removed");
    }

    #[test]
    fn the_window_keeps_one_second_and_its_percentiles() {
        let mut w = Window::default();
        assert_eq!(w.latency(), None);
        for i in 0..300u64 {
            w.push(i * 5_000_000, (i % 100) as f64 + 300.0);
        }
        let l = w.latency().unwrap();
        // 1.5 s of values at 5 ms: the last second's, 201 of them.
        assert_eq!(l.count, 201);
        assert_eq!(l.max_us, 399.0);
        assert!((340.0..=360.0).contains(&l.p50_us), "{l:?}");
    }
}
