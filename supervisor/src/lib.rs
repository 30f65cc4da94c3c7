//! The fail-safe supervisor. It decides one thing: may each actuator push.
//!
//! It starts passive, arms after a healthy interval of valid data, permits
//! actuation while everything stays right, and on any fault withdraws the
//! permit (for both wheelsets of the bogie concerned, or for the whole car)
//! and latches the fault with its cause until an explicit reset. It is
//! small, deterministic and counts time in ticks of the injected clock.
//!
//! This crate refuses to compute anything about control or the vehicle
//! model: it checks samples against thresholds. Even the command monitor's
//! second computation of every command comes from outside
//! ([`CommandReference`]); the supervisor only compares.

pub mod fault;
pub mod node;
pub mod state;

pub use fault::{Fault, FaultCode};
pub use node::{CommandReference, SupervisorNode};
pub use state::{Inputs, Supervisor, SupervisorParams};
