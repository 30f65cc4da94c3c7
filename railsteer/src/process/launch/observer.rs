//! The launcher's ports: the control topic it publishes, every topic it
//! observes, and the live status line.

use super::*;

/// The launcher's ports: it publishes the control topic and observes every
/// other topic, like any subscriber (it never touches a node's loop).
pub(super) struct Observer {
    pub(super) control: IpcPublisher<LaunchControl>,
    pub(super) control_seq: u64,
    /// Reset requests so far (`railsteer reset`, a remote one through the
    /// bridge), carried in the control topic to the supervisor.
    pub(super) resets: u64,
    pub(super) truth: IpcSubscriber<PlantTruth>,
    pub(super) frames: IpcSubscriber<SensorFrame>,
    pub(super) commands: IpcSubscriber<ControlCommand>,
    pub(super) permits: IpcSubscriber<Permit>,
    pub(super) states: IpcSubscriber<ActuatorState>,
    pub(super) health: Vec<(NodeKind, IpcSubscriber<NodeHealth>)>,
    pub(super) last_truth: Option<PlantTruth>,
    pub(super) last_frame: Option<SensorFrame>,
    pub(super) last_command: Option<ControlCommand>,
    pub(super) last_permit: Option<Permit>,
    pub(super) last_state: Option<ActuatorState>,
    pub(super) last_health: [NodeHealth; 5],
    pub(super) ready: [bool; 5],
    /// Plant time when no plant node publishes it (behind a UDP link): the
    /// time since the run began.
    pub(super) clock_time_ns: Option<u64>,
}

impl Observer {
    pub(super) fn new(ipc: &IpcNode) -> anyhow::Result<Self> {
        Ok(Self {
            control: ipc.publisher(topic::CONTROL)?,
            control_seq: 0,
            resets: 0,
            truth: ipc.subscriber(topic::TRUTH)?,
            frames: ipc.subscriber(topic::FRAME)?,
            commands: ipc.subscriber(topic::COMMAND)?,
            permits: ipc.subscriber(topic::PERMIT)?,
            states: ipc.subscriber(topic::STATE)?,
            health: NodeKind::ALL
                .iter()
                .map(|&k| Ok((k, ipc.subscriber(&topic::health(k))?)))
                .collect::<anyhow::Result<_>>()?,
            last_truth: None,
            last_frame: None,
            last_command: None,
            last_permit: None,
            last_state: None,
            last_health: [NodeHealth::default(); 5],
            ready: [false; 5],
            clock_time_ns: None,
        })
    }

    pub(super) fn publish(&mut self, phase: Phase, ended: u8, now_ns: u64) {
        self.control_seq += 1;
        let t = self.last_truth.unwrap_or_default();
        let _ = self.control.send(&LaunchControl {
            header: Header {
                seq: self.control_seq,
                stamp_ns: now_ns,
                origin_ns: 0,
            },
            phase: phase as u8,
            ended,
            plant_time_ns: self.clock_time_ns.unwrap_or(t.sim_time_ns),
            position_m: t.position_m,
            reset_count: self.resets,
            ..LaunchControl::default()
        });
    }

    /// Takes what arrived; returns the actuator state if a new one came.
    pub(super) fn poll(&mut self) -> Option<ActuatorState> {
        if let Some(t) = self.truth.latest() {
            self.last_truth = Some(t);
            self.ready[NodeKind::Plant as usize] = true;
        }
        if let Some(f) = self.frames.latest() {
            self.last_frame = Some(f);
            self.ready[NodeKind::Sensors as usize] = true;
        }
        if let Some(p) = self.permits.latest() {
            self.last_permit = Some(p);
            self.ready[NodeKind::Supervisor as usize] = true;
        }
        if let Some(c) = self.commands.latest() {
            self.last_command = Some(c);
            self.ready[NodeKind::Controller as usize] = true;
        }
        let state = self.states.latest();
        if let Some(s) = state {
            self.last_state = Some(s);
            self.ready[NodeKind::Actuators as usize] = true;
        }
        for (k, h) in &mut self.health {
            if let Some(v) = h.latest() {
                self.last_health[*k as usize] = v;
            }
        }
        state
    }

    /// The status `railsteer monitor` shows (see [`crate::live`]).
    pub(super) fn live_status(
        &self,
        elapsed_s: f64,
        run: &Path,
        window: &crate::live::Window,
    ) -> crate::live::LiveStatus {
        let f = self.last_frame.unwrap_or_default();
        let mut wheelsets = [crate::live::LiveWheelset::default(); WHEELSETS];
        for (w, x) in wheelsets.iter_mut().enumerate() {
            x.offset_mm = match self.last_truth {
                Some(t) => t.wheelsets[w].lateral_m * 1e3,
                None => 0.5 * (f.offset_a_m[w] + f.offset_b_m[w]) * 1e3,
            };
            x.reference_mm = self
                .last_command
                .map_or(f64::NAN, |c| c.reference_m[w] * 1e3);
            x.force_kn = self.last_state.map_or(0.0, |a| a.force_n[w] * 1e-3);
        }
        let fault = self
            .last_permit
            .filter(|p| p.fault_code != 0)
            .map(|p| crate::live::describe_fault(p.fault_code, p.fault_source));
        crate::live::LiveStatus {
            run: run.display().to_string(),
            elapsed_s,
            plant_time_s: self.last_truth.map(|t| t.sim_time_ns as f64 * 1e-9),
            position_m: self.last_truth.map(|t| t.position_m),
            mode: self
                .last_permit
                .map_or("-", |p| Mode::from_u8(p.mode).name())
                .to_string(),
            fault,
            wheelsets,
            nodes: self
                .health
                .iter()
                .map(|(k, _)| {
                    let h = self.last_health[*k as usize];
                    crate::live::LiveNode {
                        node: k.name().into(),
                        steps: h.steps,
                        deadline_misses: h.deadline_misses,
                        lost_samples: h.lost_samples,
                    }
                })
                .collect(),
            end_to_end: window.latency(),
            clients_dropped: 0,
            ended: None,
        }
    }

    /// The one-line status: elapsed time, position, mode, offsets against
    /// their references, missed deadlines and lost samples of all nodes.
    pub(super) fn status_line(&self, elapsed_s: f64) -> String {
        let mode = self
            .last_permit
            .map_or("-", |p| Mode::from_u8(p.mode).name());
        // The true offsets; behind a UDP link (no plant) the measured ones,
        // the mean of the two channels.
        let f = self.last_frame.unwrap_or_default();
        let y_mm = |w: usize| match self.last_truth {
            Some(t) => t.wheelsets[w].lateral_m * 1e3,
            None => 0.5 * (f.offset_a_m[w] + f.offset_b_m[w]) * 1e3,
        };
        let mut offsets = String::new();
        for w in 0..WHEELSETS {
            let r = self.last_command.map_or(0.0, |c| c.reference_m[w] * 1e3);
            offsets.push_str(&format!(" {:+5.2}/{r:+5.2}", y_mm(w)));
        }
        let misses: u64 = self.last_health.iter().map(|h| h.deadline_misses).sum();
        let lost: u64 = self.last_health.iter().map(|h| h.lost_samples).sum();
        let (place, what) = match self.last_truth {
            Some(t) => (
                format!(
                    "sim {:6.2} s  x {:7.1} m",
                    t.sim_time_ns as f64 * 1e-9,
                    t.position_m
                ),
                "y/yref",
            ),
            None => (
                format!(
                    "run {:6.2} s",
                    self.clock_time_ns.unwrap_or(0) as f64 * 1e-9
                ),
                "measured/ref",
            ),
        };
        format!(
            "t {elapsed_s:6.1} s  {place}  {mode:<7}  {what} mm{offsets}  missed {misses}  lost {lost}"
        )
    }
}
