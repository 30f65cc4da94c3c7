//! Per-node timing, recorded off the 1 kHz path: the loop pushes plain
//! numbers into a bounded lock-free queue (no allocation, no lock, no system
//! call); a background thread of ordinary priority drains it into
//! HdrHistograms and writes them out at the end as `.hgrm` files
//! (HdrHistogram's percentile-distribution text format). The same thread
//! keeps the node's gaps: every stretch in which the node did not step for
//! longer than its schedule allows, with its run-clock times, so the
//! launcher can tell a stall of the whole machine (every node's gap at
//! once) from one node's.

use crossbeam_queue::ArrayQueue;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

/// The quantities a node measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Metric {
    /// How late a time-triggered node woke against its absolute period.
    Lateness = 0,
    /// How long one step took.
    Step = 1,
    /// The hop from the publisher's stamp to this node's wake-up.
    Hop = 2,
    /// From the sensor sample's origin to this node (the actuators: to the
    /// force derived from it).
    EndToEnd = 3,
    /// One iceoryx2 receive call of the step: a subscriber's drain of its
    /// buffer, the empty ones included.
    Receive = 4,
    /// One iceoryx2 publish of the step: loan, write, send and, on a topic
    /// that wakes its readers, the event's notification.
    Send = 5,
}

/// Histogrammed metrics.
const METRICS: usize = 6;

/// The queue's tag of a gap (not a histogram: kept with its times).
const GAP: u8 = 255;

/// Gaps kept per node: a run stalled more often than this reports the
/// first ones and counts the rest.
pub const MAX_GAPS: usize = 20_000;

/// A stretch in which a node made no progress, run-clock nanoseconds: from
/// the end of one step to the wake-up of the next (`woke_ns`) it was not
/// running, and from there to `to_ns` it was inside a step that took
/// longer than it ever should (preempted, or its own code ran long; equal
/// to `woke_ns` when the step was short).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct Gap {
    /// The step before the gap ended (or, for a gap inside a step only,
    /// the wake-up).
    pub from_ns: u64,
    /// The next wake-up.
    pub woke_ns: u64,
    /// The end of that step if it ran long, else `woke_ns`.
    pub to_ns: u64,
}

impl Gap {
    /// A stretch with no step in it.
    pub fn idle(from_ns: u64, to_ns: u64) -> Self {
        Self {
            from_ns,
            woke_ns: to_ns,
            to_ns,
        }
    }

    /// Its length.
    pub fn len_ns(&self) -> u64 {
        self.to_ns.saturating_sub(self.from_ns)
    }

    /// The part before the wake-up, in which the node was surely not
    /// running (`None` when the gap is inside a step only).
    pub fn not_running(&self) -> Option<Gap> {
        (self.woke_ns > self.from_ns).then(|| Gap::idle(self.from_ns, self.woke_ns))
    }

    /// The part inside the step, if the step ran long.
    pub fn in_step(&self) -> Option<Gap> {
        (self.to_ns > self.woke_ns).then(|| Gap::idle(self.woke_ns, self.to_ns))
    }
}

impl Metric {
    fn name(self) -> &'static str {
        match self {
            Metric::Lateness => "lateness",
            Metric::Step => "step",
            Metric::Hop => "hop",
            Metric::EndToEnd => "end-to-end",
            Metric::Receive => "ipc-receive",
            Metric::Send => "ipc-send",
        }
    }
    fn from_u8(v: u8) -> Option<Self> {
        [
            Metric::Lateness,
            Metric::Step,
            Metric::Hop,
            Metric::EndToEnd,
            Metric::Receive,
            Metric::Send,
        ]
        .get(v as usize)
        .copied()
    }
}

/// One measurement: metric and value in nanoseconds (for a gap, its
/// start, wake-up and end).
#[derive(Debug, Clone, Copy)]
struct Sample {
    metric: u8,
    ns: u64,
    at_ns: u64,
    /// A gap's wake-up.
    woke_ns: u64,
}

/// The loop's end of the timing channel. Cloning shares the queue.
#[derive(Clone)]
pub struct Probe {
    queue: Arc<ArrayQueue<Sample>>,
    dropped: Arc<AtomicU64>,
}

impl Probe {
    /// Records `ns` for `metric`. Never blocks: if the background thread
    /// fell behind and the queue is full, the sample is counted as dropped.
    pub fn record(&self, metric: Metric, ns: u64) {
        self.push(Sample {
            metric: metric as u8,
            ns,
            at_ns: 0,
            woke_ns: 0,
        });
    }

    /// Runs `f` and records how long it took as `metric`: two reads of
    /// the monotonic clock (vDSO, no system call) around it.
    pub fn time<R>(&self, metric: Metric, f: impl FnOnce() -> R) -> R {
        let t0 = super::clock::monotonic_ns();
        let r = f();
        self.record(metric, super::clock::monotonic_ns().saturating_sub(t0));
        r
    }

    /// Records a gap in the node's steps (see [`Gap`]).
    pub fn gap(&self, gap: Gap) {
        self.push(Sample {
            metric: GAP,
            ns: gap.to_ns,
            at_ns: gap.from_ns,
            woke_ns: gap.woke_ns,
        });
    }

    fn push(&self, s: Sample) {
        if self.queue.push(s).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// What the background thread collected.
#[derive(Debug)]
pub struct Drained {
    /// The histograms that hold values, by metric name.
    pub histograms: Vec<(&'static str, Histogram<u64>)>,
    /// The same metrics' interval logs (`.hlog` text, see
    /// [`LOG_INTERVAL`]).
    pub interval_logs: Vec<(&'static str, Vec<u8>)>,
    /// Samples the queue could not take.
    pub dropped: u64,
    /// The node's gaps, in order, at most [`MAX_GAPS`].
    pub gaps: Vec<Gap>,
    /// Gaps beyond [`MAX_GAPS`], not kept.
    pub gaps_dropped: u64,
}

/// Percentiles of one histogram, in microseconds.
#[derive(Debug, Clone, Serialize, serde::Deserialize, PartialEq)]
pub struct Percentiles {
    /// Median.
    pub p50_us: f64,
    /// 90th percentile.
    pub p90_us: f64,
    /// 99th percentile.
    pub p99_us: f64,
    /// 99.9th percentile.
    pub p999_us: f64,
    /// 99.99th percentile.
    pub p9999_us: f64,
    /// Largest value.
    pub max_us: f64,
    /// Number of values.
    pub count: u64,
}

/// Reads the percentiles of a histogram recorded in nanoseconds.
pub fn percentiles(h: &Histogram<u64>) -> Percentiles {
    let us = |q: f64| h.value_at_quantile(q) as f64 * 1e-3;
    Percentiles {
        p50_us: us(0.5),
        p90_us: us(0.9),
        p99_us: us(0.99),
        p999_us: us(0.999),
        p9999_us: us(0.9999),
        max_us: h.max() as f64 * 1e-3,
        count: h.len(),
    }
}

/// The histograms, filled by the background thread.
pub struct Histograms {
    probe: Probe,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<Collected>>,
}

/// The background thread's result: the whole run's histograms, the
/// interval logs (one per metric), the gaps and the gaps not kept.
type Collected = (Vec<Histogram<u64>>, Vec<Vec<u8>>, Vec<Gap>, u64);

/// The length of one interval of the `.hlog` interval logs.
pub const LOG_INTERVAL: std::time::Duration = std::time::Duration::from_secs(1);

/// Drains the queue until `stop`: the histograms of the whole run and,
/// every [`LOG_INTERVAL`] of this thread's clock, each metric's interval
/// histogram into its interval log (HdrHistogram's log format, compressed
/// V2 histograms, values in nanoseconds). A sample falls in the interval
/// in which this thread took it off the queue, at most a drain period
/// (20 ms) after the loop recorded it.
fn collect(q: &ArrayQueue<Sample>, stop: &AtomicBool) -> Collected {
    use hdrhistogram::serialization::interval_log::IntervalLogWriterBuilder;
    use hdrhistogram::serialization::V2DeflateSerializer;
    let mut hist: Vec<Histogram<u64>> = (0..METRICS).map(|_| new_histogram()).collect();
    let mut interval: Vec<Histogram<u64>> = (0..METRICS).map(|_| new_histogram()).collect();
    let (mut gaps, mut gaps_dropped) = (Vec::new(), 0u64);
    let mut bufs: Vec<Vec<u8>> = vec![Vec::new(); METRICS];
    let mut sers: Vec<V2DeflateSerializer> =
        (0..METRICS).map(|_| V2DeflateSerializer::new()).collect();
    let began = super::clock::monotonic_ns();
    // The log's StartTime and BaseTime are wall-clock times by the
    // format's definition; this thread is off the 1 kHz path.
    #[allow(clippy::disallowed_methods)]
    let wall = std::time::SystemTime::now();
    {
        // A log that cannot begin (it writes to memory: never) is left out.
        let mut logs: Vec<Option<_>> = bufs
            .iter_mut()
            .zip(sers.iter_mut())
            .enumerate()
            .map(|(i, (b, s))| {
                let name = Metric::from_u8(i as u8).map_or("?", Metric::name);
                IntervalLogWriterBuilder::new()
                    .add_comment(&format!(
                        "railsteer {name}: values in nanoseconds, one interval per {} s, \
                         the interval's max column in microseconds",
                        LOG_INTERVAL.as_secs_f64()
                    ))
                    .with_start_time(wall)
                    .with_base_time(wall)
                    .with_max_value_divisor(1e3)
                    .begin_log_with(b, s)
                    .ok()
            })
            .collect();
        let mut from = std::time::Duration::ZERO;
        let mut flush = |interval: &mut [Histogram<u64>], from: std::time::Duration, to| {
            for (log, h) in logs.iter_mut().zip(interval.iter_mut()) {
                if let Some(log) = log {
                    let _ = log.write_histogram(h, from, to - from, None);
                }
                h.reset();
            }
        };
        loop {
            let done = stop.load(Ordering::Acquire);
            while let Some(x) = q.pop() {
                if x.metric == GAP {
                    if gaps.len() < MAX_GAPS {
                        gaps.push(Gap {
                            from_ns: x.at_ns,
                            woke_ns: x.woke_ns,
                            to_ns: x.ns,
                        });
                    } else {
                        gaps_dropped += 1;
                    }
                } else if let Some(m) = Metric::from_u8(x.metric) {
                    hist[m as usize].saturating_record(x.ns.max(1));
                    interval[m as usize].saturating_record(x.ns.max(1));
                }
            }
            let now = std::time::Duration::from_nanos(super::clock::monotonic_ns() - began);
            if done || now >= from + LOG_INTERVAL {
                flush(&mut interval, from, now);
                from = now;
            }
            if done {
                break;
            }
            // Off the 1 kHz path: this thread may sleep.
            #[allow(clippy::disallowed_methods)]
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }
    (hist, bufs, gaps, gaps_dropped)
}

fn new_histogram() -> Histogram<u64> {
    // 1 ns .. 60 s at 3 significant digits: a stall of any length fits.
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("constant, valid bounds")
}

impl Histograms {
    /// Starts the background thread. Call it before the real-time set-up,
    /// so the thread keeps the ordinary policy.
    pub fn start() -> std::io::Result<Self> {
        let queue = Arc::new(ArrayQueue::<Sample>::new(1 << 16));
        let stop = Arc::new(AtomicBool::new(false));
        let (q, s) = (Arc::clone(&queue), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("timing".into())
            .spawn(move || collect(&q, &s))?;
        Ok(Self {
            probe: Probe {
                queue,
                dropped: Arc::new(AtomicU64::new(0)),
            },
            stop,
            thread: Some(thread),
        })
    }

    /// The loop's end.
    pub fn probe(&self) -> Probe {
        self.probe.clone()
    }

    /// Stops the thread and returns what it collected.
    pub fn finish(mut self) -> Drained {
        self.stop.store(true, Ordering::Release);
        let (hist, logs, gaps, gaps_dropped) = self
            .thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        let mut histograms = Vec::new();
        let mut interval_logs = Vec::new();
        for (i, (h, log)) in hist.into_iter().zip(logs).enumerate() {
            if let Some(m) = Metric::from_u8(i as u8).filter(|_| !h.is_empty()) {
                histograms.push((m.name(), h));
                interval_logs.push((m.name(), log));
            }
        }
        Drained {
            histograms,
            interval_logs,
            dropped: self.probe.dropped.load(Ordering::Relaxed),
            gaps,
            gaps_dropped,
        }
    }
}

/// HdrHistogram's percentile-distribution text (`.hgrm`), values in
/// microseconds, as `HistogramLogProcessor` and the usual plotters read it.
pub fn hgrm(h: &Histogram<u64>) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>12} {:>14} {:>10} {:>14}\n",
        "Value", "Percentile", "TotalCount", "1/(1-Percentile)"
    );
    let mut total = 0u64;
    for v in h.iter_quantiles(5) {
        let q = v.quantile_iterated_to();
        let value = v.value_iterated_to() as f64 * 1e-3;
        total += v.count_since_last_iteration();
        if q < 1.0 {
            let _ = writeln!(
                s,
                "{:>12.3} {:>2.12} {:>10} {:>14.2}",
                value,
                q,
                total,
                1.0 / (1.0 - q)
            );
        } else {
            let _ = writeln!(s, "{:>12.3} {:>2.12} {:>10}", value, q, total);
        }
    }
    let _ = writeln!(
        s,
        "#[Mean    = {:>12.3}, StdDeviation   = {:>12.3}]",
        h.mean() * 1e-3,
        h.stdev() * 1e-3
    );
    let _ = writeln!(
        s,
        "#[Max     = {:>12.3}, Total count    = {:>12}]",
        h.max() as f64 * 1e-3,
        h.len()
    );
    let _ = writeln!(
        s,
        "#[Buckets = {:>12}, SubBuckets     = {:>12}]",
        h.buckets(),
        h.distinct_values()
    );
    s
}

/// Writes `h` to `path` as `.hgrm` text.
pub fn write_hgrm(path: &Path, h: &Histogram<u64>) -> std::io::Result<()> {
    std::fs::write(path, hgrm(h))
}

/// Writes `h` to `path` in HdrHistogram's V2 binary encoding (values in
/// nanoseconds), which keeps every bucket, so runs merge exactly.
pub fn write_hdr(path: &Path, h: &Histogram<u64>) -> std::io::Result<()> {
    use hdrhistogram::serialization::{Serializer, V2Serializer};
    let mut buf = Vec::new();
    V2Serializer::new()
        .serialize(h, &mut buf)
        .map_err(|e| std::io::Error::other(format!("encoding a histogram: {e:?}")))?;
    std::fs::write(path, buf)
}

/// Reads a histogram that [`write_hdr`] wrote.
pub fn read_hdr(path: &Path) -> anyhow::Result<Histogram<u64>> {
    use hdrhistogram::serialization::Deserializer;
    let bytes =
        std::fs::read(path).map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    Deserializer::new()
        .deserialize(&mut bytes.as_slice())
        .map_err(|e| anyhow::anyhow!("{}: not an HdrHistogram V2 file: {e:?}", path.display()))
}

/// Writes `h` as `<stem>.hgrm` (text) and `<stem>.hdr` (binary) in `dir`.
pub fn write_both(dir: &Path, stem: &str, h: &Histogram<u64>) -> anyhow::Result<()> {
    for (ext, r) in [
        ("hgrm", write_hgrm(&dir.join(format!("{stem}.hgrm")), h)),
        ("hdr", write_hdr(&dir.join(format!("{stem}.hdr")), h)),
    ] {
        r.map_err(|e| {
            anyhow::anyhow!(
                "writing {}: {e}",
                dir.join(format!("{stem}.{ext}")).display()
            )
        })?;
    }
    Ok(())
}

/// One interval of an `.hlog` interval log.
#[derive(Debug, Clone)]
pub struct LogInterval {
    /// Its start, seconds from the log's base time.
    pub start_s: f64,
    /// Its length, s.
    pub duration_s: f64,
    /// What was recorded in it, nanoseconds.
    pub histogram: Histogram<u64>,
}

/// Reads an interval log (`.hlog`) with HdrHistogram's log reader: every
/// interval, in order.
pub fn read_hlog(path: &Path) -> anyhow::Result<Vec<LogInterval>> {
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
    use hdrhistogram::serialization::Deserializer;
    let bytes =
        std::fs::read(path).map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
    let mut de = Deserializer::new();
    let mut out = Vec::new();
    for (i, entry) in IntervalLogIterator::new(&bytes).enumerate() {
        let entry = entry.map_err(|e| {
            anyhow::anyhow!(
                "{}: entry {}: not an interval log: {e:?}",
                path.display(),
                i + 1
            )
        })?;
        let LogEntry::Interval(iv) = entry else {
            continue;
        };
        let raw = {
            use base64::Engine as _;
            base64::engine::general_purpose::STANDARD
                .decode(iv.encoded_histogram())
                .map_err(|e| {
                    anyhow::anyhow!(
                        "{}: interval {}: its histogram is not base64: {e}",
                        path.display(),
                        out.len() + 1
                    )
                })?
        };
        let histogram: Histogram<u64> = de.deserialize(&mut raw.as_slice()).map_err(|e| {
            anyhow::anyhow!("{}: interval {}: {e:?}", path.display(), out.len() + 1)
        })?;
        out.push(LogInterval {
            start_s: iv.start_timestamp().as_secs_f64(),
            duration_s: iv.duration().as_secs_f64(),
            histogram,
        });
    }
    Ok(out)
}

/// Writes `log` (an interval log from [`Drained::interval_logs`]) as
/// `<stem>.hlog` in `dir`.
pub fn write_hlog(dir: &Path, stem: &str, log: &[u8]) -> anyhow::Result<()> {
    let path = dir.join(format!("{stem}.hlog"));
    std::fs::write(&path, log).map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))
}

/// A new, empty histogram of the range every recorder uses.
pub fn empty() -> Histogram<u64> {
    new_histogram()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_binary_encoding_round_trips_and_a_bad_file_is_an_error() {
        let mut h = empty();
        for v in [1_000u64, 20_000, 300_000, 4_000_000_000] {
            h.record(v).unwrap();
        }
        let dir = tempfile::tempdir().unwrap();
        write_both(dir.path(), "x.hop", &h).unwrap();
        let back = read_hdr(&dir.path().join("x.hop.hdr")).unwrap();
        assert_eq!(back, h);
        std::fs::write(dir.path().join("bad.hdr"), b"not a histogram").unwrap();
        let e = read_hdr(&dir.path().join("bad.hdr"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.hdr") && e.contains("HdrHistogram"), "{e}");
    }

    #[test]
    fn the_interval_log_reads_back_with_hdrhistograms_reader_interval_by_interval() {
        let r = Histograms::start().unwrap();
        let p = r.probe();
        for i in 1..=100u64 {
            p.record(Metric::Step, i * 1000);
        }
        // Into the second interval (the thread's clock; off the path this
        // test may sleep).
        #[allow(clippy::disallowed_methods)]
        std::thread::sleep(LOG_INTERVAL + std::time::Duration::from_millis(100));
        p.record(Metric::Step, 7_000_000);
        let d = r.finish();
        assert_eq!(d.interval_logs.len(), 1, "only the metric with values");
        let (name, log) = &d.interval_logs[0];
        assert_eq!(*name, "step");
        let dir = tempfile::tempdir().unwrap();
        write_hlog(dir.path(), "x.step", log).unwrap();
        let text = std::fs::read_to_string(dir.path().join("x.step.hlog")).unwrap();
        assert!(
            text.contains("#[StartTime: ") && text.contains("#[BaseTime: "),
            "{text}"
        );
        let back = read_hlog(&dir.path().join("x.step.hlog")).unwrap();
        assert!(back.len() >= 2, "{back:?}");
        assert_eq!(back[0].histogram.len(), 100);
        assert!(back[0]
            .histogram
            .equivalent(back[0].histogram.max(), 100_000));
        assert!((back[0].duration_s - LOG_INTERVAL.as_secs_f64()).abs() < 0.05);
        let last = back.last().unwrap();
        assert_eq!(last.histogram.len(), 1);
        assert!(last.start_s >= 1.0 - 1e-9);
        // The intervals add up to the whole.
        let mut sum = empty();
        for iv in &back {
            sum.add(&iv.histogram).unwrap();
        }
        assert_eq!(sum, d.histograms[0].1);
        std::fs::write(dir.path().join("bad.hlog"), "1.0,1.0,2.0,@@@\n").unwrap();
        let e = read_hlog(&dir.path().join("bad.hlog"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.hlog"), "{e}");
    }

    #[test]
    fn the_background_thread_histograms_what_the_probe_records() {
        let r = Histograms::start().unwrap();
        let p = r.probe();
        for i in 1..=1000u64 {
            p.record(Metric::Lateness, i * 1000);
        }
        p.record(Metric::Hop, 5_000);
        p.gap(Gap {
            from_ns: 7_000_000,
            woke_ns: 40_000_000,
            to_ns: 49_000_000,
        });
        let Drained {
            histograms: hist,
            dropped,
            gaps,
            gaps_dropped,
            ..
        } = r.finish();
        assert_eq!(dropped, 0);
        assert_eq!(gaps_dropped, 0);
        assert_eq!(gaps.len(), 1);
        assert_eq!(gaps[0].len_ns(), 42_000_000);
        assert_eq!(
            gaps[0].not_running(),
            Some(Gap::idle(7_000_000, 40_000_000))
        );
        assert_eq!(gaps[0].in_step(), Some(Gap::idle(40_000_000, 49_000_000)));
        let lat = &hist.iter().find(|(n, _)| *n == "lateness").unwrap().1;
        let pc = percentiles(lat);
        assert_eq!(pc.count, 1000);
        assert!((pc.p50_us - 500.0).abs() < 1.0, "{pc:?}");
        assert!((pc.max_us - 1000.0).abs() < 1.0, "{pc:?}");
        let text = hgrm(lat);
        assert!(text.contains("Percentile"));
        assert!(text.contains("#[Max     =     1000.447"), "{text}");
        // The cumulative count column reaches the total at the last line.
        let last = text.lines().rfind(|l| !l.starts_with('#')).unwrap();
        assert!(last.split_whitespace().nth(2) == Some("1000"), "{last}");
        assert!(
            hist.iter().all(|(n, _)| *n != "step"),
            "empty ones are left out"
        );
    }
}
