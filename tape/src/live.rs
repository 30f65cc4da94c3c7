//! The live view: a run's topics served over the Foxglove WebSocket
//! protocol (the official `foxglove` SDK), so the Foxglove app connects to
//! a running launch (or a simulation played at real time) and plots it.
//!
//! Every recorded topic is a channel under its recording name and schema
//! (the JSON and the `jsonschema` of [`crate::TapeWriter`]: one schema
//! source for both), the supervisor's mode and faults are a log channel
//! ([`LOG_TOPIC`], `foxglove.Log`, one entry per change), and the run's
//! config is in the server info (`config`, TOML), beside the run's name.
//!
//! The feeder ([`LiveFeed`], the launcher's recorder thread or a
//! simulation's hooks) never waits for the view: it hands each sample to
//! the view's own thread through a bounded queue and counts, instead of
//! queueing, what does not fit ([`LiveStats::dropped`]). The view's thread
//! serves each topic at most `rate_hz` times a second (the samples on a
//! grid of that period; 0: every sample) and logs into the SDK, which queues up to `backlog` messages per client and
//! drops a slow client's oldest messages beyond that (the SDK does not
//! count those).

use crate::{schema_data, Channel, CHANNELS};
use anyhow::Context as _;
use foxglove::messages::{log::Level, Log, Timestamp};
use foxglove::{PartialMetadata, RawChannel, Schema};
use rt_core::msg::{Mode, Permit};
use serde::Serialize;
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;

/// The channel of the supervisor's mode changes and faults.
pub const LOG_TOPIC: &str = "supervisor/log";

/// How many samples wait between the feeder and the view's thread (about
/// 0.4 s of a launch's 5 000 samples a second).
const HANDOFF: usize = 2048;

/// The error text of a view that cannot listen on `address`.
pub fn cannot_listen(address: SocketAddr) -> String {
    format!("starting the live view on {address} (is the address taken, or not this machine's?)")
}

/// What a live view is asked to serve.
pub struct LiveOptions {
    /// Where it listens (port 0: any free port).
    pub address: SocketAddr,
    /// Messages queued per client before its oldest are dropped.
    pub backlog: usize,
    /// Samples served per topic and second, at most (0: every sample).
    pub rate_hz: f64,
    /// The server's name, as the Foxglove app shows it.
    pub name: String,
    /// The run's effective config (TOML), sent as server info.
    pub config: String,
    /// Wall-clock time (Unix ns) of the run's zero: log times are this
    /// plus each sample's stamp, as in the recording.
    pub wall_zero_ns: u64,
    /// A readable text of a latched fault (its `Permit` code and source).
    pub describe_fault: fn(u16, u16) -> String,
}

/// What a live view did.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct LiveStats {
    /// Where it listened.
    pub address: String,
    /// Samples logged to the SDK.
    pub messages: u64,
    /// Samples left out to keep each topic at the configured rate.
    pub decimated: u64,
    /// Samples the feeder dropped because the view's thread was behind.
    pub dropped: u64,
    /// Log entries on [`LOG_TOPIC`].
    pub log_entries: u64,
    /// The most clients connected at once.
    pub clients_max: u64,
    /// Whether a client had not closed its connection a second after the
    /// view stopped (one that stopped reading), and was left behind.
    pub clients_abandoned: bool,
}

/// One sample a feed hands over.
pub struct Item {
    /// Its channel.
    pub ch: Channel,
    /// Its stamp, ns on the run's clock.
    pub stamp_ns: u64,
    /// Its JSON, as recorded.
    pub json: Vec<u8>,
    /// The sample itself when it is a `supervisor/permit` (for the log of
    /// mode changes).
    pub permit: Option<Permit>,
}

#[derive(Default)]
struct Counters {
    dropped: AtomicU64,
}

/// The feeder's end: cheap to call, never blocks.
#[derive(Clone)]
pub struct LiveFeed {
    tx: SyncSender<Item>,
    counters: Arc<Counters>,
}

/// A bounded hand-off from a feeder (the recorder thread, a simulation's
/// hooks) to a consumer's own thread: the feed never waits, and counts
/// what does not fit ([`LiveFeed::dropped`]).
pub fn handoff() -> (LiveFeed, Receiver<Item>) {
    let (tx, rx) = sync_channel(HANDOFF);
    let feed = LiveFeed {
        tx,
        counters: Arc::new(Counters::default()),
    };
    (feed, rx)
}

impl LiveFeed {
    /// Hands one sample, already JSON as recorded, to the view; `permit`
    /// is the sample itself on `supervisor/permit` (for the log channel).
    pub fn json(&self, ch: Channel, stamp_ns: u64, json: &[u8], permit: Option<&Permit>) {
        let item = Item {
            ch,
            stamp_ns,
            json: json.to_vec(),
            permit: permit.copied(),
        };
        match self.tx.try_send(item) {
            Ok(()) | Err(TrySendError::Disconnected(_)) => {}
            Err(TrySendError::Full(_)) => {
                self.counters.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Hands one sample to the view, serialising it as the recording does.
    pub fn sample<T: Serialize + rt_core::msg::Stamped + 'static>(&self, ch: Channel, msg: &T) {
        if let Ok(json) = serde_json::to_vec(msg) {
            let permit = (msg as &dyn std::any::Any).downcast_ref::<Permit>();
            self.json(ch, msg.header().stamp_ns, &json, permit);
        }
    }

    /// Samples dropped so far because the consumer was behind (over every
    /// clone of this feed).
    pub fn dropped(&self) -> u64 {
        self.counters.dropped.load(Ordering::Relaxed)
    }
}

/// Keeps each channel at a rate: the samples on a grid of its period, so
/// the rate holds whatever the samples' jitter.
pub struct Decimator {
    /// The period, ns (0: every sample).
    every_ns: u64,
    /// Per channel, the stamp from which the next sample is admitted.
    next_ns: [u64; CHANNELS.len()],
}

impl Decimator {
    /// At most `rate_hz` samples per channel and second (0: every sample).
    pub fn new(rate_hz: f64) -> Self {
        Self {
            every_ns: if rate_hz > 0.0 {
                (1e9 / rate_hz) as u64
            } else {
                0
            },
            next_ns: [0; CHANNELS.len()],
        }
    }

    /// Whether the sample of `ch` stamped `stamp_ns` is served.
    pub fn admit(&mut self, ch: Channel, stamp_ns: u64) -> bool {
        let i = ch as usize;
        if stamp_ns < self.next_ns[i] {
            return false;
        }
        self.next_ns[i] = stamp_ns
            .checked_div(self.every_ns)
            .map_or(0, |k| (k + 1) * self.every_ns);
        true
    }
}

/// How much a change of the supervisor's state matters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Severity {
    /// A change of mode.
    Info,
    /// A fault cleared.
    Warning,
    /// A fault latched.
    Error,
}

/// One readable entry per change of the supervisor's mode or fault, from
/// the permits it publishes.
pub struct ModeLog {
    last: Option<(u8, u16, u16)>,
    describe_fault: fn(u16, u16) -> String,
}

impl ModeLog {
    /// A log that describes a latched fault with `describe_fault` (its
    /// `Permit` code and source).
    pub fn new(describe_fault: fn(u16, u16) -> String) -> Self {
        Self {
            last: None,
            describe_fault,
        }
    }

    /// The entry for `p`, if it changes the mode or the fault.
    pub fn change(&mut self, p: &Permit) -> Option<(Severity, String)> {
        let now = (p.mode, p.fault_code, p.fault_source);
        if self.last == Some(now) {
            return None;
        }
        let before = self.last.replace(now);
        let mode = Mode::from_u8(p.mode).name();
        Some(
            if p.fault_code != 0 && before.is_none_or(|b| b.1 != p.fault_code) {
                (
                    Severity::Error,
                    format!(
                        "fault latched: {}; mode {mode}, actuators withdrawn",
                        (self.describe_fault)(p.fault_code, p.fault_source)
                    ),
                )
            } else if p.fault_code == 0 && before.is_some_and(|b| b.1 != 0) {
                (Severity::Warning, format!("fault cleared; mode {mode}"))
            } else {
                (Severity::Info, format!("mode {mode}"))
            },
        )
    }
}

/// A running live view: the WebSocket server and the thread that logs
/// into it.
pub struct LiveView {
    feed: Option<LiveFeed>,
    thread: std::thread::JoinHandle<LiveStats>,
    server: Arc<foxglove::WebSocketServerHandle>,
    address: SocketAddr,
}

impl LiveView {
    /// Binds `opts.address` and starts serving (an address that is taken
    /// or not this machine's is an error naming it).
    pub fn start(opts: LiveOptions) -> anyhow::Result<Self> {
        let ctx = foxglove::Context::new();
        let mut channels = Vec::with_capacity(CHANNELS.len());
        for (ch, topic, schema) in CHANNELS {
            let c = ctx
                .channel_builder(topic)
                .message_encoding("json")
                .schema(Schema::new(schema, "jsonschema", schema_data(ch)))
                .build_raw()
                .with_context(|| format!("the live view's channel `{topic}`"))?;
            channels.push(c);
        }
        let log = ctx.channel_builder(LOG_TOPIC).build::<Log>();
        let info = HashMap::from([
            ("config".to_string(), opts.config.clone()),
            ("run".to_string(), opts.name.clone()),
        ]);
        let server = ctx
            .websocket_server()
            .name(opts.name.clone())
            .bind(opts.address.ip().to_string(), opts.address.port())
            .message_backlog_size(opts.backlog)
            .server_info(info)
            .start_blocking()
            .map_err(|e| anyhow::anyhow!("{e}"))
            .with_context(|| cannot_listen(opts.address))?;
        let address = SocketAddr::new(opts.address.ip(), server.port());
        let server = Arc::new(server);
        let (feed, rx) = handoff();
        let view = Viewer {
            _ctx: ctx,
            channels,
            log,
            server: Arc::clone(&server),
            wall_zero_ns: opts.wall_zero_ns,
            modes: ModeLog::new(opts.describe_fault),
            rate: Decimator::new(opts.rate_hz),
            stats: LiveStats {
                address: address.to_string(),
                ..LiveStats::default()
            },
        };
        let thread = std::thread::Builder::new()
            .name("live-view".into())
            .spawn(move || view.run(rx))
            .context("starting the live view's thread")?;
        Ok(Self {
            feed: Some(feed),
            thread,
            server,
            address,
        })
    }

    /// Where it listens (with the port it was given, for port 0).
    pub fn address(&self) -> SocketAddr {
        self.address
    }

    /// The `ws://` address to open in the Foxglove app.
    pub fn url(&self) -> String {
        format!("ws://{}", self.address)
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server.client_count()
    }

    /// A feeder's end.
    pub fn feed(&self) -> LiveFeed {
        self.feed
            .clone()
            .expect("the view's own feed lives until finish")
    }

    /// Logs what is still queued, closes the clients' connections and
    /// returns what the view did. Every other [`LiveFeed`] must be gone.
    pub fn finish(mut self) -> LiveStats {
        // Every feed is gone: the count is final, and the thread ends once
        // it has drained the hand-off.
        let dropped = self.feed.take().map_or(0, |f| f.dropped());
        let mut stats = self.thread.join().unwrap_or_default();
        stats.dropped = dropped;
        if let Ok(server) = Arc::try_unwrap(self.server) {
            // A client that stopped reading never completes its close: give
            // the connections a second, then leave them to the runtime.
            let shutdown = server.stop();
            let (tx, rx) = std::sync::mpsc::channel();
            let waiter = std::thread::Builder::new()
                .name("live-view-stop".into())
                .spawn(move || {
                    shutdown.wait_blocking();
                    let _ = tx.send(());
                });
            if waiter.is_ok() && rx.recv_timeout(std::time::Duration::from_secs(1)).is_err() {
                stats.clients_abandoned = true;
            }
        }
        stats
    }
}

struct Viewer {
    /// The SDK's context: its channels close when it goes.
    _ctx: Arc<foxglove::Context>,
    channels: Vec<Arc<RawChannel>>,
    log: foxglove::Channel<Log>,
    server: Arc<foxglove::WebSocketServerHandle>,
    wall_zero_ns: u64,
    modes: ModeLog,
    rate: Decimator,
    stats: LiveStats,
}

impl Viewer {
    fn run(mut self, rx: Receiver<Item>) -> LiveStats {
        let mut next_count_ns = 0;
        while let Ok(item) = rx.recv() {
            let log_time = self.wall_zero_ns.saturating_add(item.stamp_ns);
            // Every permit counts for the log, served or not.
            if let Some(p) = item.permit {
                self.permit(log_time, &p);
            }
            if !self.rate.admit(item.ch, item.stamp_ns) {
                self.stats.decimated += 1;
                continue;
            }
            self.channels[item.ch as usize]
                .log_with_meta(&item.json, PartialMetadata::with_log_time(log_time));
            self.stats.messages += 1;
            if item.stamp_ns >= next_count_ns {
                next_count_ns = item.stamp_ns + 100_000_000;
                let n = self.server.client_count() as u64;
                self.stats.clients_max = self.stats.clients_max.max(n);
            }
        }
        drop(self.server);
        self.stats
    }

    /// One log entry per change of the supervisor's mode or fault.
    fn permit(&mut self, log_time: u64, p: &Permit) {
        let Some((severity, message)) = self.modes.change(p) else {
            return;
        };
        let level = match severity {
            Severity::Info => Level::Info,
            Severity::Warning => Level::Warning,
            Severity::Error => Level::Error,
        };
        let ts = Timestamp::new(
            (log_time / 1_000_000_000) as u32,
            (log_time % 1_000_000_000) as u32,
        );
        self.log.log_with_meta(
            &Log {
                timestamp: Some(ts),
                level: level as i32,
                message,
                name: "supervisor".into(),
                file: String::new(),
                line: 0,
            },
            PartialMetadata::with_log_time(log_time),
        );
        self.stats.log_entries += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rt_core::msg::{ActuatorState, ControlCommand, PlantTruth, SensorFrame};

    /// The JSON of a default sample of the channel named `topic`.
    fn sample_of(topic: &str) -> Option<serde_json::Value> {
        let (ch, _, _) = CHANNELS.iter().find(|(_, t, _)| *t == topic)?;
        match ch {
            Channel::Truth => serde_json::to_value(PlantTruth::default()),
            Channel::Frame => serde_json::to_value(SensorFrame::default()),
            Channel::Command => serde_json::to_value(ControlCommand::default()),
            Channel::Permit => serde_json::to_value(Permit::default()),
            Channel::State => serde_json::to_value(ActuatorState::default()),
        }
        .ok()
    }

    /// Follows a message path's fields (`a[0].b`) into `v`.
    fn field<'v>(v: &'v serde_json::Value, path: &str) -> Option<&'v serde_json::Value> {
        let mut at = v;
        for part in path.split('.') {
            let (name, index) = match part.split_once('[') {
                Some((n, i)) => (n, Some(i.trim_end_matches(']').parse::<usize>().ok()?)),
                None => (part, None),
            };
            at = at.get(name)?;
            if let Some(i) = index {
                at = at.get(i)?;
            }
        }
        Some(at)
    }

    /// Every plotted path of the shipped Foxglove layout names a served
    /// topic and a numeric field of its samples, and the log panel shows
    /// the supervisor's log channel.
    #[test]
    fn the_shipped_layout_plots_fields_that_the_view_serves() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/foxglove-layout.json");
        let layout: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let mut checked = 0;
        for (id, panel) in layout["configById"].as_object().unwrap() {
            for p in panel["paths"].as_array().into_iter().flatten() {
                let value = p["value"].as_str().unwrap();
                let (topic, rest) = value
                    .strip_prefix('"')
                    .and_then(|v| v.split_once("\"."))
                    .unwrap_or_else(|| panic!("{id}: `{value}` is not \"topic\".field"));
                let sample = sample_of(topic).unwrap_or_else(|| panic!("{id}: no topic {topic}"));
                let f = field(&sample, rest).unwrap_or_else(|| panic!("{id}: no field {value}"));
                assert!(f.is_number(), "{id}: {value} is {f}");
                checked += 1;
            }
            if id.starts_with("RosOut!") {
                assert_eq!(panel["topicToRender"], LOG_TOPIC);
            }
        }
        assert!(checked >= 20, "{checked} paths");
        // Every panel the layout tree places is configured.
        fn leaves(v: &serde_json::Value, out: &mut Vec<String>) {
            match v {
                serde_json::Value::String(s) => out.push(s.clone()),
                v => {
                    leaves(&v["first"], out);
                    leaves(&v["second"], out);
                }
            }
        }
        let mut placed = Vec::new();
        leaves(&layout["layout"], &mut placed);
        let configured: Vec<&String> = layout["configById"].as_object().unwrap().keys().collect();
        assert_eq!(placed.len(), configured.len());
        for p in &placed {
            assert!(configured.contains(&p), "{p} is placed but not configured");
        }
    }
}
