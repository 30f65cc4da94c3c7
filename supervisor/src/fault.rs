//! Fault codes: what went wrong, and where.

use serde::{Deserialize, Serialize};

/// The kind of fault. The numeric value travels in `Permit::fault_code`;
/// codes are stable, so reports from different versions compare.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
#[repr(u16)]
pub enum FaultCode {
    /// Freshness: no new sensor frame within its deadline.
    SensorFrameStale = 1,
    /// Freshness: no new controller command within its deadline while active.
    CommandStale = 2,
    /// Freshness: no new actuator state within its deadline.
    ActuatorStateStale = 3,
    /// Liveness: sequence numbers jumped (samples lost).
    SequenceGap = 4,
    /// Liveness: a node's process is gone.
    NodeDead = 5,
    /// Plausibility: a NaN or infinite value, or a validity bit cleared.
    NonFinite = 10,
    /// Plausibility: a lateral offset beyond the flangeway clearance.
    OffsetBeyondFlangeway = 11,
    /// Plausibility: channels A and B of one wheelset disagree.
    ChannelDisagreement = 12,
    /// Plausibility: an offset changed faster than a wheelset can move.
    RateImplausible = 13,
    /// Plausibility: a channel did not change for too long.
    ChannelStuck = 14,
    /// Plausibility: a gyro's yaw rate does not fit the speed and the other
    /// bogie.
    GyroInconsistent = 15,
    /// Plausibility: the curvature the controller steers by (from the
    /// track map) does not fit the bogies' yaw rates over speed: the map or
    /// the odometer is wrong.
    CurvatureDisagreement = 16,
    /// Consistency: an actuator's force does not follow its command.
    ActuatorNotFollowing = 20,
    /// Consistency: the controller at its output limit for too long.
    ControllerSaturated = 21,
    /// Consistency: an actuator at its stroke end stop.
    ActuatorEndStop = 22,
    /// Consistency: an actuator's force changed but its stroke did not
    /// move (a jammed rod or linkage).
    StrokeNotFollowing = 23,
    /// Consistency: a command changed by more in one sample than any
    /// healthy law does (an output inverted under load).
    CommandJump = 24,
    /// Consistency: a command swings at the bogie modes' frequencies (a
    /// limit cycle of the controller).
    CommandOscillating = 25,
    /// Consistency: a command differs from the command monitor's second
    /// computation of it from the same inputs.
    CommandDisagreement = 26,
}

impl FaultCode {
    /// Every code.
    pub const ALL: [FaultCode; 19] = [
        FaultCode::SensorFrameStale,
        FaultCode::CommandStale,
        FaultCode::ActuatorStateStale,
        FaultCode::SequenceGap,
        FaultCode::NodeDead,
        FaultCode::NonFinite,
        FaultCode::OffsetBeyondFlangeway,
        FaultCode::ChannelDisagreement,
        FaultCode::RateImplausible,
        FaultCode::ChannelStuck,
        FaultCode::GyroInconsistent,
        FaultCode::CurvatureDisagreement,
        FaultCode::ActuatorNotFollowing,
        FaultCode::ControllerSaturated,
        FaultCode::ActuatorEndStop,
        FaultCode::StrokeNotFollowing,
        FaultCode::CommandJump,
        FaultCode::CommandOscillating,
        FaultCode::CommandDisagreement,
    ];

    /// The code of a `Permit::fault_code` value.
    pub fn from_u16(v: u16) -> Option<Self> {
        Self::ALL.into_iter().find(|c| *c as u16 == v)
    }

    /// The kebab-case name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            FaultCode::SensorFrameStale => "sensor-frame-stale",
            FaultCode::CommandStale => "command-stale",
            FaultCode::ActuatorStateStale => "actuator-state-stale",
            FaultCode::SequenceGap => "sequence-gap",
            FaultCode::NodeDead => "node-dead",
            FaultCode::NonFinite => "non-finite",
            FaultCode::OffsetBeyondFlangeway => "offset-beyond-flangeway",
            FaultCode::ChannelDisagreement => "channel-disagreement",
            FaultCode::RateImplausible => "rate-implausible",
            FaultCode::ChannelStuck => "channel-stuck",
            FaultCode::GyroInconsistent => "gyro-inconsistent",
            FaultCode::CurvatureDisagreement => "curvature-disagreement",
            FaultCode::ActuatorNotFollowing => "actuator-not-following",
            FaultCode::ControllerSaturated => "controller-saturated",
            FaultCode::ActuatorEndStop => "actuator-end-stop",
            FaultCode::StrokeNotFollowing => "stroke-not-following",
            FaultCode::CommandJump => "command-jump",
            FaultCode::CommandOscillating => "command-oscillating",
            FaultCode::CommandDisagreement => "command-disagreement",
        }
    }
}

/// Where a fault was found: `Permit::fault_source` carries it as a number.
pub mod source {
    /// The whole car (a topic, not one wheelset).
    pub const VEHICLE: u16 = 0xFFFF;
    /// Wheelset `w`'s channel A (0..4).
    pub const fn channel_a(w: usize) -> u16 {
        w as u16
    }
    /// Wheelset `w`'s channel B (0x10..0x14).
    pub const fn channel_b(w: usize) -> u16 {
        0x10 + w as u16
    }
    /// Bogie `b`'s gyro (0x20..0x22).
    pub const fn gyro(b: usize) -> u16 {
        0x20 + b as u16
    }
    /// Wheelset `w` as a whole (both channels, its actuator): 0x30..0x34.
    pub const fn wheelset(w: usize) -> u16 {
        0x30 + w as u16
    }
    /// The speed sensor.
    pub const SPEED: u16 = 0x40;
    /// A node of the process set (0x50..0x55).
    pub const fn node(kind: rt_core::NodeKind) -> u16 {
        0x50 + kind as u16
    }

    /// A readable name of a source number.
    pub fn describe(s: u16) -> String {
        match s {
            VEHICLE => "vehicle".into(),
            0..=3 => format!("wheelset {} channel A", s + 1),
            0x10..=0x13 => format!("wheelset {} channel B", s - 0x10 + 1),
            0x20..=0x21 => format!("bogie {} gyro", s - 0x20 + 1),
            0x30..=0x33 => format!("wheelset {}", s - 0x30 + 1),
            SPEED => "speed sensor".into(),
            0x50..=0x54 => match rt_core::NodeKind::from_index((s - 0x50) as usize) {
                Some(k) => format!("node {}", k.name()),
                None => format!("source {s:#x}"),
            },
            other => format!("source {other:#x}"),
        }
    }

    /// The bogie a source belongs to, if it belongs to one.
    pub fn bogie(s: u16) -> Option<usize> {
        match s {
            0..=3 => Some(s as usize / 2),
            0x10..=0x13 => Some((s - 0x10) as usize / 2),
            0x20..=0x21 => Some((s - 0x20) as usize),
            0x30..=0x33 => Some((s - 0x30) as usize / 2),
            _ => None,
        }
    }
}

/// A detected fault.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// What.
    pub code: FaultCode,
    /// Where (see [`source`]).
    pub source: u16,
    /// When it was detected.
    pub detected_ns: u64,
    /// The time of the newest data that showed it (the onset as far as the
    /// supervisor can tell).
    pub evidence_ns: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sources_name_their_bogie() {
        assert_eq!(source::bogie(source::channel_a(3)), Some(1));
        assert_eq!(source::bogie(source::channel_b(1)), Some(0));
        assert_eq!(source::bogie(source::gyro(1)), Some(1));
        assert_eq!(source::bogie(source::wheelset(2)), Some(1));
        assert_eq!(source::bogie(source::VEHICLE), None);
        assert_eq!(
            source::describe(source::channel_b(2)),
            "wheelset 3 channel B"
        );
        let n = source::node(rt_core::NodeKind::Controller);
        assert_eq!(source::describe(n), "node controller");
        assert_eq!(source::bogie(n), None, "a node concerns the whole car");
    }
}
