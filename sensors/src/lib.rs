//! The sensors of the active bogie: for each wheelset two independent
//! channels (A and B) of its lateral offset from the track centre line, as
//! lasers on the axle boxes that look at the rail heads; a yaw-rate gyro
//! per bogie frame; the vehicle speed.
//!
//! One node, [`SensorsNode`], over a [`Backend`]:
//! - [`SimBackend`] measures the simulated plant's truth ([`SimSensors`]:
//!   each measurement with its own bias, white noise from a seeded
//!   generator, quantisation, sampled and held at the sensor's rate);
//! - [`udp::UdpBackend`] takes measurements from an I/O box over the I/O
//!   link;
//! - [`replay::ReplayBackend`] plays a recording's frames.
//!
//! The simulated sensors are the only reader of `plant/truth`. This crate
//! refuses to know the vehicle model or the track.

pub mod backend;
pub mod node;
pub mod replay;
pub mod sim;
pub mod udp;

pub use backend::{Backend, SimBackend};
pub use node::SensorsNode;
pub use sim::{SensorParams, SimSensors};
