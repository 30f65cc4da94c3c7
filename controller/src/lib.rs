//! The control law of the active steering bogie: the pure-rolling reference
//! of the paper's Eq. (7), the curvature estimate it needs (from the bogie's
//! yaw rate over speed, never from the simulator's track), and the discrete
//! PID that turns the offset error into a wheelset yaw torque.
//!
//! The law is pure computation on sensor values: no I/O, no clock (time
//! comes in as the fixed sample period), no allocation. The node in
//! [`node`] is where it meets its ports.

pub mod law;
pub mod map;
pub mod node;
pub mod pid;
pub mod reference;

pub use law::{ControllerKind, ControllerParams, CurvatureSource, SteeringLaw, VehicleDesign};
pub use map::{MapPiece, TrackMap};
pub use node::ControllerNode;
pub use pid::{Pid, PidGains};
pub use reference::{pure_rolling_offset_m, CurvatureEstimator};
