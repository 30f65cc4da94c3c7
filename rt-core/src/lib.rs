//! The ground every railsteer node stands on: the fixed-size message types
//! that cross process boundaries and their topics, the injected [`Clock`],
//! the port traits a node is written against, and the two runtimes that
//! step nodes: the deterministic simulation runtime ([`SimRuntime`], one
//! thread, simulated clock, in-process topics) and the real-time executor
//! of process mode ([`exec`], one node per process, iceoryx2 ports, the
//! monotonic clock).
//!
//! This crate refuses to know any physics or any control law. Nodes read
//! no clock of their own: time comes from the runtime that steps them.

pub mod clock;
pub mod exec;
pub mod ipc;
pub mod json_float;
pub mod msg;
pub mod node;
pub mod param;
pub mod port;
pub mod sim;

pub use clock::{first_order_gain, Clock, ExpGain, SimClock, NS_PER_MS, NS_PER_S};
pub use msg::*;
pub use node::{Node, NodeKind};
pub use port::{local_topic, LocalPublisher, LocalSubscriber, Publisher, Subscriber};
pub use sim::SimRuntime;
