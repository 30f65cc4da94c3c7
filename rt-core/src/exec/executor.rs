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

/// The gap around one step (see [`Executor::note_gap`]): `last` the end
/// of the step before, `woke` this wake-up, `ran_to` the end of this
/// step's body, `allowed_ns` the stretch the schedule allows between two
/// steps.
fn gap_of(last: Option<u64>, woke: u64, ran_to: u64, allowed_ns: u64) -> Option<Gap> {
    let idle_from = last.filter(|&from| woke.saturating_sub(from) > allowed_ns + GAP_SLACK_NS);
    let long_step = ran_to.saturating_sub(woke) > GAP_SLACK_NS;
    (idle_from.is_some() || long_step).then(|| Gap {
        from_ns: idle_from.unwrap_or(woke),
        woke_ns: woke,
        to_ns: if long_step { ran_to } else { woke },
    })
}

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
    /// The same metrics' interval logs (`.hlog`, one interval a second).
    pub interval_logs: Vec<(&'static str, Vec<u8>)>,
    /// Timing samples the background thread could not take.
    pub timing_dropped: u64,
    /// Every [`Gap`]: a wait longer than the schedule allows plus
    /// [`GAP_SLACK_NS`], joined with the step after it when that step took
    /// longer than the slack; in order (at most [`timing::MAX_GAPS`]).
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
            let late = woke.saturating_sub(release);
            self.probe.record(Metric::Lateness, late);
            let behind = late / period;
            self.misses += behind;
            let wake = self.wake(phase, woke, behind, true);
            let (lost, ran_to, done) = self.gated_step(&wake, &mut body);
            self.note_gap(last_done, woke, ran_to, period);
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
            if woken {
                started = true;
            } else if started {
                // No input within the deadline.
                self.misses += 1;
            }
            let wake = self.wake(phase, now, 0, woken);
            let (lost, ran_to, done) = self.gated_step(&wake, &mut body);
            self.note_gap(last_done, now, ran_to, period_ns);
            last_step = now;
            last_done = Some(done);
            self.probe.record(Metric::Step, done.saturating_sub(now));
            self.count_step(lost);
        }
    }

    /// Records a [`Gap`]: the stretch from the end of the last step to
    /// this wake-up (`woke`) when it is longer than the schedule allows
    /// (`allowed_ns`) plus the slack (the node was not running, and was
    /// not woken), joined with this step up to `ran_to` when the step took
    /// longer than the slack (a host stall can strike a node in the middle
    /// of a step, too).
    fn note_gap(&self, last: Option<u64>, woke: u64, ran_to: u64, allowed_ns: u64) {
        if let Some(g) = gap_of(last, woke, ran_to, allowed_ns) {
            self.probe.gap(g);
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
    /// the loop makes besides its schedule's). Returns the lost count,
    /// when the body returned (before an injected delay, which is the
    /// node's own doing, not a stall of the host's) and when the step was
    /// done (after it).
    fn gated_step(&mut self, wake: &Wake, body: &mut impl FnMut(&Wake) -> u64) -> (u64, u64, u64) {
        match (self.gate)(&wake.control) {
            Gate::Skip => (0, wake.now_ns, self.clock.now()),
            Gate::Run => {
                let lost = body(wake);
                let done = self.clock.now();
                (lost, done, done)
            }
            Gate::Late(ns) => {
                let lost = body(wake);
                let ran_to = self.clock.now();
                self.clock.sleep_until(ran_to + ns);
                (lost, ran_to, self.clock.now())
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
            interval_logs: drained.interval_logs,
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

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_gap_is_a_wait_longer_than_the_schedule_or_a_step_longer_than_the_slack() {
        // 1 ms period: a wake-up 1.9 ms after the last step ended is on
        // time (the slack), at 2.1 ms it is a gap, and the step after it
        // is short.
        assert_eq!(gap_of(Some(10 * MS), 11 * MS + 900_000, 12 * MS, MS), None);
        assert_eq!(
            gap_of(Some(10 * MS), 12 * MS + 100_000, 12 * MS + 150_000, MS),
            Some(Gap::idle(10 * MS, 12 * MS + 100_000))
        );
        // A stall that struck inside a step: the wake-up was on time, the
        // step took 28 ms.
        let g = gap_of(Some(10 * MS), 11 * MS, 39 * MS, MS).unwrap();
        assert_eq!((g.from_ns, g.woke_ns, g.to_ns), (11 * MS, 11 * MS, 39 * MS));
        assert_eq!(g.not_running(), None);
        assert_eq!(g.in_step(), Some(Gap::idle(11 * MS, 39 * MS)));
        // Both: one gap, its idle part and its step part.
        let g = gap_of(Some(10 * MS), 20 * MS, 30 * MS, MS).unwrap();
        assert_eq!(g.not_running(), Some(Gap::idle(10 * MS, 20 * MS)));
        assert_eq!(g.in_step(), Some(Gap::idle(20 * MS, 30 * MS)));
        assert_eq!(g.len_ns(), 20 * MS);
        // The first step has no step before it: only its own length counts.
        assert_eq!(gap_of(None, 5 * MS, 5 * MS + 200_000, MS), None);
    }
}
