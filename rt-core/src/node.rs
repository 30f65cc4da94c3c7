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
