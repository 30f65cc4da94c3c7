//! The control law of the active steering bogie: the pure-rolling reference
//! of the paper's Eq. (7), the curvature estimate it needs (from the bogie's
//! yaw rate over speed, never from the simulator's track), and the discrete
//! PID that turns the offset error into a wheelset yaw torque.
//!
//! Pure computation on sensor values: no I/O, no clock (time comes in as
//! the fixed sample period), no allocation.

pub mod pid;
pub mod reference;

pub use pid::{Pid, PidGains};
pub use reference::{pure_rolling_offset_m, CurvatureEstimator};
