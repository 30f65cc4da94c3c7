//! The recorded time series: one row every `run.record-interval-ms`, with
//! what a vehicle engineer reads first, per wheelset and per wheel.
//!
//! Wheels are reported as outer and inner: outer is the left wheel when the
//! run's sharpest curve turns right (the paper's case), the right wheel when
//! it turns left; the choice is made once per run so columns never swap.

use plant::model::{wheelset_body, WheelContact};
use plant::Plant;
use rt_core::msg::WHEELSETS;
use std::fmt::Write as _;

/// One wheel's recorded quantities.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WheelRow {
    /// Longitudinal creepage.
    pub xi_x: f64,
    /// Lateral creepage.
    pub xi_y: f64,
    /// Longitudinal creep force.
    pub fx_n: f64,
    /// Lateral creep force.
    pub fy_n: f64,
    /// Wear index, Eq. (20), of tread and flange.
    pub wear_index: f64,
    /// Lateral resultant of tread and flange on the wheel, Y.
    pub y_n: f64,
    /// Vertical resultant, Q.
    pub q_n: f64,
    /// Normal force on the flange (0 off the flange).
    pub flange_normal_n: f64,
    /// Normal load left on the tread (0: lifted, the flange carries the
    /// wheel).
    #[serde(default)]
    pub tread_load_n: f64,
}

impl From<&WheelContact> for WheelRow {
    fn from(c: &WheelContact) -> Self {
        Self {
            xi_x: c.xi_x,
            xi_y: c.xi_y,
            fx_n: c.fx_n,
            fy_n: c.fy_n,
            wear_index: c.wear_index,
            y_n: c.y_n,
            q_n: c.q_n,
            flange_normal_n: c.flange.normal_n,
            tread_load_n: c.tread_load_n,
        }
    }
}

/// One wheelset's recorded quantities.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WheelsetRow {
    /// Lateral offset from the track centre line.
    pub lateral_m: f64,
    /// Yaw relative to the bogie frame (the steering angle).
    pub yaw_rel_bogie_rad: f64,
    /// Angle of attack: yaw relative to the track tangent.
    pub angle_of_attack_rad: f64,
    /// The outer wheel.
    pub outer: WheelRow,
    /// The inner wheel.
    pub inner: WheelRow,
    /// Lateral flange force (0 when not in flange contact).
    pub flange_n: f64,
}

/// What the steering did at one wheelset.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ActuationRow {
    /// The controller's reference offset.
    pub reference_m: f64,
    /// Actuator stroke.
    pub stroke_m: f64,
    /// Actuator force.
    pub force_n: f64,
    /// Whether the actuator held a permit.
    pub enabled: bool,
}

/// The active bogie's part of a row.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ActiveRow {
    /// The supervisor's mode, as its `u8`.
    pub mode: u8,
    /// Per wheelset.
    pub wheelsets: [ActuationRow; WHEELSETS],
}

impl ActiveRow {
    /// The row of what the nodes last said: the supervisor's mode, each
    /// wheelset's reference from `command`, and the actuators' stroke,
    /// force and energising from `state` (zero before the first of each).
    pub fn of(
        mode: u8,
        command: Option<&rt_core::msg::ControlCommand>,
        state: Option<&rt_core::msg::ActuatorState>,
    ) -> Self {
        Self {
            mode,
            wheelsets: std::array::from_fn(|w| ActuationRow {
                reference_m: command.map_or(0.0, |c| c.reference_m[w]),
                stroke_m: state.map_or(0.0, |s| s.stroke_m[w]),
                force_n: state.map_or(0.0, |s| s.force_n[w]),
                enabled: state.is_some_and(|s| s.enabled[w] != 0),
            }),
        }
    }
}

/// One row of the time series.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Row {
    /// Simulated time.
    pub t_s: f64,
    /// Track position of the car body centre.
    pub position_m: f64,
    /// Curvature under the car body centre.
    pub curvature_1pm: f64,
    /// Cant under the car body centre.
    pub cant_m: f64,
    /// The wheelsets, front to rear.
    pub wheelsets: [WheelsetRow; WHEELSETS],
    /// Actuation, on the active vehicle.
    pub active: Option<ActiveRow>,
}

impl Row {
    /// Whether the vehicle's recorded state is finite: a model that the
    /// step could not follow fills its rows with NaN or infinities.
    pub fn vehicle_is_finite(&self) -> bool {
        self.wheelsets.iter().all(|w| {
            [
                w.lateral_m,
                w.yaw_rel_bogie_rad,
                w.angle_of_attack_rad,
                w.flange_n,
                w.outer.wear_index,
                w.inner.wear_index,
            ]
            .iter()
            .all(|v| v.is_finite())
        })
    }
}

/// The run's time series: rows collected into memory allocated up front.
#[derive(Debug)]
pub struct TimeSeries {
    outer_is_left: bool,
    rows: Vec<Row>,
}

impl TimeSeries {
    /// A time series with room for about `capacity` rows.
    pub fn new(outer_is_left: bool, capacity: usize) -> Self {
        Self {
            outer_is_left,
            rows: Vec::with_capacity(capacity),
        }
    }

    /// Records the plant's current state, with the active bogie's
    /// actuation when there is one.
    pub fn record(&mut self, plant: &Plant, active: Option<ActiveRow>) {
        let x = plant.state();
        let g = plant.geometry();
        let contacts = plant.contacts();
        let wheelsets = std::array::from_fn(|i| {
            let c = &contacts[i];
            let (outer, inner) = if self.outer_is_left {
                (&c.left, &c.right)
            } else {
                (&c.right, &c.left)
            };
            // Offset and angle of attack from the actual rails.
            let (lateral_m, angle_of_attack_rad, _, _) =
                plant.vehicle().in_rails(i, x, &g.points[wheelset_body(i)]);
            WheelsetRow {
                lateral_m,
                yaw_rel_bogie_rad: plant.vehicle().yaw_rel_bogie(i, x, g),
                angle_of_attack_rad,
                outer: outer.into(),
                inner: inner.into(),
                flange_n: c.flange_n,
            }
        });
        self.rows.push(Row {
            t_s: plant.time_ns() as f64 * 1e-9,
            position_m: plant.position_m(),
            curvature_1pm: g.points[0].curvature_1pm,
            cant_m: g.points[0].cant_m,
            wheelsets,
            active,
        });
    }

    /// The rows recorded so far.
    pub fn rows(&self) -> &[Row] {
        &self.rows
    }

    /// The rows, giving up the recorder.
    pub fn into_rows(self) -> Vec<Row> {
        self.rows
    }
}

const ACTIVE_COLUMNS: [&str; 4] = ["reference_mm", "stroke_mm", "actuator_force_kn", "enabled"];

/// The CSV header line (without newline); `active` adds the actuation
/// columns and the supervisor's mode.
pub fn csv_header(active: bool) -> String {
    let mut h = String::from("t_s,position_m,curvature_1pm,cant_mm");
    for n in 1..=WHEELSETS {
        for col in [
            "lateral_mm",
            "yaw_rel_bogie_mrad",
            "angle_of_attack_mrad",
            "xi_x_outer",
            "xi_x_inner",
            "xi_y_outer",
            "xi_y_inner",
            "fx_outer_kn",
            "fx_inner_kn",
            "fy_outer_kn",
            "fy_inner_kn",
            "wear_outer",
            "wear_inner",
            "flange_kn",
            "y_outer_kn",
            "y_inner_kn",
            "q_outer_kn",
            "q_inner_kn",
        ] {
            let _ = write!(h, ",ws{n}_{col}");
        }
    }
    if active {
        h.push_str(",supervisor_mode");
        for n in 1..=WHEELSETS {
            for col in ACTIVE_COLUMNS {
                let _ = write!(h, ",ws{n}_{col}");
            }
        }
    }
    h
}

/// The whole time series as CSV. Numbers are written in Rust's shortest
/// round-trip form, so the text is a bit-exact image of the run.
pub fn to_csv(rows: &[Row]) -> String {
    let active = rows.first().is_some_and(|r| r.active.is_some());
    let mut out = String::with_capacity(rows.len() * 1400);
    out.push_str(&csv_header(active));
    out.push('\n');
    for r in rows {
        let _ = write!(
            out,
            "{},{},{},{}",
            r.t_s,
            r.position_m,
            r.curvature_1pm,
            r.cant_m * 1e3
        );
        for w in &r.wheelsets {
            for v in [
                w.lateral_m * 1e3,
                w.yaw_rel_bogie_rad * 1e3,
                w.angle_of_attack_rad * 1e3,
                w.outer.xi_x,
                w.inner.xi_x,
                w.outer.xi_y,
                w.inner.xi_y,
                w.outer.fx_n * 1e-3,
                w.inner.fx_n * 1e-3,
                w.outer.fy_n * 1e-3,
                w.inner.fy_n * 1e-3,
                w.outer.wear_index,
                w.inner.wear_index,
                w.flange_n * 1e-3,
                w.outer.y_n * 1e-3,
                w.inner.y_n * 1e-3,
                w.outer.q_n * 1e-3,
                w.inner.q_n * 1e-3,
            ] {
                let _ = write!(out, ",{v}");
            }
        }
        if let Some(a) = &r.active {
            let _ = write!(out, ",{}", rt_core::msg::Mode::from_u8(a.mode).name());
            for w in &a.wheelsets {
                let _ = write!(
                    out,
                    ",{},{},{},{}",
                    w.reference_m * 1e3,
                    w.stroke_m * 1e3,
                    w.force_n * 1e-3,
                    u8::from(w.enabled)
                );
            }
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_row_has_as_many_fields_as_the_header() {
        for (active, extra) in [(None, 0), (Some(ActiveRow::default()), 1 + 4 * WHEELSETS)] {
            let row = Row {
                active,
                ..Row::default()
            };
            let csv = to_csv(&[row, row]);
            let mut lines = csv.lines();
            let n = lines.next().unwrap().split(',').count();
            assert_eq!(n, 4 + 18 * WHEELSETS + extra);
            for l in lines {
                assert_eq!(l.split(',').count(), n);
            }
        }
    }
}
