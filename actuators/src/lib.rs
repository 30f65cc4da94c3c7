//! The actuators of the active steering bogie: the force servo of each
//! actuator with its permit, and the node that runs the four of them over
//! a [`Backend`] (the simulated servos, [`SimBackend`], or an I/O box over
//! UDP, [`udp::UdpBackend`]). The lever linkage that turns a stroke into a
//! wheelset yaw (the paper's Fig. 3 and Eqs. 8-19) is its own crate,
//! [`linkage`], which the plant and the controller use too; it is
//! re-exported here.
//!
//! No clock, and no I/O besides the node's ports and the UDP backend's
//! socket. It refuses to know about the vehicle model beyond the yaw angle
//! of a wheelset relative to its bogie.

pub mod backend;
pub mod driver;
pub mod node;
pub mod udp;

pub use backend::{Backend, Measured, SimBackend};
pub use driver::{ActuatorParams, ForceServo, Withdrawal};
pub use linkage::{Linkage, LinkageParams};
pub use node::{ActuatorsNode, DriverInputs};
