//! The hazards a fault may lead the vehicle into, watched tick by tick:
//! what the fault tolerance time counts to.
//!
//! - `derailment-quotient`: a wheel's Y/Q beyond Nadal's limit for the
//!   flange angle and friction in use (instantaneous: no 2 m sliding mean,
//!   so the time is not flattered);
//! - `wheel-climb`: a wheel's tread unloaded (the flange carries it all);
//! - `track-shift`: a wheelset's sum of Y beyond Prud'homme's limit;
//! - `end-stop`: a steering mechanism on its end stop with the vehicle
//!   running (at 1 m/s or more).
//!
//! `[campaign] hazards` says which of them count.

use actuators::Linkage;
use plant::Plant;
use rt_core::msg::WHEELSETS;
use serde::{Deserialize, Serialize};
use stack::config::Config;
use stack::record::{Row, WheelRow};

/// Below this speed the end stops are no hazard (the vehicle stands).
const AT_SPEED_MPS: f64 = 1.0;

/// The kinds of hazard.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HazardKind {
    /// Y/Q beyond Nadal.
    DerailmentQuotient,
    /// A tread unloaded.
    WheelClimb,
    /// Sum Y beyond Prud'homme.
    TrackShift,
    /// A steering mechanism on its end stop at speed.
    EndStop,
}

impl HazardKind {
    /// Every kind.
    pub const ALL: [HazardKind; 4] = [
        HazardKind::DerailmentQuotient,
        HazardKind::WheelClimb,
        HazardKind::TrackShift,
        HazardKind::EndStop,
    ];

    /// The kebab-case name.
    pub fn name(self) -> &'static str {
        match self {
            HazardKind::DerailmentQuotient => "derailment-quotient",
            HazardKind::WheelClimb => "wheel-climb",
            HazardKind::TrackShift => "track-shift",
            HazardKind::EndStop => "end-stop",
        }
    }
}

/// The first hazard of a run.
#[derive(Debug, Clone, PartialEq)]
pub struct Hazard {
    /// The plant tick it came (a recorded row: its time in ticks).
    pub tick: u64,
    /// What.
    pub kind: HazardKind,
    /// Wheelset, 1..4.
    pub wheelset: usize,
    /// What was seen, against its limit.
    pub what: String,
}

impl Hazard {
    /// When it came, simulated seconds of a run of `cfg`.
    pub fn at_s(&self, cfg: &Config) -> f64 {
        self.tick as f64 * cfg.run.tick_us as f64 * 1e-6
    }
}

impl std::fmt::Display for Hazard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} at wheelset {}: {}",
            self.kind.name(),
            self.wheelset,
            self.what
        )
    }
}

/// One wheel at an instant.
struct Wheel {
    side: &'static str,
    y_n: f64,
    q_n: f64,
    tread_load_n: f64,
}

/// Watches a run for the first hazard.
pub struct HazardWatch {
    counted: Vec<HazardKind>,
    nadal: f64,
    prudhomme_n: f64,
    /// The steering angles of the end stops.
    stops_rad: (f64, f64),
    speed_mps: f64,
    first: Option<Hazard>,
}

impl HazardWatch {
    /// The limits of `cfg`'s vehicle, contact, linkage and `[limits]`; the
    /// hazards `counted`.
    pub fn new(cfg: &Config, counted: &[HazardKind]) -> Self {
        let q0 = cfg.vehicle.static_wheel_load_n(cfg.contact.gravity_mps2);
        let (a, b) = Linkage::new(cfg.actuators.linkage.clone()).steering_at_stroke_limits();
        Self {
            counted: counted.to_vec(),
            nadal: cfg.contact.nadal_limit(),
            prudhomme_n: cfg.limits.prudhomme_limit_n(2.0 * q0),
            stops_rad: (a.min(b), a.max(b)),
            speed_mps: cfg.run.speed_kmh / 3.6,
            first: None,
        }
    }

    /// The first hazard seen, if any.
    pub fn first(&self) -> Option<&Hazard> {
        self.first.as_ref()
    }

    /// Looks at the plant at tick `tick`; keeps the first hazard.
    pub fn check(&mut self, tick: u64, plant: &Plant) {
        if self.first.is_some() {
            return;
        }
        let contacts = plant.contacts();
        let v = plant.vehicle();
        let found = (0..WHEELSETS).find_map(|w| {
            let c = &contacts[w];
            let wheel = |side, x: &plant::model::WheelContact| Wheel {
                side,
                y_n: x.y_n,
                q_n: x.q_n,
                tread_load_n: x.tread_load_n,
            };
            let steering = v.yaw_rel_bogie(w, plant.state(), plant.geometry());
            self.find(
                w,
                [wheel("left", &c.left), wheel("right", &c.right)],
                steering,
            )
        });
        self.keep(tick, found);
    }

    /// Looks at a recorded row taken at tick `tick`.
    pub fn check_row(&mut self, tick: u64, row: &Row) {
        if self.first.is_some() {
            return;
        }
        let found = (0..WHEELSETS).find_map(|w| {
            let x = &row.wheelsets[w];
            let wheel = |side, r: &WheelRow| Wheel {
                side,
                y_n: r.y_n,
                q_n: r.q_n,
                tread_load_n: r.tread_load_n,
            };
            self.find(
                w,
                [wheel("outer", &x.outer), wheel("inner", &x.inner)],
                x.yaw_rel_bogie_rad,
            )
        });
        self.keep(tick, found);
    }

    fn keep(&mut self, tick: u64, found: Option<(HazardKind, usize, String)>) {
        self.first = found.map(|(kind, w, what)| Hazard {
            tick,
            kind,
            wheelset: w + 1,
            what,
        });
    }

    fn counts(&self, k: HazardKind) -> bool {
        self.counted.contains(&k)
    }

    fn find(
        &self,
        w: usize,
        wheels: [Wheel; 2],
        steering_rad: f64,
    ) -> Option<(HazardKind, usize, String)> {
        for x in &wheels {
            let quotient = if x.q_n > 0.0 {
                x.y_n.abs() / x.q_n
            } else {
                0.0
            };
            if self.counts(HazardKind::DerailmentQuotient) && quotient > self.nadal {
                let what = format!(
                    "{} wheel Y/Q {quotient:.2} beyond Nadal's {:.2}",
                    x.side, self.nadal
                );
                return Some((HazardKind::DerailmentQuotient, w, what));
            }
            if self.counts(HazardKind::WheelClimb) && x.tread_load_n <= 0.0 {
                let what = format!(
                    "{} wheel's tread unloaded, the flange carries {:.1} kN",
                    x.side,
                    x.q_n * 1e-3
                );
                return Some((HazardKind::WheelClimb, w, what));
            }
        }
        let sum_y = (wheels[0].y_n + wheels[1].y_n).abs();
        if self.counts(HazardKind::TrackShift) && sum_y > self.prudhomme_n {
            let what = format!(
                "sum Y {:.1} kN beyond Prud'homme's {:.1} kN",
                sum_y * 1e-3,
                self.prudhomme_n * 1e-3
            );
            return Some((HazardKind::TrackShift, w, what));
        }
        let (low, high) = self.stops_rad;
        let on_stop = steering_rad <= low || steering_rad >= high;
        if self.counts(HazardKind::EndStop) && on_stop && self.speed_mps >= AT_SPEED_MPS {
            let what = format!(
                "steering {:.2} mrad, on its end stop at {:.1} km/h",
                steering_rad * 1e3,
                self.speed_mps * 3.6
            );
            return Some((HazardKind::EndStop, w, what));
        }
        None
    }
}
