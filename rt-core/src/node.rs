//! The node abstraction.
//!
//! A node owns its ports (injected at construction) and is stepped by a
//! runtime that hands it the current time. It never reads a clock, never
//! sleeps and never chooses its transport, so the same code runs in
//! simulation mode and in process mode.

/// One step of work, at the time the runtime says.
pub trait Node {
    /// The node's name, as used in reports and process names.
    fn name(&self) -> &'static str;

    /// Does one period's work: read inputs, compute, publish outputs.
    ///
    /// Contract: returns promptly, allocates nothing after start-up, makes no
    /// system call besides its ports.
    fn step(&mut self, now_ns: u64);
}

/// The five node kinds of the process set, in start order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum NodeKind {
    /// The simulated vehicle.
    Plant = 0,
    /// The sensors (simulated from plant truth).
    Sensors = 1,
    /// The fail-safe supervisor.
    Supervisor = 2,
    /// The actuator drivers.
    Actuators = 3,
    /// The steering controller.
    Controller = 4,
}

impl NodeKind {
    /// Every kind, in start order (each depends only on those before it).
    pub const ALL: [NodeKind; 5] = [
        NodeKind::Plant,
        NodeKind::Sensors,
        NodeKind::Supervisor,
        NodeKind::Actuators,
        NodeKind::Controller,
    ];

    /// The kind with index `i` in [`NodeKind::ALL`].
    pub fn from_index(i: usize) -> Option<Self> {
        Self::ALL.get(i).copied()
    }

    /// The lower-case name, as on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            NodeKind::Plant => "plant",
            NodeKind::Sensors => "sensors",
            NodeKind::Supervisor => "supervisor",
            NodeKind::Actuators => "actuators",
            NodeKind::Controller => "controller",
        }
    }

    /// This kind's bit in [`crate::msg::LaunchControl::ended`].
    pub fn bit(self) -> u8 {
        1 << (self as u8)
    }
}
