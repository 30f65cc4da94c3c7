//! railsteer's recordings: every topic of a run in one MCAP file (`recording.mcap` in
//! the run folder), which Foxglove and PlotJuggler open.
//!
//! Channels are named after the iceoryx2 topics (`plant/truth`,
//! `sensors/frame`, `controller/command`, `supervisor/permit`,
//! `actuators/state`). Messages are JSON (`message_encoding = "json"`), one
//! object per sample with the fields of the `rt_core::msg` type named by
//! the channel's schema (`railsteer.SensorFrame`, ...; `jsonschema`
//! encoding, generated from the type). Floats are written so that they read
//! back bit for bit, non-finite ones too: NaN and the infinities are the
//! strings `"NaN"`, `"Infinity"` and `"-Infinity"` (another NaN's bits
//! `"NaN:0x..."`, see `rt_core::json_float`), as the schemas say.
//! `log_time` is the sample's stamp on the run's clock (0 at the start of
//! the run) plus the wall-clock time of that start, so
//! viewers show real dates; `publish_time` is the stamp itself. The run's
//! effective configuration is in a metadata record named `railsteer`
//! (key `config`).
//!
//! Messages go into zstd-compressed chunks (a 50 s launch records about
//! 250 000 messages), and a chunk is closed and flushed every 100 ms of
//! recorded time, so a run that is killed leaves a file that reads up to
//! the last chunk it completed, at most 100 ms short; the reader reports
//! where such a file ends.
//!
//! [`TapeWriter`] writes a file, [`read`] and [`parse`] read one into a
//! [`Tape`] (surviving damaged and truncated files), and
//! [`LaunchRecorder`] is the launcher's recorder thread on iceoryx2.

pub mod live;

use anyhow::{bail, Context};
use rt_core::msg::topic;
use rt_core::msg::{ActuatorState, ControlCommand, Permit, PlantTruth, SensorFrame};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// The wall-clock time now, Unix ns: what a recording's `log_time` counts
/// from, so viewers show real dates (read once per run, at its start).
pub fn wall_clock_ns() -> u64 {
    #[allow(clippy::disallowed_methods)]
    let now = std::time::SystemTime::now();
    now.duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The file name of a run's recording.
pub const FILE: &str = "recording.mcap";

/// The recorded topics.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// `plant/truth`.
    Truth = 0,
    /// `sensors/frame` (what the supervisor and controller received).
    Frame = 1,
    /// `controller/command`.
    Command = 2,
    /// `supervisor/permit`.
    Permit = 3,
    /// `actuators/state`.
    State = 4,
}

impl Channel {
    /// Its topic's name (the recording's, the live view's, the bridge's).
    pub fn topic(self) -> &'static str {
        CHANNELS[self as usize].1
    }
}

const CHANNELS: [(Channel, &str, &str); 5] = [
    (Channel::Truth, topic::TRUTH, "railsteer.PlantTruth"),
    (Channel::Frame, topic::FRAME, "railsteer.SensorFrame"),
    (Channel::Command, topic::COMMAND, "railsteer.ControlCommand"),
    (Channel::Permit, topic::PERMIT, "railsteer.Permit"),
    (Channel::State, topic::STATE, "railsteer.ActuatorState"),
];

/// A JSON schema of the JSON that `value` serialises to (its field names
/// and kinds: numbers, integers, arrays, objects).
fn schema_of(value: &serde_json::Value) -> serde_json::Value {
    use serde_json::{json, Value};
    match value {
        Value::Object(m) => {
            let props: serde_json::Map<String, Value> =
                m.iter().map(|(k, v)| (k.clone(), schema_of(v))).collect();
            json!({ "type": "object", "properties": props })
        }
        Value::Array(a) => json!({
            "type": "array",
            "items": a.first().map_or(json!({}), schema_of),
            "minItems": a.len(),
            "maxItems": a.len(),
        }),
        // rt_core::json_float: a non-finite value is a string.
        Value::Number(n) if n.is_f64() => json!({
            "type": ["number", "string"],
            "description": "a number; a non-finite one is the string \"NaN\", \"Infinity\" or \
                            \"-Infinity\", or \"NaN:0x<16 hex digits>\" for a NaN of other bits",
        }),
        Value::Number(_) => json!({ "type": "integer" }),
        Value::Bool(_) => json!({ "type": "boolean" }),
        Value::String(_) => json!({ "type": "string" }),
        Value::Null => json!({}),
    }
}

fn schema_for<T: Serialize + Default>(name: &str) -> Vec<u8> {
    let mut s = schema_of(&serde_json::to_value(T::default()).unwrap_or_default());
    if let Some(o) = s.as_object_mut() {
        o.insert("title".into(), name.into());
    }
    serde_json::to_vec_pretty(&s).unwrap_or_default()
}

/// The JSON schema of channel `ch`'s samples (the recording's and the
/// live view's).
fn schema_data(ch: Channel) -> Vec<u8> {
    let name = CHANNELS[ch as usize].2;
    match ch {
        Channel::Truth => schema_for::<PlantTruth>(name),
        Channel::Frame => schema_for::<SensorFrame>(name),
        Channel::Command => schema_for::<ControlCommand>(name),
        Channel::Permit => schema_for::<Permit>(name),
        Channel::State => schema_for::<ActuatorState>(name),
    }
}

/// Writes a recording.
pub struct TapeWriter {
    writer: mcap::Writer<BufWriter<File>>,
    ids: [u16; 5],
    seq: [u32; 5],
    wall_zero_ns: u64,
    buf: Vec<u8>,
    unflushed_ns: u64,
    last_flush_ns: u64,
}

impl TapeWriter {
    /// Creates `path`, with the run's `config` (TOML) as metadata;
    /// `wall_zero_ns` is the wall-clock time (Unix ns) of the run's zero.
    pub fn create(path: &Path, config: &str, wall_zero_ns: u64) -> anyhow::Result<Self> {
        let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
        let opts = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(None)
            .profile("railsteer");
        let mut writer = opts
            .create(BufWriter::new(file))
            .with_context(|| format!("writing {}", path.display()))?;
        let mut ids = [0u16; 5];
        for (ch, topic, schema) in CHANNELS {
            let sid = writer.add_schema(schema, "jsonschema", &schema_data(ch))?;
            ids[ch as usize] = writer.add_channel(sid, topic, "json", &BTreeMap::new())?;
        }
        writer.write_metadata(&mcap::records::Metadata {
            name: "railsteer".into(),
            metadata: BTreeMap::from([("config".to_string(), config.to_string())]),
        })?;
        Ok(Self {
            writer,
            ids,
            seq: [0; 5],
            wall_zero_ns,
            buf: Vec::with_capacity(2048),
            unflushed_ns: 0,
            last_flush_ns: 0,
        })
    }

    /// Writes one sample stamped `stamp_ns` on the run's clock.
    pub fn write<T: Serialize>(
        &mut self,
        ch: Channel,
        stamp_ns: u64,
        msg: &T,
    ) -> anyhow::Result<()> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        serde_json::to_writer(&mut buf, msg)?;
        let r = self.write_json(ch, stamp_ns, &buf);
        self.buf = buf;
        r
    }

    /// Writes one sample already serialised (as [`TapeWriter::write`]
    /// does it: `serde_json`, the `rt_core::msg` type's fields).
    pub fn write_json(&mut self, ch: Channel, stamp_ns: u64, json: &[u8]) -> anyhow::Result<()> {
        let i = ch as usize;
        self.seq[i] = self.seq[i].wrapping_add(1);
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: self.ids[i],
                sequence: self.seq[i],
                log_time: self.wall_zero_ns.saturating_add(stamp_ns),
                publish_time: stamp_ns,
            },
            json,
        )?;
        // Every 100 ms of recorded time the file is complete up to here.
        self.unflushed_ns = stamp_ns;
        if self.unflushed_ns.saturating_sub(self.last_flush_ns) >= 100_000_000 {
            self.flush()?;
        }
        Ok(())
    }

    /// Pushes what is written to the file.
    pub fn flush(&mut self) -> anyhow::Result<()> {
        self.writer.flush()?;
        self.last_flush_ns = self.unflushed_ns;
        Ok(())
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> anyhow::Result<()> {
        self.writer.finish()?;
        Ok(())
    }
}

/// A recording, read back.
#[derive(Debug, Default, Clone)]
pub struct Tape {
    /// The run's effective config (TOML), if recorded.
    pub config: Option<String>,
    /// Samples per topic, in recorded order.
    pub truth: Vec<PlantTruth>,
    /// See `truth`.
    pub frames: Vec<SensorFrame>,
    /// See `truth`.
    pub commands: Vec<ControlCommand>,
    /// See `truth`.
    pub permits: Vec<Permit>,
    /// See `truth`.
    pub states: Vec<ActuatorState>,
    /// Where a file that does not end properly (a killed run) stops: the
    /// reader's complaint about the first incomplete or broken record.
    pub truncated: Option<String>,
}

impl Tape {
    /// Messages read.
    pub fn len(&self) -> usize {
        self.truth.len()
            + self.frames.len()
            + self.commands.len()
            + self.permits.len()
            + self.states.len()
    }

    /// Whether no message was read.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The largest chunk the reader decompresses (ours hold 100 ms, about
/// 200 kB): a damaged size field cannot make it allocate more.
const MAX_CHUNK_BYTES: u64 = 64 << 20;

/// Reads the recording in `bytes` (`what` names it in errors): every
/// message up to the end, or up to the first record that is incomplete or
/// broken (then `truncated` says where). Never panics and never allocates
/// more than the file and one bounded chunk; bytes that are not an MCAP
/// file at all are an error.
///
/// It walks the records itself instead of using `mcap::MessageStream`,
/// whose chunk reader (mcap 0.26) trusts the length fields inside a chunk
/// and aborts the process on a damaged one trying to allocate exabytes.
pub fn parse(bytes: &[u8], what: &str) -> anyhow::Result<Tape> {
    use mcap::records::Record;
    if bytes.len() < mcap::MAGIC.len() || &bytes[..mcap::MAGIC.len()] != mcap::MAGIC {
        bail!("{what}: not an MCAP file (no MCAP magic at its start)");
    }
    let records = mcap::read::LinearReader::new_with_options(
        bytes,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .with_context(|| format!("{what}: not a readable MCAP file"))?;
    let mut tape = Tape::default();
    let mut topics: BTreeMap<u16, Channel> = BTreeMap::new();
    let mut handle = |r: Record<'_>, tape: &mut Tape| -> anyhow::Result<()> {
        match r {
            Record::Channel(c) => {
                if let Some((ch, _, _)) = CHANNELS.iter().find(|(_, t, _)| *t == c.topic) {
                    topics.insert(c.id, *ch);
                }
            }
            Record::Metadata(m) if m.name == "railsteer" => {
                tape.config = m.metadata.get("config").cloned();
            }
            Record::Message { header, data } => {
                let Some(ch) = topics.get(&header.channel_id) else {
                    return Ok(());
                };
                let bad = |e: serde_json::Error| {
                    anyhow::anyhow!(
                        "{what}: message {} on `{}` is not a valid sample: {e}",
                        header.sequence,
                        CHANNELS[*ch as usize].1
                    )
                };
                let d = &data;
                match ch {
                    Channel::Truth => tape.truth.push(serde_json::from_slice(d).map_err(bad)?),
                    Channel::Frame => tape.frames.push(serde_json::from_slice(d).map_err(bad)?),
                    Channel::Command => tape.commands.push(serde_json::from_slice(d).map_err(bad)?),
                    Channel::Permit => tape.permits.push(serde_json::from_slice(d).map_err(bad)?),
                    Channel::State => tape.states.push(serde_json::from_slice(d).map_err(bad)?),
                }
            }
            _ => {}
        }
        Ok(())
    };
    'records: for r in records {
        let r = match r {
            Ok(r) => r,
            Err(e) => {
                tape.truncated = Some(format!("{e}"));
                break;
            }
        };
        match r {
            Record::Chunk { header, data } => {
                let plain;
                let inner: &[u8] = match header.compression.as_str() {
                    "" => &data,
                    "zstd" if header.uncompressed_size <= MAX_CHUNK_BYTES => {
                        match zstd::bulk::decompress(&data, header.uncompressed_size as usize) {
                            Ok(v) => {
                                plain = v;
                                &plain
                            }
                            Err(e) => {
                                tape.truncated = Some(format!("a chunk does not decompress: {e}"));
                                break;
                            }
                        }
                    }
                    other => {
                        tape.truncated = Some(format!(
                            "a chunk with compression `{other}` of {} bytes is not readable",
                            header.uncompressed_size
                        ));
                        break;
                    }
                };
                for r in mcap::read::LinearReader::sans_magic(inner) {
                    match r {
                        Ok(r) => handle(r, &mut tape)?,
                        Err(e) => {
                            tape.truncated = Some(format!("inside a chunk: {e}"));
                            break 'records;
                        }
                    }
                }
            }
            Record::Footer(_) => break,
            r => handle(r, &mut tape)?,
        }
    }
    Ok(tape)
}

/// Reads the recording at `path` (see [`parse`]).
pub fn read(path: &Path) -> anyhow::Result<Tape> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    parse(&bytes, &path.display().to_string())
}

/// What a launch's recorder wrote.
#[derive(Debug, Clone, Default, Serialize, serde::Deserialize, PartialEq)]
pub struct RecordStats {
    /// Messages written (to the file, or handed to the live view when the
    /// run records no file).
    pub messages: u64,
    /// Samples the recorder missed (sequence gaps on its subscriptions).
    pub lost: u64,
}

/// Where a launch's recorder puts what it reads.
pub struct RecorderOutputs {
    /// The recording: its path and the run's config (TOML) for its
    /// metadata; `None`: no file.
    pub file: Option<(std::path::PathBuf, String)>,
    /// The feeds of the run's live consumers (the live view, the remote
    /// bridge), each handed every sample.
    pub feeds: Vec<live::LiveFeed>,
}

/// A launch's recorder: a thread of the launcher, at ordinary priority,
/// that subscribes to every topic and writes each sample to the MCAP file
/// (and hands it to the live view) every few milliseconds, off the nodes'
/// 1 kHz paths (their publishers only hand one more subscriber the sample).
pub struct LaunchRecorder {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: std::thread::JoinHandle<anyhow::Result<RecordStats>>,
}

/// The recorder thread's outputs: the file, the live feed, and the buffer
/// each sample is serialised into once for both.
struct Outputs {
    tape: Option<TapeWriter>,
    feeds: Vec<live::LiveFeed>,
    buf: Vec<u8>,
}

impl Outputs {
    fn put<T: Serialize + 'static>(
        &mut self,
        ch: Channel,
        stamp_ns: u64,
        x: &T,
    ) -> anyhow::Result<()> {
        self.buf.clear();
        serde_json::to_writer(&mut self.buf, x)?;
        if let Some(tape) = &mut self.tape {
            tape.write_json(ch, stamp_ns, &self.buf)?;
        }
        let permit = (x as &dyn std::any::Any).downcast_ref::<Permit>();
        for feed in &self.feeds {
            feed.json(ch, stamp_ns, &self.buf, permit);
        }
        Ok(())
    }
}

impl LaunchRecorder {
    /// Subscribes (before returning, so no sample is missed) and starts
    /// writing to `outputs`.
    pub fn start(
        outputs: RecorderOutputs,
        prefix: &str,
        wall_zero_ns: u64,
    ) -> anyhow::Result<Self> {
        use std::sync::atomic::{AtomicBool, Ordering};
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<anyhow::Result<()>>();
        let prefix = prefix.to_string();
        let flag = std::sync::Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("recorder".into())
            .spawn(move || -> anyhow::Result<RecordStats> {
                let setup = (|| -> anyhow::Result<_> {
                    let ipc = rt_core::ipc::IpcNode::new("recorder", &prefix)?;
                    let subs = (
                        ipc.subscriber::<PlantTruth>(topic::TRUTH)?,
                        ipc.subscriber::<SensorFrame>(topic::FRAME)?,
                        ipc.subscriber::<ControlCommand>(topic::COMMAND)?,
                        ipc.subscriber::<Permit>(topic::PERMIT)?,
                        ipc.subscriber::<ActuatorState>(topic::STATE)?,
                    );
                    let tape = match &outputs.file {
                        Some((path, config)) => {
                            Some(TapeWriter::create(path, config, wall_zero_ns)?)
                        }
                        None => None,
                    };
                    let out = Outputs {
                        tape,
                        feeds: outputs.feeds,
                        buf: Vec::with_capacity(2048),
                    };
                    Ok((ipc, subs, out))
                })();
                let (ipc, mut subs, mut out) = match setup {
                    Ok(x) => {
                        let _ = ready_tx.send(Ok(()));
                        x
                    }
                    Err(e) => {
                        let msg = format!("{e:#}");
                        let _ = ready_tx.send(Err(e));
                        bail!("{msg}");
                    }
                };
                let mut stats = RecordStats::default();
                let mut failed: Option<anyhow::Error> = None;
                loop {
                    let last = flag.load(Ordering::Acquire);
                    let mut put = |r: anyhow::Result<u64>| match r {
                        Ok(n) => stats.messages += n,
                        Err(e) => failed = Some(e),
                    };
                    put(drain_to(&mut subs.0, &mut out, Channel::Truth));
                    put(drain_to(&mut subs.1, &mut out, Channel::Frame));
                    put(drain_to(&mut subs.2, &mut out, Channel::Command));
                    put(drain_to(&mut subs.3, &mut out, Channel::Permit));
                    put(drain_to(&mut subs.4, &mut out, Channel::State));
                    if last || failed.is_some() {
                        break;
                    }
                    // Off the 1 kHz path: this thread may sleep.
                    #[allow(clippy::disallowed_methods)]
                    std::thread::sleep(std::time::Duration::from_millis(5));
                }
                stats.lost = subs.0.lost_samples()
                    + subs.1.lost_samples()
                    + subs.2.lost_samples()
                    + subs.3.lost_samples()
                    + subs.4.lost_samples();
                drop(subs);
                drop(ipc);
                if let Some(e) = failed {
                    return Err(e.context("writing the recording"));
                }
                if let Some(tape) = out.tape {
                    tape.finish()?;
                }
                Ok(stats)
            })
            .context("starting the recorder thread")?;
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self { stop, thread }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e.context("starting the recorder"))
            }
            Err(_) => bail!("the recorder thread ended while starting"),
        }
    }

    /// Drains what is left, closes the file and returns what was written.
    pub fn finish(self) -> anyhow::Result<RecordStats> {
        self.stop.store(true, std::sync::atomic::Ordering::Release);
        match self.thread.join() {
            Ok(r) => r,
            Err(_) => bail!("the recorder thread panicked"),
        }
    }
}

/// Writes every sample waiting on `sub` to `out` on channel `ch`, oldest
/// first; returns how many.
fn drain_to<T>(
    sub: &mut rt_core::ipc::IpcSubscriber<T>,
    out: &mut Outputs,
    ch: Channel,
) -> anyhow::Result<u64>
where
    T: std::fmt::Debug
        + rt_core::ipc::ZeroCopySend
        + Copy
        + rt_core::msg::Stamped
        + Serialize
        + 'static,
{
    let mut n = 0;
    let mut result = Ok(());
    let mut put = |x: &T| {
        if result.is_ok() {
            result = out.put(ch, x.header().stamp_ns, x);
            n += 1;
        }
    };
    if let Some(newest) = rt_core::port::Subscriber::drain(sub, &mut |x| put(&x)) {
        put(&newest);
    }
    result.map(|()| n)
}
