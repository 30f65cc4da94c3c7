//! The control law of the active steering bogie: the pure-rolling reference
//! of the paper's Eq. (7), the curvature estimate it needs (from the bogie's
//! yaw rate over speed, or from the line's track map by the odometer, never
//! from the simulator's track), and the laws that turn it into a wheelset
//! yaw torque: the paper's PID, the feed-forward PI, and the default
//! two-degree-of-freedom law with its speed-scheduled plant model.
//!
//! The law is pure computation on sensor values: no I/O, no clock (time
//! comes in as the fixed sample period), no allocation. The node in
//! [`node`] is where it meets its ports.

pub mod law;
pub mod map;
pub mod model;
pub mod node;
pub mod pid;
pub mod reference;
pub mod stroke_hold;
pub mod two_dof;

pub use law::{
    ControllerKind, ControllerParams, CurvatureSource, Excitation, SteeringLaw, VehicleDesign,
};
pub use map::{MapPiece, TrackMap};
pub use model::{ModelPoint, SteeringModel, MODEL_SPEEDS};
pub use node::{Commander, Computed, ControllerNode};
pub use pid::{Pid, PidGains};
pub use reference::{pure_rolling_offset_m, CurvatureEstimator};
pub use stroke_hold::{StrokeHold, StrokeHoldParams};
pub use two_dof::{TwoDofLoop, TwoDofParams};
