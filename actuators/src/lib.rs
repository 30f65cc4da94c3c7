//! The actuators of the active steering bogie: the lever linkage that turns
//! an actuator stroke into a wheelset yaw (the paper's Fig. 3 and Eqs. 8-19).
//!
//! Pure computation: no I/O, no clock. It refuses to know about the vehicle
//! model beyond the yaw angle of a wheelset relative to its bogie frame.

pub mod linkage;

pub use linkage::{Linkage, LinkageParams};
