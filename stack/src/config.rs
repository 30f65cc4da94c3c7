//! The stack's config sections: every field has the project's baseline as
//! its default, unknown keys are errors, and values are checked against
//! their physical range after parsing. The sections' types live with the
//! crates they configure; this assembles them with the run's own.

use plant::irregularity::IrregularitySpec;
use plant::sim::Integrator;
use plant::track::{baseline_segments, SegmentSpec, Track};
use plant::{ContactParams, Variant, VehicleParams};
use rt_core::param::{check_range, ParamError};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use toml::de::DeTable;
use toml::Spanned;

/// The most rows a run records.
pub const MAX_ROWS: f64 = 500_000.0;

/// The sections of [`Config`], as they are spelled in the file.
pub const SECTIONS: [&str; 14] = [
    "run",
    "vehicle",
    "contact",
    "limits",
    "track",
    "sensors",
    "controller",
    "actuators",
    "supervisor",
    "launch",
    "recording",
    "live",
    "bridge",
    "io",
];

/// A config file's text parsed into its tables (each value with its span
/// in `text`), to be deserialised whole or in parts.
pub fn document<'i>(text: &'i str, path: &Path) -> Result<Spanned<DeTable<'i>>, ConfigError> {
    DeTable::parse(text).map_err(|e| ConfigError::Syntax {
        path: path.to_path_buf(),
        message: e.to_string().trim().to_string(),
    })
}

/// The `T` that `doc` (a part of `text`, or all of it) holds; an error
/// names the dotted key and shows the line in `text`.
pub fn from_document<T: serde::de::DeserializeOwned>(
    doc: Spanned<DeTable<'_>>,
    text: &str,
    path: &Path,
) -> Result<T, ConfigError> {
    serde_path_to_error::deserialize(toml::Deserializer::from(doc)).map_err(|e| {
        let key = e.path().to_string();
        let mut inner = e.into_inner();
        inner.set_input(Some(text));
        ConfigError::Parse {
            path: path.to_path_buf(),
            key: if key == "." {
                "(top level)".into()
            } else {
                key
            },
            message: inner.to_string().trim().to_string(),
        }
    })
}

/// The stack's part of the one config file: everything a run of the
/// nodes needs. The app's config (`railsteer::config::Config`) adds the
/// jobs' own sections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct Config {
    /// The scenario: speed, duration, recording.
    pub run: RunConfig,
    /// The car.
    pub vehicle: VehicleParams,
    /// Wheel-rail contact.
    pub contact: ContactParams,
    /// The track-force criteria (Y/Q, ΔQ/Q, ΣY) a run is judged by.
    pub limits: plant::LimitParams,
    /// The track.
    pub track: TrackConfig,
    /// The sensors' error model (active vehicle).
    pub sensors: sensors::SensorParams,
    /// The steering controller (active vehicle).
    pub controller: controller::ControllerParams,
    /// The actuators and their linkage (active vehicle).
    pub actuators: actuators::ActuatorParams,
    /// The fail-safe supervisor (active vehicle).
    pub supervisor: supervisor::SupervisorParams,
    /// Process mode: the launcher and each node's real-time set-up.
    pub launch: LaunchConfig,
    /// Recording every topic of a run to `recording.mcap`.
    pub recording: RecordingConfig,
    /// The live view in Foxglove (`launch --live`, `sim --live`).
    pub live: LiveConfig,
    /// The Zenoh bridge to other computers on the vehicle network
    /// (`railsteer-remote`).
    pub bridge: BridgeConfig,
    /// Process mode: where the sensors and actuators nodes get their
    /// measurements and send their demands (simulated, a UDP I/O link, or a
    /// recording).
    pub io: IoConfig,
}

/// Where process mode's sensors and actuators nodes meet the vehicle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IoBackend {
    /// The plant node's truth, measured by the simulated sensors; the
    /// actuator drivers simulated in the actuators node.
    Sim,
    /// A UDP I/O link (`docs/io-datagram.md`) to a real-time I/O box or to
    /// `railsteer hil-peer`: measurements in, demands out, feedback in.
    Udp,
    /// The sensor frames of a recording, played at their original timing;
    /// plant and actuators simulated as with `sim`.
    Replay,
}

impl IoBackend {
    /// The name used in the config.
    pub fn name(self) -> &'static str {
        match self {
            IoBackend::Sim => "sim",
            IoBackend::Udp => "udp",
            IoBackend::Replay => "replay",
        }
    }
}

/// What is at the other end of a UDP I/O link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IoPeer {
    /// `railsteer launch` starts `railsteer hil-peer` itself, outside the
    /// iceoryx2 set, and takes the physics of the run from it.
    HilPeer,
    /// A real I/O box, or a `railsteer hil-peer` started by hand: the launch
    /// has no plant rows of its own.
    External,
}

/// `[io]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct IoConfig {
    /// `sim`, `udp` or `replay`.
    pub backend: IoBackend,
    /// With `udp`: `hil-peer` or `external`.
    pub peer: IoPeer,
    /// The sensors node's socket: measurements arrive here.
    pub sensors_addr: std::net::SocketAddr,
    /// The actuators node's socket: demands leave from here, feedback
    /// arrives here.
    pub actuators_addr: std::net::SocketAddr,
    /// The box's socket that sends measurements (the only sender the
    /// sensors node accepts).
    pub box_sensors_addr: std::net::SocketAddr,
    /// The box's socket that receives demands and sends feedback (the only
    /// sender the actuators node accepts).
    pub box_actuators_addr: std::net::SocketAddr,
    /// Both ends read the same `CLOCK_MONOTONIC` (one machine): the
    /// datagrams' sample times are then sensor origins, and their age is
    /// checked. `false` for a box with its own clock.
    pub shared_clock: bool,
    /// A datagram sent longer ago than this is dropped (0: no age check;
    /// only with `shared-clock`).
    pub max_age_ms: f64,
    /// `hil-peer` run by hand ends when no demand has come for this long
    /// after demands had started.
    pub peer_quiet_s: f64,
    /// With `replay`: the recording whose sensor frames are played.
    pub replay: PathBuf,
}

impl Default for IoConfig {
    fn default() -> Self {
        let local = |port| std::net::SocketAddr::from(([127, 0, 0, 1], port));
        Self {
            backend: IoBackend::Sim,
            peer: IoPeer::HilPeer,
            sensors_addr: local(47101),
            actuators_addr: local(47102),
            box_sensors_addr: local(47201),
            box_actuators_addr: local(47202),
            shared_clock: true,
            // The supervisor's `frame-timeout-ms`: a measurement older than
            // the supervisor accepts as fresh is as good as none.
            max_age_ms: 15.0,
            peer_quiet_s: 2.0,
            replay: PathBuf::new(),
        }
    }
}

impl IoConfig {
    /// The age limit, ns (0: none).
    pub fn max_age_ns(&self) -> u64 {
        (self.max_age_ms * 1e6) as u64
    }

    fn validate(&self) -> Result<(), ParamError> {
        check_range("io.max-age-ms", self.max_age_ms, 0.0, 1000.0)?;
        check_range("io.peer-quiet-s", self.peer_quiet_s, 0.1, 3600.0)?;
        if !self.shared_clock && self.max_age_ms > 0.0 {
            return Err(ParamError {
                key: "io.max-age-ms".into(),
                value: self.max_age_ms.to_string(),
                expected: "0 with `io.shared-clock = false`: another clock's send times                            cannot be aged"
                    .into(),
            });
        }
        let addrs = [
            ("io.sensors-addr", self.sensors_addr),
            ("io.actuators-addr", self.actuators_addr),
            ("io.box-sensors-addr", self.box_sensors_addr),
            ("io.box-actuators-addr", self.box_actuators_addr),
        ];
        for (i, (key, a)) in addrs.iter().enumerate() {
            if a.port() == 0 {
                return Err(ParamError {
                    key: (*key).into(),
                    value: a.to_string(),
                    expected: "a fixed port (the other end must know it)".into(),
                });
            }
            if let Some((other, _)) = addrs[..i].iter().find(|(_, b)| b == a) {
                return Err(ParamError {
                    key: (*key).into(),
                    value: a.to_string(),
                    expected: format!("another address than `{other}`"),
                });
            }
        }
        if self.backend == IoBackend::Replay && self.replay.as_os_str().is_empty() {
            return Err(ParamError {
                key: "io.replay".into(),
                value: "\"\"".into(),
                expected: "the recording to play (`io.backend = \"replay\"`)".into(),
            });
        }
        Ok(())
    }
}

/// `[recording]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct RecordingConfig {
    /// Record `sim` and `launch` runs (every topic, every sample) to
    /// `recording.mcap` in the run folder.
    pub enabled: bool,
}

impl Default for RecordingConfig {
    fn default() -> Self {
        Self { enabled: true }
    }
}

/// `[live]`: the run served to the Foxglove app over its WebSocket
/// protocol, live (see `tape::live`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct LiveConfig {
    /// Serve every `launch` (and `sim`, played at real time) without
    /// `--live` on the command line.
    pub enabled: bool,
    /// Where the server listens: loopback by default; a vehicle network's
    /// address (or `0.0.0.0`) lets a laptop on it connect. Port 0: any free
    /// port (the run prints the one it got).
    pub address: std::net::SocketAddr,
    /// Messages the server queues per client before it drops that
    /// client's oldest (about 0.2 s of a launch's 5 000 a second at 1024).
    pub backlog: usize,
    /// Samples served per topic and second, at most: 250 shows the 30 Hz
    /// bogie modes and keeps the loopback traffic (whose kernel work
    /// preempts the real-time nodes) at a quarter of every sample's;
    /// 0 serves every sample (1 kHz).
    pub rate_hz: f64,
}

impl Default for LiveConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            address: std::net::SocketAddr::from(([127, 0, 0, 1], 8765)),
            backlog: 1024,
            rate_hz: 250.0,
        }
    }
}

impl LiveConfig {
    fn validate(&self) -> Result<(), ParamError> {
        check_range("live.backlog", self.backlog as f64, 16.0, 1_000_000.0)?;
        check_range("live.rate-hz", self.rate_hz, 0.0, 100_000.0)
    }
}

/// `[bridge]`: a launch's topics published over Zenoh to the other
/// computers of the vehicle network (a diagnostics PC, the ground), by a
/// bridge process (`railsteer-remote bridge`) the launcher feeds from its
/// recorder, off the nodes' paths. Keys: `railsteer/<vehicle-id>/<topic>`
/// (the recording's topic names, decimated to `rate-hz`), `.../status`
/// (the monitor's status, ten times a second), `.../supervisor/log` (each
/// change of mode or fault) and the queryable `.../reset`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// Start the bridge with every launch.
    pub enabled: bool,
    /// The Zenoh endpoint the bridge listens on, `tcp/<ip>:<port>`:
    /// loopback by default; an address other computers reach needs
    /// `users-file` and grants.
    pub listen: String,
    /// This vehicle's name in the keys (letters, digits, `-`, `_`).
    pub vehicle_id: String,
    /// Samples published per topic and second, at most (0: every one).
    pub rate_hz: f64,
    /// Access control: a file of `user:password` lines (Zenoh's user and
    /// password dictionary). Set, only those users connect, and each
    /// receives only what a `[[bridge.grant]]` gives it; empty, nobody is
    /// authenticated and a remote reset is always refused.
    pub users_file: PathBuf,
    /// What each user may do.
    pub grant: Vec<BridgeGrant>,
}

/// `[[bridge.grant]]`: one user's rights on the bridge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub struct BridgeGrant {
    /// A user of `users-file`.
    pub user: String,
    /// The keys it may watch, under `railsteer/<vehicle-id>/`: `status`,
    /// `supervisor/**`, `**` (everything), ...
    #[serde(default)]
    pub watch: Vec<String>,
    /// Whether it may clear the supervisor's latched faults.
    #[serde(default)]
    pub reset: bool,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            listen: "tcp/127.0.0.1:7447".into(),
            vehicle_id: "railsteer".into(),
            rate_hz: 50.0,
            users_file: PathBuf::new(),
            grant: Vec::new(),
        }
    }
}

/// Whether `c` is one chunk of a key: letters, digits, `-` and `_`.
fn is_key_chunk(c: &str) -> bool {
    !c.is_empty()
        && c.chars()
            .all(|x| x.is_ascii_alphanumeric() || x == '-' || x == '_')
}

/// Whether `s` is a key expression of such chunks, or the wildcards `*`
/// and `**`.
fn is_key_expr(s: &str) -> bool {
    !s.is_empty()
        && s.split('/')
            .all(|c| c == "*" || c == "**" || is_key_chunk(c))
}

impl BridgeConfig {
    /// The address in `listen`.
    pub fn listen_addr(&self) -> Option<std::net::SocketAddr> {
        self.listen.strip_prefix("tcp/")?.parse().ok()
    }

    /// Whether access control is configured.
    pub fn has_access_control(&self) -> bool {
        !self.users_file.as_os_str().is_empty()
    }

    /// The keys' common prefix, `railsteer/<vehicle-id>`.
    pub fn key_prefix(&self) -> String {
        format!("railsteer/{}", self.vehicle_id)
    }

    fn validate(&self) -> Result<(), ParamError> {
        let bad = |key: &str, value: &str, expected: &str| ParamError {
            key: key.into(),
            value: value.into(),
            expected: expected.into(),
        };
        let Some(addr) = self.listen_addr() else {
            return Err(bad(
                "bridge.listen",
                &self.listen,
                "a Zenoh TCP endpoint, `tcp/<ip>:<port>` (e.g. `tcp/127.0.0.1:7447`)",
            ));
        };
        if !addr.ip().is_loopback() && !self.has_access_control() {
            return Err(bad(
                "bridge.listen",
                &self.listen,
                "a loopback address, unless `bridge.users-file` and `[[bridge.grant]]` say who may \
                 connect: other computers would see everything and could not be told apart",
            ));
        }
        if !is_key_chunk(&self.vehicle_id) {
            return Err(bad(
                "bridge.vehicle-id",
                &self.vehicle_id,
                "letters, digits, `-` and `_` (it is one chunk of the keys)",
            ));
        }
        check_range("bridge.rate-hz", self.rate_hz, 0.0, 100_000.0)?;
        if !self.grant.is_empty() && !self.has_access_control() {
            return Err(bad(
                "bridge.grant",
                &format!("{} grant(s)", self.grant.len()),
                "`bridge.users-file` set: a grant names a user of that file",
            ));
        }
        for (i, g) in self.grant.iter().enumerate() {
            if g.user.is_empty() || g.user.contains(':') {
                return Err(bad(
                    &format!("bridge.grant[{i}].user"),
                    &g.user,
                    "a user name of `bridge.users-file` (no `:`)",
                ));
            }
            if let Some(k) = g.watch.iter().find(|k| !is_key_expr(k)) {
                return Err(bad(
                    &format!("bridge.grant[{i}].watch"),
                    k,
                    "key expressions under `railsteer/<vehicle-id>/`: chunks of letters, digits, \
                     `-`, `_`, or `*` / `**`, joined by `/`",
                ));
            }
        }
        Ok(())
    }
}

/// Process mode (`railsteer launch`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct LaunchConfig {
    /// Prefix of the run's iceoryx2 services (letters, digits, `_`, `-`);
    /// empty: one is generated per launch, so launches never meet.
    pub prefix: String,
    /// Fail instead of warning when a node's real-time set-up is refused.
    pub require_rt: bool,
    /// Refuse `--faults`: set it in every production config, so no node of
    /// such a run ever applies injected faults.
    pub forbid_fault_injection: bool,
    /// Each node holds `/dev/cpu_dma_latency` at 0 while it runs.
    pub dma_latency: bool,
    /// How long each node may take to come up.
    pub ready_timeout_s: f64,
    /// How long the orderly stop may take before stragglers are killed.
    pub stop_timeout_s: f64,
    /// The controller's deadline: no sensor frame for this long is a missed
    /// deadline (and it checks its other inputs).
    pub controller_deadline_ms: f64,
    /// The actuators step at least this often without a command, so their
    /// ramp-down and permit watchdog run when the controller is silent.
    pub actuators_deadline_ms: f64,
    /// The simulated sensors stop measuring when the plant's truth is older
    /// than this (a dead plant is no world to measure).
    pub sensors_truth_timeout_ms: f64,
    /// Offset of the sensors' period against the plant's.
    pub sensors_phase_us: u64,
    /// Offset of the supervisor's period against the plant's.
    pub supervisor_phase_us: u64,
    /// The plant node.
    #[serde(deserialize_with = "plant_rt")]
    pub plant: rt_core::exec::rt::RtParams,
    /// The sensors node.
    #[serde(deserialize_with = "sensors_rt")]
    pub sensors: rt_core::exec::rt::RtParams,
    /// The supervisor node.
    #[serde(deserialize_with = "supervisor_rt")]
    pub supervisor: rt_core::exec::rt::RtParams,
    /// The actuators node.
    #[serde(deserialize_with = "actuators_rt")]
    pub actuators: rt_core::exec::rt::RtParams,
    /// The controller node.
    #[serde(deserialize_with = "controller_rt")]
    pub controller: rt_core::exec::rt::RtParams,
}

/// `[launch.<node>]`: the keys given, over that node's own defaults.
macro_rules! node_rt {
    ($($name:ident: $field:ident),*) => {$(
        fn $name<'de, D: serde::Deserializer<'de>>(
            d: D,
        ) -> Result<rt_core::exec::rt::RtParams, D::Error> {
            rt_core::exec::rt::RtParams::deserialize_over(d, LaunchConfig::default().$field)
        }
    )*};
}
node_rt!(
    plant_rt: plant,
    sensors_rt: sensors,
    supervisor_rt: supervisor,
    actuators_rt: actuators,
    controller_rt: controller
);

impl Default for LaunchConfig {
    fn default() -> Self {
        use rt_core::exec::rt::RtParams;
        let rt = |priority: u8, cpu: usize| RtParams {
            priority,
            cpus: vec![cpu],
            ..RtParams::default()
        };
        Self {
            prefix: String::new(),
            require_rt: false,
            forbid_fault_injection: false,
            dma_latency: true,
            ready_timeout_s: 20.0,
            stop_timeout_s: 5.0,
            controller_deadline_ms: 5.0,
            actuators_deadline_ms: 1.5,
            sensors_truth_timeout_ms: 20.0,
            sensors_phase_us: 200,
            supervisor_phase_us: 600,
            // The plant (which a vehicle does not have) runs alone on CPU
            // 0; the control nodes share CPU 1, so a stall of one vCPU
            // stops the supervisor together with what it watches (its
            // timeouts count its own steps: such a stall is not silence),
            // and the chain never waits behind a plant step. The
            // supervisor has the highest priority: it is the safety layer.
            plant: rt(70, 0),
            supervisor: rt(85, 1),
            sensors: rt(80, 1),
            controller: rt(80, 1),
            actuators: rt(80, 1),
        }
    }
}

impl LaunchConfig {
    /// The real-time set-up of node `kind`.
    pub fn rt(&self, kind: rt_core::NodeKind) -> &rt_core::exec::rt::RtParams {
        use rt_core::NodeKind::*;
        match kind {
            Plant => &self.plant,
            Sensors => &self.sensors,
            Supervisor => &self.supervisor,
            Actuators => &self.actuators,
            Controller => &self.controller,
        }
    }

    fn validate(&self) -> Result<(), ParamError> {
        if !self
            .prefix
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
            || self.prefix.len() > 40
        {
            return Err(ParamError {
                key: "launch.prefix".into(),
                value: format!("{:?}", self.prefix),
                expected: "at most 40 letters, digits, `_` or `-` (it names files in /dev/shm)"
                    .into(),
            });
        }
        check_range("launch.ready-timeout-s", self.ready_timeout_s, 0.1, 600.0)?;
        check_range("launch.stop-timeout-s", self.stop_timeout_s, 0.1, 600.0)?;
        check_range(
            "launch.controller-deadline-ms",
            self.controller_deadline_ms,
            0.1,
            1000.0,
        )?;
        check_range(
            "launch.actuators-deadline-ms",
            self.actuators_deadline_ms,
            0.1,
            100.0,
        )?;
        check_range(
            "launch.sensors-truth-timeout-ms",
            self.sensors_truth_timeout_ms,
            1.0,
            1000.0,
        )?;
        check_range(
            "launch.sensors-phase-us",
            self.sensors_phase_us as f64,
            0.0,
            999.0,
        )?;
        check_range(
            "launch.supervisor-phase-us",
            self.supervisor_phase_us as f64,
            0.0,
            999.0,
        )?;
        for k in rt_core::NodeKind::ALL {
            self.rt(k).validate(&format!("launch.{}", k.name()))?;
        }
        Ok(())
    }
}

/// The most integration steps per tick `run.substeps` takes (the end of
/// its range).
pub const MAX_SUBSTEPS: u32 = 1000;

/// `run.integrator`: a method, or `auto` ([`Config::integrator`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IntegratorChoice {
    /// Heun's method where it integrates the vehicle at the step, RK4
    /// where only RK4 does.
    #[default]
    Auto,
    /// Heun's method (second order).
    Heun,
    /// The classical fourth-order Runge-Kutta method.
    Rk4,
}

/// The scenario and how it is recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct RunConfig {
    /// Which bogie the car runs on (the `--vehicle` flag overrides it).
    pub vehicle: Variant,
    /// Constant running speed.
    pub speed_kmh: f64,
    /// Simulated duration.
    pub duration_s: f64,
    /// Track position of the car body centre at time zero.
    pub start_position_m: f64,
    /// The analysis window [start, end] of the summary's means; the default
    /// has every wheelset of the baseline run in the circular curve.
    pub window_s: [f64; 2],
    /// The control period (one tick).
    pub tick_us: u64,
    /// Integration steps per tick (one step of 1 ms stays within 0.3 µm of
    /// a 40 times finer RK4 step on the baseline run; lower speeds need
    /// more, and the config check says how many).
    pub substeps: u32,
    /// The method of those steps: `heun` (second order, two derivatives
    /// per step), `rk4` (fourth order, four), or `auto`: Heun's where its
    /// steps pass the config's step check, RK4 where only RK4's do.
    pub integrator: IntegratorChoice,
    /// Interval between recorded rows of the time series.
    pub record_interval_ms: u64,
    /// Seed of the pseudo-random generators (sensor noise and faults).
    pub seed: u64,
    /// Initial lateral offset of each wheelset, front to rear (a disturbance
    /// for stability runs).
    pub initial_lateral_offset_mm: [f64; 4],
    /// The paper's idealised loop (simulation mode only): the actuators'
    /// forces act in the tick whose sample they were computed from, so the
    /// loop has no sample of delay (only the zero-order hold of the tick).
    pub same_tick_actuation: bool,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            vehicle: Variant::Active,
            speed_kmh: 75.0,
            duration_s: 50.0,
            start_position_m: 0.0,
            window_s: [15.0, 40.0],
            tick_us: 1000,
            substeps: 1,
            integrator: IntegratorChoice::Auto,
            record_interval_ms: 10,
            seed: 1,
            initial_lateral_offset_mm: [0.0; 4],
            same_tick_actuation: false,
        }
    }
}

/// The track as a list of segments, `[[track.segment]]` in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct TrackConfig {
    /// The segments in running order.
    pub segment: Vec<SegmentSpec>,
    /// The segments run this many times in a row: a line of laps, for
    /// long runs over alternating curves.
    pub repeat: u32,
    /// Irregular rails (off by default).
    pub irregularities: IrregularitySpec,
}

impl Default for TrackConfig {
    fn default() -> Self {
        Self {
            segment: baseline_segments(),
            repeat: 1,
            irregularities: IrregularitySpec::default(),
        }
    }
}

impl TrackConfig {
    /// The segments in running order, repeats included.
    pub fn segments(&self) -> Vec<SegmentSpec> {
        let n = self.repeat.max(1) as usize;
        self.segment
            .iter()
            .cycle()
            .take(n * self.segment.len())
            .cloned()
            .collect()
    }
}

/// Why a configuration could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read {what} {path}: {error}")]
    Read {
        /// What the file was to be (`config file`, `fault plan`).
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// What the OS said.
        error: std::io::Error,
    },
    /// The file is not valid TOML.
    #[error("{path}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// What was wrong, with the line.
        message: String,
    },
    /// A key is unknown or its value of the wrong type.
    #[error("{path}: `{key}`: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The dotted key where parsing failed.
        key: String,
        /// What was wrong.
        message: String,
    },
    /// A value is outside its physical range.
    #[error("{path}: {error}")]
    Range {
        /// The file (or `<defaults>`).
        path: PathBuf,
        /// The key, the value and the range.
        error: ParamError,
    },
    /// The track segments do not form a track.
    #[error("{path}: {message}")]
    Track {
        /// The file (or `<defaults>`).
        path: PathBuf,
        /// What was wrong.
        message: String,
    },
}

impl Config {
    /// Reads, parses and validates a config file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|error| ConfigError::Read {
            what: "config file",
            path: path.to_path_buf(),
            error,
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates config text; `path` only names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ConfigError> {
        let cfg: Config = from_document(document(text, path)?, text, path)?;
        cfg.validate(path)?;
        Ok(cfg)
    }

    /// The built-in defaults (the baseline run), validated.
    pub fn baseline() -> Self {
        let cfg = Self::default();
        cfg.validate(Path::new("<defaults>"))
            .expect("the built-in defaults are valid");
        cfg
    }

    /// Checks every value against its range.
    pub fn validate(&self, path: &Path) -> Result<(), ConfigError> {
        let range = |error| ConfigError::Range {
            path: path.to_path_buf(),
            error,
        };
        self.vehicle.validate("vehicle").map_err(range)?;
        self.contact.validate("contact").map_err(range)?;
        self.limits.validate("limits").map_err(range)?;
        self.sensors.validate("sensors").map_err(range)?;
        self.controller.validate("controller").map_err(range)?;
        self.actuators.validate("actuators").map_err(range)?;
        self.supervisor.validate("supervisor").map_err(range)?;
        self.launch.validate().map_err(range)?;
        self.io.validate().map_err(range)?;
        self.live.validate().map_err(range)?;
        self.bridge.validate().map_err(range)?;
        if self.supervisor.end_stop_stroke_m >= self.actuators.linkage.stroke_limit_m {
            return Err(range(ParamError {
                key: "supervisor.end-stop-stroke-m".into(),
                value: self.supervisor.end_stop_stroke_m.to_string(),
                expected: format!(
                    "less than `actuators.linkage.stroke-limit-m` ({}): the actuator stops there",
                    self.actuators.linkage.stroke_limit_m
                ),
            }));
        }
        if self.supervisor.saturated_force_n > self.actuators.force_limit_n {
            return Err(range(ParamError {
                key: "supervisor.saturated-force-n".into(),
                value: self.supervisor.saturated_force_n.to_string(),
                expected: format!(
                    "at most `actuators.force-limit-n` ({}): no demand goes beyond it, so the \
                     saturation check would never fire",
                    self.actuators.force_limit_n
                ),
            }));
        }
        let r = &self.run;
        check_range("run.speed-kmh", r.speed_kmh, 1.0, 500.0).map_err(range)?;
        check_range("run.duration-s", r.duration_s, 0.01, 86_400.0).map_err(range)?;
        check_range("run.start-position-m", r.start_position_m, -1e6, 1e6).map_err(range)?;
        check_range("run.window-s[0]", r.window_s[0], 0.0, r.duration_s).map_err(range)?;
        check_range(
            "run.window-s[1]",
            r.window_s[1],
            r.window_s[0],
            r.duration_s,
        )
        .map_err(range)?;
        check_range("run.tick-us", r.tick_us as f64, 100.0, 10_000.0).map_err(range)?;
        check_range("run.substeps", r.substeps as f64, 1.0, MAX_SUBSTEPS as f64).map_err(range)?;
        check_range(
            "run.record-interval-ms",
            r.record_interval_ms as f64,
            1.0,
            10_000.0,
        )
        .map_err(range)?;
        if !(r.record_interval_ms * 1000).is_multiple_of(r.tick_us) {
            return Err(range(ParamError {
                key: "run.record-interval-ms".into(),
                value: r.record_interval_ms.to_string(),
                expected: format!("a whole number of ticks of {} us", r.tick_us),
            }));
        }
        // The summary's means are over the rows recorded in the window: a
        // window shorter than the record interval may hold none.
        let interval_s = r.record_interval_ms as f64 * 1e-3;
        if r.window_s[1] - r.window_s[0] < interval_s {
            return Err(range(ParamError {
                key: "run.window-s".into(),
                value: format!("[{}, {}]", r.window_s[0], r.window_s[1]),
                expected: format!(
                    "a window at least `run.record-interval-ms` ({} ms) long, so that it holds \
                     a recorded row",
                    r.record_interval_ms
                ),
            }));
        }
        // The time series lives in memory until the run ends (about 0.6 kB
        // a row, twice that as CSV text): bound it.
        let rows = r.duration_s * 1e3 / r.record_interval_ms as f64;
        if rows > MAX_ROWS {
            let need_ms = (r.duration_s * 1e3 / MAX_ROWS).ceil();
            return Err(range(ParamError {
                key: "run.record-interval-ms".into(),
                value: r.record_interval_ms.to_string(),
                expected: format!(
                    "at least {need_ms} for a {} s run: at most {MAX_ROWS} rows are recorded",
                    r.duration_s
                ),
            }));
        }
        for (i, y) in r.initial_lateral_offset_mm.iter().enumerate() {
            check_range(
                &format!("run.initial-lateral-offset-mm[{i}]"),
                *y,
                -20.0,
                20.0,
            )
            .map_err(range)?;
        }
        if self.track.segment.is_empty() {
            return Err(ConfigError::Track {
                path: path.to_path_buf(),
                message: "`track.segment` is empty: give at least one segment".into(),
            });
        }
        check_range("track.repeat", f64::from(self.track.repeat), 1.0, 10_000.0).map_err(range)?;
        Track::new(&self.track.segments()).map_err(|e| ConfigError::Track {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        self.track
            .irregularities
            .validate("track.irregularities")
            .map_err(range)?;
        self.integrator().map_err(range)?;
        Ok(())
    }

    /// The method the plant steps with: `run.integrator`, or for `auto`
    /// Heun's method where its steps pass the checks below at
    /// `run.substeps` and RK4 where only RK4's do (at the same substeps
    /// Heun's costs half). An error names the key to change and what it
    /// needs (for `auto`, RK4's need: the fewest substeps).
    pub fn integrator(&self) -> Result<Integrator, ParamError> {
        match self.run.integrator {
            IntegratorChoice::Heun => self.step_check(Integrator::Heun).map(|()| Integrator::Heun),
            IntegratorChoice::Rk4 => self.step_check(Integrator::Rk4).map(|()| Integrator::Rk4),
            IntegratorChoice::Auto => self
                .step_check(Integrator::Heun)
                .map(|()| Integrator::Heun)
                .or_else(|_| self.step_check(Integrator::Rk4).map(|()| Integrator::Rk4)),
        }
    }

    /// The method the plant steps with, without the check: the one named,
    /// or for `auto` [`Config::integrator`]'s choice (RK4, which holds the
    /// most, for a config built past the check that neither integrates).
    pub fn plant_integrator(&self) -> Integrator {
        match self.run.integrator {
            IntegratorChoice::Heun => Integrator::Heun,
            IntegratorChoice::Rk4 => Integrator::Rk4,
            IntegratorChoice::Auto => self.integrator().unwrap_or(Integrator::Rk4),
        }
    }

    /// Whether `method` at `run.tick-us` / `run.substeps` integrates the
    /// vehicle: every decaying mode of the linearised vehicle, the flange's
    /// spring and the steering's yaw springs.
    fn step_check(&self, method: Integrator) -> Result<(), ParamError> {
        let r = &self.run;
        // Every decaying mode of the linearised vehicle must still decay in
        // the integrator's steps, with a margin (the stiffest is usually a
        // wheelset's creep damping, 2 f22 / (m V), which grows as the speed
        // falls; a stiff damper on a light body is another).
        let h = r.tick_us as f64 * 1e-6 / r.substeps as f64;
        for variant in [Variant::Conventional, Variant::Active] {
            let vehicle =
                plant::Vehicle::new(&self.vehicle, &self.contact, variant, r.speed_kmh / 3.6);
            let eig = plant::stability::decaying_eigenvalues(&vehicle);
            let stiffest = |h: f64| {
                eig.iter()
                    .copied()
                    .filter(|&l| !plant::stability::step_integrates(method, l, h))
                    .max_by(|a, b| a.norm().total_cmp(&b.norm()))
            };
            let Some(l) = stiffest(h) else {
                continue;
            };
            let mode = plant::stability::describe(&vehicle, l);
            let motion = if mode.damping_ratio < 0.99 {
                format!(
                    "mode at {:.1} Hz ({:.2} % damping, mostly {})",
                    mode.frequency_hz,
                    100.0 * mode.damping_ratio,
                    mode.dominant_dof
                )
            } else {
                format!(
                    "mode that decays at {:.0}/s (mostly {})",
                    -l.re, mode.dominant_dof
                )
            };
            let what = format!(
                "the {} vehicle's {motion} would grow in the integrator's steps of {} µs",
                variant.name(),
                h * 1e6
            );
            let tick = r.tick_us as f64 * 1e-6;
            let (m, kmh) = (method.name(), r.speed_kmh);
            let expected = match (r.substeps + 1..=MAX_SUBSTEPS)
                .find(|&n| stiffest(tick / f64::from(n)).is_none())
            {
                Some(need) => format!("at least {need} with `{m}` at {kmh} km/h: {what}"),
                None => format!(
                    "more than {MAX_SUBSTEPS} with `{m}` at {kmh} km/h, the most there are: \
                     {what}; the vehicle's parameters make it stiffer than the step can follow"
                ),
            };
            return Err(ParamError {
                key: "run.substeps".into(),
                value: r.substeps.to_string(),
                expected,
            });
        }
        // The same for the stiffest spring on a wheelset's yaw: an end
        // stop, or the locked mechanism of a jam. While one acts the plant
        // steps with RK4 whatever `run.integrator` is (see
        // `plant::sim::Plant::step`): with saturated creep nothing may damp
        // its mode, and Heun's method lets an undamped mode grow.
        let l = &self.actuators.linkage;
        for (key, k) in [
            (
                "actuators.linkage.end-stop-yaw-stiffness-n-m-per-rad",
                l.end_stop_yaw_stiffness_n_m_per_rad,
            ),
            (
                "actuators.linkage.locked-yaw-stiffness-n-m-per-rad",
                l.locked_yaw_stiffness_n_m_per_rad,
            ),
        ] {
            let inertia = self.vehicle.wheelset_yaw_inertia_kg_m2;
            let fits = |k: f64| {
                plant::stability::oscillator_integrates(Integrator::Rk4, inertia, 0.0, k, h)
            };
            if !fits(k) {
                let max = plant::stability::largest_that_holds(k, fits);
                return Err(ParamError {
                    key: key.into(),
                    value: format!("{k:e}"),
                    expected: format!(
                        "at most {max:.3e} at a step of {} µs (more `run.substeps` allow more): \
                         the integrator would be unstable",
                        h * 1e6
                    ),
                });
            }
        }
        // And the flange contact's spring and damper on a wheelset's
        // lateral mass.
        let (m, k, c) = (
            self.vehicle.wheelset_mass_kg,
            self.contact.flange_stiffness_n_per_m,
            self.contact.flange_damping_n_s_per_m,
        );
        let fits = |c: f64, k: f64| plant::stability::oscillator_integrates(method, m, c, k, h);
        if !fits(c, k) {
            let (key, value, max) = if fits(c, 0.0) {
                let max = plant::stability::largest_that_holds(k, |k| fits(c, k));
                ("contact.flange-stiffness-n-per-m", k, max)
            } else {
                let max = plant::stability::largest_that_holds(c, |c| fits(c, 0.0));
                ("contact.flange-damping-n-s-per-m", c, max)
            };
            return Err(ParamError {
                key: key.into(),
                value: format!("{value:e}"),
                expected: format!(
                    "at most {max:.3e} on a wheelset of {m} kg at a step of {} µs with `{}` \
                     (more `run.substeps` allow more): the integrator would be unstable in \
                     flange contact",
                    h * 1e6,
                    method.name()
                ),
            });
        }
        Ok(())
    }

    /// The configuration as TOML, loadable with `--config`.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a config always serialises")
    }

    /// The track the segments describe.
    pub fn build_track(&self) -> Track {
        Track::new(&self.track.segments())
            .and_then(|t| t.with_irregularities(&self.track.irregularities))
            .expect("validated")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Config, ConfigError> {
        Config::parse(text, Path::new("test.toml"))
    }

    #[test]
    fn the_sections_are_the_configs_fields() {
        let table = toml::Table::try_from(Config::baseline()).unwrap();
        let mut keys: Vec<&str> = table.keys().map(String::as_str).collect();
        let mut sections = SECTIONS.to_vec();
        keys.sort_unstable();
        sections.sort_unstable();
        assert_eq!(keys, sections);
    }

    #[test]
    fn empty_file_is_the_baseline_and_round_trips() {
        let cfg = parse("").unwrap();
        assert_eq!(cfg, Config::baseline());
        assert_eq!(parse(&cfg.to_toml()).unwrap(), cfg);
    }

    /// Regression: a partial `[controller.feedforward]` table used to take
    /// the keys it left out from the paper's gains, so setting only `i`
    /// silently gave the feed-forward law the paper's D of 4.3e6 (and an
    /// unstable loop).
    #[test]
    fn a_partial_feedforward_table_keeps_that_laws_own_defaults() {
        let cfg = parse(
            "[controller.feedforward]
i = 1e7
",
        )
        .unwrap();
        let g = &cfg.controller.feedforward;
        assert_eq!((g.p, g.i, g.d), (1e7, 1e7, 0.0));
        assert_eq!(cfg.controller.paper, controller::PidGains::default());
        let e = parse(
            "[controller.feedforward]
q = 1
",
        )
        .unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("controller.feedforward") && msg.contains("q"),
            "{msg}"
        );
    }

    /// Regression: a partial `[launch.supervisor]` table used to reset the
    /// keys it left out to a generic node's (priority 80, no pinning):
    /// `mlockall = false` alone took the safety layer's rank over the nodes
    /// it watches (85) and its CPU.
    #[test]
    fn a_partial_node_table_keeps_that_nodes_own_set_up() {
        let cfg = parse("[launch.supervisor]\nmlockall = false\n[launch.plant]\npriority = 60\n")
            .unwrap();
        let (sup, plant) = (&cfg.launch.supervisor, &cfg.launch.plant);
        assert_eq!(
            (sup.priority, sup.cpus.as_slice(), sup.mlockall),
            (85, &[1][..], false)
        );
        assert_eq!((plant.priority, plant.cpus.as_slice()), (60, &[0][..]));
        let e = parse("[launch.plant]\nprio = 60\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("launch.plant") && e.contains("prio"), "{e}");
    }

    #[test]
    fn unknown_key_is_named_with_its_table() {
        let e = parse("[vehicle.primary]\nlateral-stiffnes-n-per-m = 1\n").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("vehicle.primary"), "{msg}");
        assert!(msg.contains("lateral-stiffnes-n-per-m"), "{msg}");
    }

    #[test]
    fn wrong_type_is_named_with_its_key() {
        let e = parse("[run]\nspeed-kmh = \"fast\"\n").unwrap_err();
        assert!(e.to_string().contains("run.speed-kmh"), "{e}");
    }

    #[test]
    fn out_of_range_is_named_with_its_key() {
        let e = parse("[contact]\nfriction-coefficient = 3.0\n").unwrap_err();
        assert!(
            e.to_string().contains("contact.friction-coefficient"),
            "{e}"
        );
        let e = parse("[run]\nwindow-s = [10.0, 60.0]\n").unwrap_err();
        assert!(e.to_string().contains("run.window-s[1]"), "{e}");
    }

    #[test]
    fn irregularities_and_repeats_are_checked_by_key() {
        let e = parse("[track.irregularities]\nenabled = true\nspectrum = \"erri-medium\"\n")
            .unwrap_err();
        assert!(
            e.to_string().contains("track.irregularities.spectrum"),
            "{e}"
        );
        let e = parse("[track.irregularities]\nmin-wavelength = 3\n").unwrap_err();
        assert!(e.to_string().contains("min-wavelength"), "{e}");
        let e = parse("[track.irregularities]\nmin-wavelength-m = 90\n").unwrap_err();
        assert!(
            e.to_string()
                .contains("track.irregularities.max-wavelength-m"),
            "{e}"
        );
        let e = parse("[track]\nrepeat = 0\n").unwrap_err();
        assert!(e.to_string().contains("track.repeat"), "{e}");
        // Two laps of the baseline: twice its length, and the irregular
        // rails cover the whole of it.
        let cfg = parse("[track]\nrepeat = 2\n[track.irregularities]\nenabled = true\n").unwrap();
        let t = cfg.build_track();
        assert_eq!(t.length_m(), 2.0 * 1130.0);
        assert!(t.at(1700.0).rail.alignment_m != 0.0);
    }

    #[test]
    fn a_bad_segment_is_named_by_index() {
        let e = parse("[[track.segment]]\nkind = \"curve\"\nlength-m = 10\nradius-m = 2\ncant-mm = 0\ndirection = \"left\"\n")
            .unwrap_err();
        assert!(e.to_string().contains("track.segment[0].radius-m"), "{e}");
    }

    #[test]
    fn a_run_too_long_for_its_record_interval_is_refused_before_it_allocates() {
        let e = parse("[run]\nduration-s = 86400.0\nrecord-interval-ms = 1\n").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("run.record-interval-ms") && msg.contains("at least 173"),
            "{msg}"
        );
    }

    /// The substeps an error asks for ("at least N").
    fn asked_substeps(msg: &str) -> u32 {
        let at = msg
            .find("at least ")
            .expect("the error asks for more substeps")
            + 9;
        let digits: String = msg[at..].chars().take_while(char::is_ascii_digit).collect();
        digits.parse().expect("a count of substeps")
    }

    #[test]
    fn a_jam_stiffer_than_the_step_can_integrate_is_refused() {
        let e = parse("[actuators.linkage]\nlocked-yaw-stiffness-n-m-per-rad = 9e9\n").unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("actuators.linkage.locked-yaw-stiffness-n-m-per-rad"),
            "{m}"
        );
        assert!(m.contains("run.substeps"), "{m}");
        // More substeps make it fine.
        parse("[run]\nsubsteps = 4\n[actuators.linkage]\nlocked-yaw-stiffness-n-m-per-rad = 9e9\n")
            .unwrap();
    }

    #[test]
    fn auto_takes_heuns_method_where_it_integrates_and_rk4_where_only_rk4_does() {
        assert_eq!(parse("").unwrap().integrator().unwrap(), Integrator::Heun);
        // A flange 120 times the default's stiffness on a heavy wheelset at
        // 20 km/h: Heun's method keeps the flange's slight damping only
        // from 11 substeps on, RK4 from 2.
        let stiff =
            "[vehicle]\nwheelset-mass-kg = 2495.0\n[contact]\nflange-stiffness-n-per-m = 3.6e9\n";
        let at = |n: u32, method: &str| {
            parse(&format!(
                "[run]\nspeed-kmh = 19.7\nsubsteps = {n}\nintegrator = \"{method}\"\n{stiff}"
            ))
        };
        assert_eq!(
            at(2, "auto").unwrap().integrator().unwrap(),
            Integrator::Rk4
        );
        assert_eq!(
            at(11, "auto").unwrap().integrator().unwrap(),
            Integrator::Heun
        );
        at(10, "heun").unwrap_err();
        at(11, "heun").unwrap();
        // Where neither integrates, the error asks for RK4's fewest.
        let m = at(1, "auto").unwrap_err().to_string();
        assert!(m.contains("with `rk4`") && asked_substeps(&m) == 2, "{m}");
    }

    /// No number of the config takes NaN: every numeric key, alone or in
    /// an array, refuses it with an error that names it (a NaN threshold
    /// switches its check off, a NaN parameter poisons the run).
    #[test]
    fn every_numeric_key_refuses_nan_and_names_itself() {
        let text = Config::baseline().to_toml();
        let lines: Vec<&str> = text.lines().collect();
        let mut tried = 0;
        for (i, line) in lines.iter().enumerate() {
            let Some((key, value)) = line.split_once(" = ") else {
                continue;
            };
            let numbers = value.trim_matches(|c| c == '[' || c == ']');
            if numbers.is_empty() || numbers.split(", ").any(|n| n.parse::<f64>().is_err()) {
                continue;
            }
            let nan = if value.starts_with('[') {
                let n = numbers.split(", ").count();
                format!("[{}]", vec!["nan"; n].join(", "))
            } else {
                "nan".into()
            };
            let mut edited = lines.clone();
            let new = format!("{key} = {nan}");
            edited[i] = &new;
            let Err(e) = parse(&edited.join("\n")) else {
                panic!("`{new}` (line {}) was accepted", i + 1);
            };
            assert!(e.to_string().contains(key), "{new} (line {}): {e}", i + 1);
            tried += 1;
        }
        // 194 today: the loop must have found the config's numbers.
        assert!(tried > 100, "only {tried} numeric keys found");
    }

    /// A threshold that no comparison can pass (NaN) or that nothing can
    /// reach would switch its supervisor check off without a word.
    #[test]
    fn supervisor_thresholds_that_would_switch_a_check_off_are_refused() {
        for (toml, key) in [
            ("end-stop-stroke-m = nan", "supervisor.end-stop-stroke-m"),
            (
                "end-stop-stroke-m = -0.0295",
                "supervisor.end-stop-stroke-m",
            ),
            ("saturated-force-n = nan", "supervisor.saturated-force-n"),
            (
                "saturated-force-n = -15500.0",
                "supervisor.saturated-force-n",
            ),
            (
                "saturated-force-n = 25000.0",
                "supervisor.saturated-force-n",
            ),
        ] {
            let e = parse(&format!("[supervisor]\n{toml}\n")).unwrap_err();
            assert!(e.to_string().contains(key), "{toml}: {e}");
        }
        // Up to the actuators' force limit is fine.
        parse("[supervisor]\nsaturated-force-n = 20000.0\n").unwrap();
    }

    #[test]
    fn too_few_substeps_for_the_speed_are_refused() {
        // The creep damping of a wheelset's lateral motion, 2 f22 / (m V):
        // 20723/s at 2 km/h, against a real-axis limit of 2 (Heun) and 2.785
        // (RK4) on 1.39 times the step.
        for (integrator, need) in [("heun", 15), ("rk4", 11)] {
            let run = |n: u32| {
                format!("[run]\nintegrator = \"{integrator}\"\nspeed-kmh = 2.0\nsubsteps = {n}\n")
            };
            let m = parse(&run(1)).unwrap_err().to_string();
            assert!(m.contains("run.substeps"), "{m}");
            assert_eq!(asked_substeps(&m), need, "{m}");
            assert!(m.contains("wheelset") && m.contains("lateral"), "{m}");
            parse(&run(need)).unwrap();
            parse(&run(need - 1)).unwrap_err();
        }
    }

    /// Whether the vehicle's parameters fit the step is the plant's own
    /// question: with the substeps the check asks for, a stiff damper's run
    /// stays finite; with one fewer (the config built past the check) the
    /// state grows without bound.
    #[test]
    fn the_substeps_the_step_check_asks_for_are_what_the_plant_needs() {
        for (integrator, text, need, mode) in [
            // A primary yaw damper of 1e6 N s/m: 2 c b1² on a wheelset's yaw.
            // At 7e5 N s/m for Heun's method, whose margin alone would
            // refuse one fewer step at 1e6.
            (
                "heun",
                "[vehicle.primary]\nlongitudinal-damping-n-s-per-m = 7e5\n",
                2,
                "decays at 2534/s (mostly wheelset",
            ),
            (
                "rk4",
                "[vehicle.primary]\nlongitudinal-damping-n-s-per-m = 1e6\n",
                2,
                "decays at 3468/s (mostly wheelset",
            ),
            // A bogie of 3 kg m² on its primary yaw springs: 624 Hz, with
            // almost no damping. (Heun's method asks 78 steps for it, where
            // the margin on so slight a damping decides, not the plant.)
            (
                "rk4",
                "[vehicle]\nbogie-yaw-inertia-kg-m2 = 3.0\n",
                2,
                "624.4 Hz",
            ),
        ] {
            let head = format!("[run]\nintegrator = \"{integrator}\"\n");
            let m = parse(&format!("{head}{text}")).unwrap_err().to_string();
            assert!(m.contains("run.substeps"), "{m}");
            assert_eq!(asked_substeps(&m), need, "{integrator}: {m}");
            assert!(m.contains(mode), "{m}");
            let ok = parse(&format!(
                "{head}substeps = {need}\ninitial-lateral-offset-mm = [1.0, 0.0, 0.0, 0.0]\n{text}"
            ))
            .unwrap();
            let mut short = ok.clone();
            short.run.substeps = need - 1;
            let finite = |cfg: &Config| {
                let mut p = crate::parts::build_plant(cfg, Variant::Conventional);
                for _ in 0..2000 {
                    p.step(&[0.0; 4]);
                }
                p.state().iter().all(|v| v.is_finite() && v.abs() < 1.0)
            };
            assert!(finite(&ok), "{integrator}, {text} at {need} substeps");
            assert!(
                !finite(&short),
                "{integrator}, {text} at {} substeps",
                need - 1
            );
        }
    }

    /// A flange spring or damper that the step cannot follow once the
    /// wheel touches is refused by its key (the straight-track modes do
    /// not see it), and more substeps make it fine.
    #[test]
    fn a_flange_contact_stiffer_than_the_step_can_integrate_is_refused() {
        // Heun's method asks more substeps: the flange's mode must keep
        // nine tenths of its damping in its steps, not only decay.
        for (integrator, fix) in [("heun", 16), ("rk4", 8), ("auto", 8)] {
            for (text, key) in [
                (
                    "[contact]\nflange-stiffness-n-per-m = 1e10\nflange-damping-n-s-per-m = 1e5\n",
                    "contact.flange-stiffness-n-per-m",
                ),
                (
                    "[contact]\nflange-damping-n-s-per-m = 5e6\n",
                    "contact.flange-damping-n-s-per-m",
                ),
            ] {
                let head = format!("[run]\nintegrator = \"{integrator}\"\n");
                let m = parse(&format!("{head}{text}")).unwrap_err().to_string();
                assert!(m.contains(key) && m.contains("flange contact"), "{m}");
                parse(&format!("{head}substeps = {fix}\n{text}")).unwrap();
            }
        }
    }

    /// The summary's means need a recorded row in the window.
    #[test]
    fn a_window_shorter_than_the_record_interval_is_refused() {
        let e = parse("[run]\nwindow-s = [20.0, 20.005]\n").unwrap_err();
        assert!(e.to_string().contains("run.window-s"), "{e}");
        parse("[run]\nwindow-s = [20.0, 20.01]\n").unwrap();
    }
}
