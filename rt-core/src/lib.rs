//! The ground every railsteer node stands on: the fixed-size message types
//! that cross process boundaries, the injected [`Clock`], the port traits a
//! node is written against, and the deterministic simulation runtime.
//!
//! This crate refuses to know any physics, any control law or any transport
//! beyond the in-process one used by simulation mode. It reads no clock of
//! its own: time comes from a [`Clock`] implementation chosen by `main`.

pub mod clock;
pub mod ipc;
pub mod msg;
pub mod node;
pub mod param;
pub mod port;
pub mod sim;

pub use clock::{first_order_gain, Clock, SimClock, NS_PER_MS, NS_PER_S};
pub use msg::*;
pub use node::{Node, NodeKind};
pub use port::{local_topic, LocalPublisher, LocalSubscriber, Publisher, Subscriber};
pub use sim::SimRuntime;
