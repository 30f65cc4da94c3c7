//! The real-time executor: one node's loop on the real clock, on its
//! schedule, under the launcher's control.
//!
//! A step allocates nothing, takes no lock and makes no system call besides
//! the node's IPC and the clock's: the executor's own work per step is a
//! clock read or two, a push into the timing queue, the launcher's newest
//! control sample and, every 100 steps, a health sample.

use super::alloc::LoopGuard;
use super::clock::RunClock;
use super::rt::{self, Attestation, RtParams};
use super::timing::{self, Gap, Metric, Probe};
use crate::ipc::{IpcListener, IpcNode, IpcPublisher, IpcSubscriber};
use crate::msg::{topic, Header, LaunchControl, NodeHealth, Phase};
use crate::node::NodeKind;
use crate::port::{Publisher, Subscriber};
use std::cell::Cell;
use std::rc::Rc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// When a node steps.
#[derive(Clone, Copy)]
pub enum Schedule<'a> {
    /// On an absolute period: `phase_ns` after every multiple of
    /// `period_ns` (`clock_nanosleep(TIMER_ABSTIME)`). A late wake-up skips
    /// the releases it missed, counted as deadline misses, rather than
    /// bunching steps.
    Periodic {
        /// The period.
        period_ns: u64,
        /// The offset of each release within the period.
        phase_ns: u64,
    },
    /// Woken by `listener` (an input's event), and at the latest
    /// `deadline_ns` after the last step: without input the node still
    /// steps, so its watchdogs run on time. Once the first event has come,
    /// a step the deadline forced is a deadline miss.
    OnEvent {
        /// The input's event.
        listener: &'a IpcListener,
        /// The longest time between two steps.
        deadline_ns: u64,
        /// How often the input normally comes: a longer stretch without a
        /// step (plus [`GAP_SLACK_NS`]) is a [`Gap`].
        period_ns: u64,
    },
}

/// What one step is told.
#[derive(Debug, Clone, Copy)]
pub struct Wake {
    /// The launcher's phase.
    pub phase: Phase,
    /// The wake-up time, run time.
    pub now_ns: u64,
    /// Whole periods this wake-up is late (periodic schedules; 0 else).
    pub behind: u64,
    /// Whether the input's event woke the node (event schedules; `true`
    /// for periodic ones).
    pub woken: bool,
    /// The launcher's newest control sample.
    pub control: LaunchControl,
}

/// What a fault plan does to one step of a node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Gate {
    /// The step runs.
    Run,
    /// The step is skipped: the node publishes nothing.
    Skip,
    /// The step runs and then takes this many nanoseconds more.
    Late(u64),
}

/// A node whose next step comes this much later than its schedule's period
/// (or its input's) records the stretch as a [`Gap`].
pub const GAP_SLACK_NS: u64 = 1_000_000;

/// The gate of a node no fault plan touches.
fn always_run(_: &LaunchControl) -> Gate {
    Gate::Run
}

/// What the executor measured over the whole run.
#[derive(Debug)]
pub struct Finished {
    /// Steps run.
    pub steps: u64,
    /// Deadlines missed.
    pub deadline_misses: u64,
    /// One histogram per metric that had samples.
    pub histograms: Vec<(&'static str, hdrhistogram::Histogram<u64>)>,
    /// Timing samples the background thread could not take.
    pub timing_dropped: u64,
    /// Every stretch from the end of one step to the next wake-up longer
    /// than the schedule allows plus [`GAP_SLACK_NS`], in order (at most
    /// [`timing::MAX_GAPS`]).
    pub gaps: Vec<Gap>,
    /// Gaps beyond those kept.
    pub gaps_dropped: u64,
    /// Allocations the loop made once the run had begun.
    pub loop_allocations: u64,
    /// iceoryx2 sample loans among them (see [`crate::ipc::loans`]).
    pub loop_loans: u64,
    /// CPU time of the process (user + system), s.
    pub cpu_s: f64,
    /// Peak resident set size, MiB.
    pub rss_mib: f64,
}

/// Runs one node's loop. See the module documentation.
pub struct Executor {
    clock: RunClock,
    now: Rc<Cell<u64>>,
    recorder: timing::Histograms,
    probe: Probe,
    stop: Arc<AtomicBool>,
    control: IpcSubscriber<LaunchControl>,
    last_control: LaunchControl,
    health: IpcPublisher<NodeHealth>,
    gate: Box<dyn FnMut(&LaunchControl) -> Gate>,
    steps: u64,
    misses: u64,
    counting: Option<LoopGuard>,
}

impl Executor {
    /// The executor of node `kind` on `ipc`: it reads `launch/control`,
    /// publishes `health/<kind>`, and stops when the launcher says exit or
    /// `stop` is raised (a signal).
    pub fn new(
        kind: NodeKind,
        ipc: &IpcNode,
        clock: RunClock,
        stop: Arc<AtomicBool>,
    ) -> anyhow::Result<Self> {
        use anyhow::Context;
        let recorder = timing::Histograms::start().context("starting the timing thread")?;
        Ok(Self {
            clock,
            now: Rc::new(Cell::new(0)),
            probe: recorder.probe(),
            recorder,
            stop,
            control: ipc.subscriber(topic::CONTROL)?,
            last_control: LaunchControl::default(),
            health: ipc.publisher(&topic::health(kind))?,
            gate: Box::new(always_run),
            steps: 0,
            misses: 0,
            counting: None,
        })
    }

    /// Consults `gate` before every step with the launcher's newest
    /// control sample (a fault plan's silence and lateness).
    pub fn with_gate(mut self, gate: impl FnMut(&LaunchControl) -> Gate + 'static) -> Self {
        self.gate = Box::new(gate);
        self
    }

    /// The run's clock.
    pub fn clock(&self) -> RunClock {
        self.clock
    }

    /// The time of the step under way, shared with the timed ports.
    pub fn now_cell(&self) -> Rc<Cell<u64>> {
        Rc::clone(&self.now)
    }

    /// The timing probe (for the measurements a node makes itself).
    pub fn probe(&self) -> &Probe {
        &self.probe
    }

    /// The launcher's newest control sample.
    pub fn control(&self) -> LaunchControl {
        self.last_control
    }

    /// The real-time set-up `p` (and, with `dma_latency`, a
    /// `/dev/cpu_dma_latency` request held for the life of the process),
    /// applied to the calling thread; what the kernel granted.
    pub fn set_up_rt(&self, name: &str, p: &RtParams, dma_latency: bool) -> Attestation {
        let (a, hold) = rt::apply(name, p, dma_latency);
        // The hold must outlive the loop: leak it into the process's
        // lifetime.
        std::mem::forget(hold);
        a
    }

    /// Runs `body` on `schedule` until the launcher says exit. `body`
    /// steps the node and returns the input samples lost so far (for the
    /// health counters).
    pub fn run(&mut self, schedule: Schedule<'_>, body: impl FnMut(&Wake) -> u64) {
        match schedule {
            Schedule::Periodic {
                period_ns,
                phase_ns,
            } => self.periodic(period_ns, phase_ns, body),
            Schedule::OnEvent {
                listener,
                deadline_ns,
                period_ns,
            } => self.on_event(listener, (deadline_ns, period_ns), body),
        }
        self.counting = None;
    }

    fn periodic(&mut self, period: u64, phase_ns: u64, mut body: impl FnMut(&Wake) -> u64) {
        let now = self.clock.now();
        let mut k = now.saturating_sub(phase_ns) / period + 1;
        let mut last_done = None;
        loop {
            let release = k * period + phase_ns;
            self.clock.sleep_until(release);
            let woke = self.clock.now();
            let Some(phase) = self.phase() else {
                return;
            };
            self.note_gap(last_done, woke, period);
            let late = woke.saturating_sub(release);
            self.probe.record(Metric::Lateness, late);
            let behind = late / period;
            self.misses += behind;
            let wake = self.wake(phase, woke, behind, true);
            let lost = self.gated_step(&wake, &mut body);
            let done = self.clock.now();
            last_done = Some(done);
            self.probe.record(Metric::Step, done.saturating_sub(woke));
            k += behind + 1;
            if done > k * period + phase_ns {
                // The step ran past the next release.
                self.misses += 1;
            }
            self.count_step(lost);
        }
    }

    fn on_event(
        &mut self,
        listener: &IpcListener,
        (deadline_ns, period_ns): (u64, u64),
        mut body: impl FnMut(&Wake) -> u64,
    ) {
        let mut last_step = self.clock.now();
        let mut last_done = None;
        let mut started = false;
        loop {
            let left = (last_step + deadline_ns).saturating_sub(self.clock.now());
            let woken = listener.wait(Duration::from_nanos(left));
            let now = self.clock.now();
            let Some(phase) = self.phase() else {
                return;
            };
            if !woken && now < last_step + deadline_ns {
                // Woken early without an event (a signal): wait on.
                continue;
            }
            self.note_gap(last_done, now, period_ns);
            if woken {
                started = true;
            } else if started {
                // No input within the deadline.
                self.misses += 1;
            }
            let wake = self.wake(phase, now, 0, woken);
            let lost = self.gated_step(&wake, &mut body);
            last_step = now;
            let done = self.clock.now();
            last_done = Some(done);
            self.probe.record(Metric::Step, done.saturating_sub(now));
            self.count_step(lost);
        }
    }

    /// Records the stretch from the end of the last step to this wake-up
    /// when it is longer than the schedule allows (`allowed_ns`) plus the
    /// slack: a node that was not running and was not woken, not one whose
    /// own step ran long.
    fn note_gap(&self, last: Option<u64>, now: u64, allowed_ns: u64) {
        if let Some(from_ns) = last {
            if now.saturating_sub(from_ns) > allowed_ns + GAP_SLACK_NS {
                self.probe.gap(Gap {
                    from_ns,
                    to_ns: now,
                });
            }
        }
    }

    /// The launcher's newest word; `None` to exit (also when a signal
    /// asked to stop). Counts the loop's allocations from the end of the
    /// start-up on: while the set comes up (the hold), iceoryx2 connects
    /// each publisher to the subscribers of every node that starts, which
    /// allocates.
    fn phase(&mut self) -> Option<Phase> {
        if let Some(c) = self.control.latest() {
            self.last_control = c;
        }
        if self.stop.load(Ordering::Relaxed) {
            return None;
        }
        let phase = Phase::from_u8(self.last_control.phase);
        if phase == Phase::Exit {
            return None;
        }
        if phase == Phase::Hold {
            self.counting = None;
        } else if self.counting.is_none() {
            self.counting = Some(LoopGuard::enter());
        }
        Some(phase)
    }

    fn wake(&self, phase: Phase, now_ns: u64, behind: u64, woken: bool) -> Wake {
        self.now.set(now_ns);
        Wake {
            phase,
            now_ns,
            behind,
            woken,
            control: self.last_control,
        }
    }

    /// Runs `body` unless the gate skips the step; sleeps after it when
    /// the gate makes it late (an injected compute delay: the one sleep
    /// the loop makes besides its schedule's). Returns the lost count.
    fn gated_step(&mut self, wake: &Wake, body: &mut impl FnMut(&Wake) -> u64) -> u64 {
        match (self.gate)(&wake.control) {
            Gate::Skip => 0,
            Gate::Run => body(wake),
            Gate::Late(ns) => {
                let lost = body(wake);
                let until = self.clock.now() + ns;
                self.clock.sleep_until(until);
                lost
            }
        }
    }

    /// Counts a step and, ten times a second, publishes the counters.
    fn count_step(&mut self, lost: u64) {
        self.steps += 1;
        if self.steps.is_multiple_of(100) {
            let h = NodeHealth {
                header: Header {
                    seq: self.steps / 100,
                    stamp_ns: self.now.get(),
                    origin_ns: 0,
                },
                steps: self.steps,
                deadline_misses: self.misses,
                lost_samples: lost,
            };
            let _ = self.health.send(&h);
        }
    }

    /// Counts a deadline miss the node detected itself.
    pub fn count_miss(&mut self) {
        self.misses += 1;
    }

    /// Ends the run: the timing thread's histograms and the counters.
    pub fn finish(self) -> Finished {
        let drained = self.recorder.finish();
        let usage = nix::sys::resource::getrusage(nix::sys::resource::UsageWho::RUSAGE_SELF).ok();
        let secs = |t: nix::sys::time::TimeVal| t.tv_sec() as f64 + t.tv_usec() as f64 * 1e-6;
        Finished {
            steps: self.steps,
            deadline_misses: self.misses,
            histograms: drained.histograms,
            timing_dropped: drained.dropped,
            gaps: drained.gaps,
            gaps_dropped: drained.gaps_dropped,
            loop_allocations: super::alloc::loop_allocations(),
            loop_loans: super::alloc::loop_loans(),
            cpu_s: usage.map_or(0.0, |u| secs(u.user_time()) + secs(u.system_time())),
            rss_mib: usage.map_or(0.0, |u| u.max_rss() as f64 / 1024.0),
        }
    }
}
