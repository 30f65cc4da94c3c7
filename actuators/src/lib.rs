//! The actuators of the active steering bogie: the force servo of each
//! actuator with its permit, and the node that runs the four of them. The
//! lever linkage that turns a stroke into a wheelset yaw (the paper's Fig. 3
//! and Eqs. 8-19) is its own crate, [`linkage`], which the plant and the
//! controller use too; it is re-exported here.
//!
//! No I/O and no clock outside the node's ports. It refuses to know about the
//! vehicle model beyond the yaw angle of a wheelset relative to its bogie.

pub mod driver;
pub mod node;

pub use driver::{ActuatorParams, ForceServo};
pub use linkage::{Linkage, LinkageParams};
pub use node::{ActuatorsNode, DriverInputs};
