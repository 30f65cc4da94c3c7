//! The sensors of the active bogie, simulated backend: for each wheelset two
//! independent channels (A and B) of its lateral offset from the track
//! centre line, as lasers on the axle boxes that look at the rail heads; a
//! yaw-rate gyro per bogie frame; the vehicle speed. Each measurement has its
//! own bias, white noise (from a seeded generator, so runs are repeatable)
//! and quantisation, and is sampled and held at the sensor's rate.
//!
//! The sensors are the only node that reads `plant/truth`. This crate
//! refuses to know the vehicle model or the track.

pub mod node;
pub mod sim;

pub use node::SensorsNode;
pub use sim::{SensorParams, SimSensors};
