//! The 14-degree-of-freedom model of the car: car body, two bogie frames and
//! four wheelsets, each in lateral and yaw, relative to the track centre line
//! and its local tangent.
//!
//! Forces: linear Kalker creep at both wheels of every wheelset with
//! Shen-Hedrick-Elkins saturation on the resultant, a second contact point
//! on the flange beyond the flangeway clearance (its normal force from a
//! damped spring, at the flange angle, with its own saturated creep), the
//! actual rails' alignment and cross-level, the primary and secondary suspensions (whose
//! deflections include the offset and relative heading of the curved centre
//! line between the two bodies they join), the unbalanced lateral
//! acceleration of cant deficiency, the yaw inertia term of a changing
//! curvature, and a yaw torque input per wheelset that reacts on its bogie.
//! Spin creep and gravitational stiffness are neglected (baseline notes).
//!
//! Convention: +y and +yaw to the left (counter-clockwise seen from above);
//! in a right-hand curve the left rail is the outer rail.

use crate::contact::{creep_coefficients, she_factor, wear_index, CreepCoefficients};
use crate::params::{ContactParams, Variant, VehicleParams};
use crate::track::{Track, TrackPoint};
use nalgebra::SVector;
use rt_core::msg::{bogie_of, BOGIES, WHEELSETS};

/// Number of degrees of freedom.
pub const NQ: usize = 14;
/// Number of states (positions and velocities).
pub const NX: usize = 2 * NQ;
/// The state: the 14 positions, then their 14 rates.
pub type State = SVector<f64, NX>;

/// Number of bodies: car body, two bogies, four wheelsets.
pub const BODIES: usize = 1 + BOGIES + WHEELSETS;

/// Index of the car body's lateral DOF (its yaw is the next one).
pub const CAR: usize = 0;
/// Index of bogie `j`'s lateral DOF (its yaw is the next one).
pub const fn bogie_dof(j: usize) -> usize {
    2 + 2 * j
}
/// Index of wheelset `i`'s lateral DOF (its yaw is the next one).
pub const fn wheelset_dof(i: usize) -> usize {
    6 + 2 * i
}
/// Index of body `k` (0 car, 1..3 bogies, 3..7 wheelsets) in a [`Geometry`].
pub const fn bogie_body(j: usize) -> usize {
    1 + j
}
/// Index of wheelset `i` in a [`Geometry`].
pub const fn wheelset_body(i: usize) -> usize {
    1 + BOGIES + i
}

/// The names of the degrees of freedom, in state order.
pub const DOF_NAMES: [&str; NQ] = [
    "car body lateral",
    "car body yaw",
    "bogie 1 lateral",
    "bogie 1 yaw",
    "bogie 2 lateral",
    "bogie 2 yaw",
    "wheelset 1 lateral",
    "wheelset 1 yaw",
    "wheelset 2 lateral",
    "wheelset 2 yaw",
    "wheelset 3 lateral",
    "wheelset 3 yaw",
    "wheelset 4 lateral",
    "wheelset 4 yaw",
];

/// Track geometry under every body at one instant.
#[derive(Debug, Clone, Copy)]
pub struct Geometry {
    /// Car body, bogie 1, bogie 2, wheelsets 1..4.
    pub points: [TrackPoint; BODIES],
    /// Sine and cosine of the cant angle under each body (the cant over
    /// the contact base), worked out once per stage time rather than once
    /// per derivative; the body loads and the wheels' load transfer both
    /// use them.
    /// Under a wheelset this is the cant of the actual rails (design cant
    /// plus cross-level irregularity): the wheelset rolls with its rails.
    pub cant_sin_cos: [(f64, f64); BODIES],
    /// Sine of the cross-level irregularity under each wheelset: the angle
    /// by which its rails roll away from the plane the bogie rides in.
    pub cross_level_sin: [f64; WHEELSETS],
}

impl Default for Geometry {
    /// Straight, level track at s = 0 (no cant: sine 0, cosine 1).
    fn default() -> Self {
        Self {
            points: [TrackPoint::default(); BODIES],
            cant_sin_cos: [(0.0, 1.0); BODIES],
            cross_level_sin: [0.0; WHEELSETS],
        }
    }
}

/// What the geometry alone sets in the derivative ([`Vehicle::track_loads`]).
#[derive(Debug, Clone, Copy)]
pub struct TrackLoads {
    /// Per DOF, the force (or moment) of cant deficiency and changing
    /// heading.
    body_n: [f64; NQ],
    /// Per wheelset, the track's part of its contact.
    contact: [ContactTerms; WHEELSETS],
    /// Per wheelset, the track between its bogie's centre and it.
    primary: [Between; WHEELSETS],
    /// Per wheelset, the lateral pull of its suspended load on rolled rails.
    lean_n: [f64; WHEELSETS],
    /// Per bogie, the track between the car body's centre and it.
    secondary: [Between; BOGIES],
}

/// The curved centre line between two bodies on a suspension: what its
/// deflection has from the track ([`Track::offset_between`] and the rest).
#[derive(Debug, Clone, Copy)]
struct Between {
    offset_m: f64,
    /// The offset's rate at the running speed.
    offset_rate_mps: f64,
    heading_rad: f64,
    /// The relative heading's rate at the running speed.
    heading_rate_radps: f64,
}

/// A wheelset's contact, the track's part: its actual rails and the wheel
/// loads.
#[derive(Debug, Clone, Copy)]
struct ContactTerms {
    /// The rails' lateral alignment under the wheelset.
    rail_offset_m: f64,
    /// The alignment's lateral rate at the running speed.
    rail_lateral_rate_mps: f64,
    /// The left wheel's longitudinal creepage from the curve, b0 κ.
    spin_creepage: f64,
    /// Left and right quasi-static wheel loads, with the load transfer.
    load_n: [f64; 2],
}

/// The second contact point of a wheel, on its flange (all zero while the
/// flange does not touch). Forces act from the rail on the wheel.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FlangeContact {
    /// Normal force, along the normal leaning at the flange angle.
    pub normal_n: f64,
    /// Longitudinal creepage (the flange point rolls on a larger radius).
    pub xi_x: f64,
    /// Creepage along the flange's slope in the contact plane, positive
    /// up the flange (the way the wheel climbs).
    pub xi_t: f64,
    /// Longitudinal creep force (saturated).
    pub fx_n: f64,
    /// Creep force along the slope (saturated), positive up the flange.
    pub ft_n: f64,
    /// Wear number Tγ = |Fx ξx + Ft ξt|.
    pub t_gamma_n: f64,
    /// Lateral resultant of the flange point on the wheel (its normal and
    /// creep forces, in the track plane).
    pub y_n: f64,
}

/// Creepages and forces at one wheel: its tread contact, its flange
/// contact, and their resultants. Forces act from the rail on the wheel.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WheelContact {
    /// Longitudinal creepage at the tread.
    pub xi_x: f64,
    /// Lateral creepage at the tread.
    pub xi_y: f64,
    /// Longitudinal creep force at the tread (saturated).
    pub fx_n: f64,
    /// Lateral creep force at the tread (saturated).
    pub fy_n: f64,
    /// Wear number at the tread, Tγ = |Fx ξx + Fy ξy|.
    pub t_gamma_n: f64,
    /// The flange contact.
    pub flange: FlangeContact,
    /// Lateral resultant on the wheel in the track plane, Y: the tread's
    /// creep force and the flange's normal and creep forces.
    pub y_n: f64,
    /// Vertical resultant on the wheel, Q.
    pub q_n: f64,
    /// Normal load left on the tread (Q less what the flange carries; 0:
    /// the tread has lifted and the flange carries the wheel).
    pub tread_load_n: f64,
    /// Wear index: Eq. (20) of the tread's wear number plus that of the
    /// flange's.
    pub wear_index: f64,
}

impl WheelContact {
    /// Longitudinal creep force of both contact points.
    pub fn fx_total_n(&self) -> f64 {
        self.fx_n + self.flange.fx_n
    }
}

/// The contact state of one wheelset.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct WheelsetContact {
    /// The left wheel.
    pub left: WheelContact,
    /// The right wheel.
    pub right: WheelContact,
    /// Lateral force of the flange contacts on the wheelset, normal and
    /// creep forces together (0 inside the clearance).
    pub flange_n: f64,
}

/// The car with every parameter turned into the constants its equations
/// use, at one running speed.
#[derive(Debug, Clone)]
pub struct Vehicle {
    /// Running speed.
    pub speed_mps: f64,
    /// The bogie variant.
    pub variant: Variant,
    /// Mass or yaw inertia of each DOF.
    pub inertia: [f64; NQ],
    /// Longitudinal position of each body relative to the car body centre.
    pub body_offset_m: [f64; BODIES],
    /// Semi-wheelbase.
    pub semi_wheelbase_m: f64,
    /// Half distance of the bogie centres.
    pub bogie_half_distance_m: f64,
    /// Nominal rolling radius.
    pub wheel_radius_m: f64,
    /// Contact half-spacing b0.
    pub contact_half_spacing_m: f64,
    /// Equivalent conicity.
    pub conicity: f64,
    /// Primary lateral stiffness per wheelset (two axle boxes).
    pub primary_lateral_n_per_m: f64,
    /// Primary lateral damping per wheelset.
    pub primary_lateral_n_s_per_m: f64,
    /// Primary yaw stiffness per wheelset, 2 k_x b1².
    pub primary_yaw_n_m_per_rad: f64,
    /// Primary yaw damping per wheelset, 2 c_x b1².
    pub primary_yaw_n_m_s_per_rad: f64,
    /// Secondary lateral stiffness per bogie (two air springs).
    pub secondary_lateral_n_per_m: f64,
    /// Secondary lateral damping per bogie.
    pub secondary_lateral_n_s_per_m: f64,
    /// Secondary yaw stiffness per bogie.
    pub secondary_yaw_n_m_per_rad: f64,
    /// Secondary yaw damping per bogie.
    pub secondary_yaw_n_m_s_per_rad: f64,
    /// Creep coefficients.
    pub creep: CreepCoefficients,
    /// Static normal load per wheel.
    pub wheel_load_n: f64,
    /// The vertical load the primary suspension puts on a wheelset (the
    /// axle load less the wheelset's own weight). Where cross-level rolls a
    /// wheelset's rails, this load, vertical in the bogie's plane, has a
    /// lateral component in the rails' plane.
    pub suspended_axle_load_n: f64,
    /// Friction coefficient μ.
    pub friction_coefficient: f64,
    /// Load moved to the outer wheel per m/s² of unbalanced lateral
    /// acceleration (0 without load transfer).
    pub load_transfer_n_per_mps2: f64,
    /// Flangeway clearance.
    pub flange_clearance_m: f64,
    /// Flange contact stiffness (lateral).
    pub flange_stiffness_n_per_m: f64,
    /// Flange contact damping (lateral).
    pub flange_damping_n_s_per_m: f64,
    /// Sine and cosine of the flange contact angle.
    pub flange_angle_sin_cos: (f64, f64),
    /// Rolling radius of the flange contact over the nominal one.
    pub flange_radius_offset_m: f64,
    /// Gravity.
    pub gravity_mps2: f64,
    /// Base of the cant angle.
    pub cant_base_m: f64,
    /// End stops of a steering mechanism, if the bogie has one: the range
    /// of wheelset yaw relative to the bogie (low, high) and the stops'
    /// yaw stiffness beyond it.
    pub steering_stops: Option<(f64, f64, f64)>,
    /// Per wheelset, a jammed steering mechanism: the yaw relative to the
    /// bogie where the linkage is locked and the stiffness that holds it
    /// there (a fault, injected).
    pub jammed: [Option<(f64, f64)>; 4],
}

impl Vehicle {
    /// Builds the model constants. The parameters must have been validated.
    pub fn new(
        params: &VehicleParams,
        contact: &ContactParams,
        variant: Variant,
        speed_mps: f64,
    ) -> Self {
        assert!(speed_mps > 0.0, "the model is written for a moving vehicle");
        let (l, lb) = (params.semi_wheelbase_m, params.bogie_half_distance_m);
        let mut inertia = [0.0; NQ];
        inertia[CAR] = params.car_body_mass_kg;
        inertia[CAR + 1] = params.car_body_yaw_inertia_kg_m2;
        for j in 0..BOGIES {
            inertia[bogie_dof(j)] = params.bogie_mass_kg;
            inertia[bogie_dof(j) + 1] = params.bogie_yaw_inertia_kg_m2;
        }
        for i in 0..WHEELSETS {
            inertia[wheelset_dof(i)] = params.wheelset_mass_kg;
            inertia[wheelset_dof(i) + 1] = params.wheelset_yaw_inertia_kg_m2;
        }
        let b1 = params.primary.axle_box_half_spacing_m;
        let bs = params.secondary.half_spacing_m;
        let wheel_load_n = params.static_wheel_load_n(contact.gravity_mps2);
        Self {
            speed_mps,
            variant,
            inertia,
            body_offset_m: [0.0, lb, -lb, lb + l, lb - l, -lb + l, -lb - l],
            semi_wheelbase_m: l,
            bogie_half_distance_m: lb,
            wheel_radius_m: params.wheel_radius_m,
            contact_half_spacing_m: params.contact_half_spacing_m,
            conicity: params.conicity(variant),
            primary_lateral_n_per_m: 2.0 * params.primary.lateral_stiffness_n_per_m,
            primary_lateral_n_s_per_m: 2.0 * params.primary.lateral_damping_n_s_per_m,
            primary_yaw_n_m_per_rad: 2.0 * params.primary.longitudinal_stiffness_n_per_m * b1 * b1,
            primary_yaw_n_m_s_per_rad: 2.0
                * params.primary.longitudinal_damping_n_s_per_m
                * b1
                * b1,
            secondary_lateral_n_per_m: 2.0 * params.secondary.lateral_stiffness_n_per_m,
            secondary_lateral_n_s_per_m: 2.0 * params.secondary.lateral_damping_n_s_per_m,
            secondary_yaw_n_m_per_rad: 2.0
                * params.secondary.longitudinal_stiffness_n_per_m
                * bs
                * bs,
            secondary_yaw_n_m_s_per_rad: 2.0
                * params.secondary.longitudinal_damping_n_s_per_m
                * bs
                * bs,
            creep: creep_coefficients(params, contact),
            wheel_load_n,
            suspended_axle_load_n: 2.0 * wheel_load_n
                - params.wheelset_mass_kg * contact.gravity_mps2,
            friction_coefficient: contact.friction_coefficient,
            // The masses one wheelset carries: a quarter of the body, half a
            // bogie and itself, each at its height, over the contact spacing.
            load_transfer_n_per_mps2: if contact.load_transfer {
                (params.car_body_mass_kg / 4.0 * params.car_body_cg_height_m
                    + params.bogie_mass_kg / 2.0 * params.bogie_cg_height_m
                    + params.wheelset_mass_kg * params.wheel_radius_m)
                    / (2.0 * params.contact_half_spacing_m)
            } else {
                0.0
            },
            flange_clearance_m: contact.flange_clearance_m,
            flange_stiffness_n_per_m: contact.flange_stiffness_n_per_m,
            flange_damping_n_s_per_m: contact.flange_damping_n_s_per_m,
            flange_angle_sin_cos: contact.flange_angle_deg.to_radians().sin_cos(),
            flange_radius_offset_m: contact.flange_radius_offset_m,
            gravity_mps2: contact.gravity_mps2,
            cant_base_m: contact.cant_base_m,
            steering_stops: None,
            jammed: [None; 4],
        }
    }

    /// The same vehicle with the end stops of a steering mechanism: beyond
    /// a relative yaw of `low_rad`..`high_rad` a stop of yaw stiffness
    /// `stiffness_n_m_per_rad` acts between wheelset and bogie.
    pub fn with_steering_stops(
        self,
        low_rad: f64,
        high_rad: f64,
        stiffness_n_m_per_rad: f64,
    ) -> Self {
        assert!(low_rad < high_rad && stiffness_n_m_per_rad >= 0.0);
        Self {
            steering_stops: Some((low_rad, high_rad, stiffness_n_m_per_rad)),
            ..self
        }
    }

    /// The same vehicle at another speed.
    pub fn at_speed(&self, speed_mps: f64) -> Self {
        assert!(speed_mps > 0.0);
        Self {
            speed_mps,
            ..self.clone()
        }
    }

    /// The track geometry under every body when the car body centre is at
    /// `s_car_m`.
    pub fn geometry(&self, track: &Track, s_car_m: f64) -> Geometry {
        let mut g = Geometry::default();
        for (k, off) in self.body_offset_m.iter().enumerate() {
            // The bodies on suspensions span the design geometry; only the
            // wheels need the actual rails.
            let p = if k >= wheelset_body(0) {
                track.at(s_car_m + off)
            } else {
                track.design_at(s_car_m + off)
            };
            let sin = p.cant_m / self.cant_base_m;
            let cos = (1.0 - sin * sin).sqrt();
            g.cant_sin_cos[k] = (sin, cos);
            let x = p.rail.cross_level_rad;
            if x != 0.0 && k >= wheelset_body(0) {
                // Only the wheelsets roll with short cross-level waves; the
                // bogies and the body ride on their suspensions.
                let (xs, xc) = x.sin_cos();
                g.cant_sin_cos[k] = (sin * xc + cos * xs, cos * xc - sin * xs);
                g.cross_level_sin[k - wheelset_body(0)] = xs;
            }
            g.points[k] = p;
        }
        g
    }

    /// Wheelset `i`'s lateral offset, yaw, lateral rate and yaw rate
    /// relative to its actual rails (what the lasers measure and the wheels
    /// roll on); on smooth track these are its state.
    pub fn in_rails(&self, i: usize, x: &State, p: &TrackPoint) -> (f64, f64, f64, f64) {
        let k = wheelset_dof(i);
        let v = self.speed_mps;
        let r = &p.rail;
        (
            x[k] - r.alignment_m,
            x[k + 1] - r.alignment_slope,
            x[NQ + k] - v * r.alignment_slope,
            x[NQ + k + 1] - v * r.alignment_curvature_1pm,
        )
    }

    /// Straight, level track under every body (for linear analysis).
    pub fn straight_geometry(&self) -> Geometry {
        let mut g = Geometry::default();
        for (p, off) in g.points.iter_mut().zip(self.body_offset_m) {
            p.s_m = off;
        }
        g
    }

    /// Creepages, creep forces, wear and flange force of wheelset `i`.
    ///
    /// `cant_sin_cos` is the sine and cosine of the cant angle under the
    /// wheelset (from [`Geometry::cant_sin_cos`]).
    pub fn wheelset_contact(
        &self,
        i: usize,
        x: &State,
        p: &TrackPoint,
        cant_sin_cos: (f64, f64),
    ) -> WheelsetContact {
        self.contact_with(i, x, &self.contact_terms(p, cant_sin_cos))
    }

    /// What a wheelset's contact takes from the track under it.
    #[inline(always)]
    fn contact_terms(&self, p: &TrackPoint, cant_sin_cos: (f64, f64)) -> ContactTerms {
        let v = self.speed_mps;
        // Quasi-static load transfer: a positive unbalanced acceleration
        // (outwards in a right-hand curve) loads the left wheel.
        let (sin, cos) = cant_sin_cos;
        let unbalanced = v * v * p.curvature_1pm * cos - self.gravity_mps2 * sin;
        let shift = self.load_transfer_n_per_mps2 * unbalanced;
        ContactTerms {
            rail_offset_m: p.rail.alignment_m,
            rail_lateral_rate_mps: v * p.rail.alignment_slope,
            spin_creepage: self.contact_half_spacing_m * p.curvature_1pm,
            load_n: [
                (self.wheel_load_n + shift).max(0.0),
                (self.wheel_load_n - shift).max(0.0),
            ],
        }
    }

    /// [`Vehicle::wheelset_contact`] with the track's part worked out.
    // Inlined into `derivatives`, which needs only the forces: the rest
    // (wear, creepages, loads) is then never computed on the hot path.
    #[inline(always)]
    fn contact_with(&self, i: usize, x: &State, t: &ContactTerms) -> WheelsetContact {
        let k = wheelset_dof(i);
        // The rolling radii and the flange see the offset from the actual
        // rails; the creepages' yaw terms do not change with alignment (the
        // lateral one is ẏ/V - ψ in either frame, and the longitudinal one
        // uses the wheelset's inertial yaw rate).
        let y = x[k] - t.rail_offset_m;
        let y_rate = x[NQ + k] - t.rail_lateral_rate_mps;
        let (psi, yd, psid) = (x[k + 1], x[NQ + k], x[NQ + k + 1]);
        let v = self.speed_mps;
        let b0 = self.contact_half_spacing_m;
        // The left wheel runs on the larger radius when y > 0; both wheels
        // share the spin V/r0 and the wheelset's total yaw rate ψ̇ - Vκ.
        let xi_x_left = t.spin_creepage - b0 * psid / v - self.conicity * y / self.wheel_radius_m;
        let xi_y = yd / v - psi;
        let wheel = |side: f64, xi_x: f64, load_n: f64| {
            self.wheel_contact(side, xi_x, xi_y, y, y_rate, load_n)
        };
        let left = wheel(1.0, xi_x_left, t.load_n[0]);
        let right = wheel(-1.0, -xi_x_left, t.load_n[1]);
        WheelsetContact {
            flange_n: left.flange.y_n + right.flange.y_n,
            left,
            right,
        }
    }

    /// One wheel's contact: `side` +1 for the left, -1 for the right;
    /// `xi_x` its longitudinal creepage at the tread, `xi_y` the wheelset's
    /// lateral one, `y` and `y_rate` the wheelset's lateral offset and rate
    /// in its rails, `load_n` the wheel's quasi-static vertical load.
    #[inline(always)]
    fn wheel_contact(
        &self,
        side: f64,
        xi_x: f64,
        xi_y: f64,
        y: f64,
        y_rate: f64,
        load_n: f64,
    ) -> WheelContact {
        let mu = self.friction_coefficient;
        let gap = self.flange_clearance_m;
        let (sin_d, cos_d) = self.flange_angle_sin_cos;
        {
            // The flange of the left wheel touches the left rail when the
            // wheelset is `gap` to the left. Its contact normal (rail on
            // wheel) is (-side sin δ, cos δ) in (y, z), and the slope up the
            // flange is t = (side cos δ, sin δ). The spring sets the normal
            // force from the penetration so that its lateral part is the
            // flange stiffness times the penetration.
            let pen = side * y - gap;
            // The contact pushes, never pulls: damping cannot make the
            // normal force negative.
            let lateral_n =
                self.flange_stiffness_n_per_m * pen + self.flange_damping_n_s_per_m * side * y_rate;
            let flange = if pen > 0.0 && lateral_n > 0.0 {
                let normal_n = lateral_n / sin_d;
                let xi_x = xi_x - self.flange_radius_offset_m / self.wheel_radius_m;
                // The lateral slip projected on the slope.
                let xi_t = side * xi_y * cos_d;
                // Hertz: the patch's area, and so f11 and f22, grow as the
                // load to the 2/3 (same curvatures as the tread: assumed).
                let scale = (normal_n / self.wheel_load_n).powf(2.0 / 3.0);
                let fx = -self.creep.f11_n * scale * xi_x;
                let ft = -self.creep.f22_n * scale * xi_t;
                let s = she_factor((fx * fx + ft * ft).sqrt(), mu * normal_n);
                let (fx_n, ft_n) = (fx * s, ft * s);
                FlangeContact {
                    normal_n,
                    xi_x,
                    xi_t,
                    fx_n,
                    ft_n,
                    t_gamma_n: (fx_n * xi_x + ft_n * xi_t).abs(),
                    y_n: side * (-normal_n * sin_d + ft_n * cos_d),
                }
            } else {
                FlangeContact::default()
            };
            let flange_z = flange.normal_n * cos_d + flange.ft_n * sin_d;
            // What the flange carries comes off the tread; a tread with no
            // load left has lifted (the wheel climbs) and transmits nothing.
            let tread_load_n = (load_n - flange_z).max(0.0);
            let fx = -self.creep.f11_n * xi_x;
            let fy = -self.creep.f22_n * xi_y;
            // Creep forces are far from overflow, so the plain root is safe and
            // several times cheaper than `hypot`.
            let s = if tread_load_n > 0.0 {
                she_factor((fx * fx + fy * fy).sqrt(), mu * tread_load_n)
            } else {
                0.0
            };
            let (fx, fy) = (fx * s, fy * s);
            let t_gamma_n = (fx * xi_x + fy * xi_y).abs();
            WheelContact {
                xi_x,
                xi_y,
                fx_n: fx,
                fy_n: fy,
                t_gamma_n,
                flange,
                y_n: fy + flange.y_n,
                q_n: tread_load_n + flange_z,
                tread_load_n,
                // Off the flange its wear number is 0, and so its index.
                wear_index: wear_index(t_gamma_n) + wear_index(flange.t_gamma_n),
            }
        }
    }

    /// The state derivative, with `torque_n_m[i]` the yaw torque applied to
    /// wheelset `i` (and, reversed, to its bogie frame).
    pub fn derivatives(&self, x: &State, g: &Geometry, torque_n_m: &[f64; WHEELSETS]) -> State {
        self.derivatives_on(x, &self.track_loads(g), torque_n_m)
    }

    /// The part of the derivative that the track geometry sets alone: the
    /// body forces of cant deficiency and changing heading, and the track's
    /// share of every suspension deflection, creepage and wheel load. An
    /// integrator evaluates the derivative more often than the geometry
    /// changes (RK4: four stages on three geometries), so it works this
    /// out once per geometry and passes it to [`Vehicle::derivatives_on`].
    pub fn track_loads(&self, g: &Geometry) -> TrackLoads {
        let v = self.speed_mps;
        let mut f = [0.0; NQ];
        // Cant deficiency and the changing track heading, on every body.
        for body in 0..BODIES {
            let dof = match body {
                0 => CAR,
                b if b < 1 + BOGIES => bogie_dof(b - 1),
                b => wheelset_dof(b - 1 - BOGIES),
            };
            let p = &g.points[body];
            let (sin, cos) = g.cant_sin_cos[body];
            f[dof] += self.inertia[dof] * (v * v * p.curvature_1pm * cos - self.gravity_mps2 * sin);
            f[dof + 1] += self.inertia[dof + 1] * v * v * p.curvature_slope_1pm2;
        }
        let between = |a: &TrackPoint, b: &TrackPoint| Between {
            offset_m: Track::offset_between(a, b),
            offset_rate_mps: v * Track::offset_between_rate(a, b),
            heading_rad: Track::heading_between(a, b),
            heading_rate_radps: v * (b.curvature_1pm - a.curvature_1pm),
        };
        TrackLoads {
            body_n: f,
            contact: std::array::from_fn(|i| {
                let k = wheelset_body(i);
                self.contact_terms(&g.points[k], g.cant_sin_cos[k])
            }),
            primary: std::array::from_fn(|i| {
                between(
                    &g.points[bogie_body(bogie_of(i))],
                    &g.points[wheelset_body(i)],
                )
            }),
            // The suspended load leans with a wheelset's rolled rails.
            lean_n: std::array::from_fn(|i| -self.suspended_axle_load_n * g.cross_level_sin[i]),
            secondary: std::array::from_fn(|j| between(&g.points[0], &g.points[bogie_body(j)])),
        }
    }

    /// The state derivative on the geometry whose [`Vehicle::track_loads`]
    /// are `t`; equal, bit for bit, to [`Vehicle::derivatives`] on it.
    pub fn derivatives_on(
        &self,
        x: &State,
        t: &TrackLoads,
        torque_n_m: &[f64; WHEELSETS],
    ) -> State {
        let q = |k: usize| x[k];
        let qd = |k: usize| x[NQ + k];
        let mut f = t.body_n;

        // Wheel-rail contact and the primary suspension.
        for (i, &torque) in torque_n_m.iter().enumerate() {
            let j = bogie_of(i);
            let d = if i % 2 == 0 {
                self.semi_wheelbase_m
            } else {
                -self.semi_wheelbase_m
            };
            let (w, b) = (wheelset_dof(i), bogie_dof(j));
            let c = self.contact_with(i, x, &t.contact[i]);
            let creep_fy = c.left.fy_n + c.right.fy_n;
            let creep_mz =
                self.contact_half_spacing_m * (c.right.fx_total_n() - c.left.fx_total_n());

            let tp = &t.primary[i];
            let dy = q(w) + tp.offset_m - q(b) - d * q(b + 1);
            let dyd = qd(w) + tp.offset_rate_mps - qd(b) - d * qd(b + 1);
            let dpsi = q(w + 1) + tp.heading_rad - q(b + 1);
            let dpsid = qd(w + 1) - tp.heading_rate_radps - qd(b + 1);
            let fp = -self.primary_lateral_n_per_m * dy - self.primary_lateral_n_s_per_m * dyd;
            let mut mp =
                -self.primary_yaw_n_m_per_rad * dpsi - self.primary_yaw_n_m_s_per_rad * dpsid;
            if let Some((lo, hi, k)) = self.steering_stops {
                // dpsi is the wheelset's yaw relative to its bogie.
                if dpsi > hi {
                    mp -= k * (dpsi - hi);
                } else if dpsi < lo {
                    mp -= k * (dpsi - lo);
                }
            }
            if let Some((at, k)) = self.jammed[i] {
                mp -= k * (dpsi - at);
            }

            f[w] += creep_fy + c.flange_n + fp + t.lean_n[i];
            f[w + 1] += creep_mz + mp + torque;
            f[b] -= fp;
            f[b + 1] += -mp - d * fp - torque;
        }

        // The secondary suspension.
        for j in 0..BOGIES {
            let dd = if j == 0 {
                self.bogie_half_distance_m
            } else {
                -self.bogie_half_distance_m
            };
            let b = bogie_dof(j);
            let ts = &t.secondary[j];
            let dy = q(b) + ts.offset_m - q(CAR) - dd * q(CAR + 1);
            let dyd = qd(b) + ts.offset_rate_mps - qd(CAR) - dd * qd(CAR + 1);
            let dpsi = q(b + 1) + ts.heading_rad - q(CAR + 1);
            let dpsid = qd(b + 1) - ts.heading_rate_radps - qd(CAR + 1);
            let fs = -self.secondary_lateral_n_per_m * dy - self.secondary_lateral_n_s_per_m * dyd;
            let ms =
                -self.secondary_yaw_n_m_per_rad * dpsi - self.secondary_yaw_n_m_s_per_rad * dpsid;
            f[b] += fs;
            f[b + 1] += ms;
            f[CAR] -= fs;
            f[CAR + 1] += -ms - dd * fs;
        }

        let mut dx = State::zeros();
        for k in 0..NQ {
            dx[k] = x[NQ + k];
            dx[NQ + k] = f[k] / self.inertia[k];
        }
        dx
    }

    /// Whether a stiff spring acts on some wheelset's yaw, or is near: a
    /// locked mechanism (a jam), or a yaw relative to the bogie past 80 %
    /// of the way from the middle of the steering's range to an end stop.
    /// (At the end stops' 6 mrad, the 20 % left is 1.2 mrad: a tick's yaw
    /// at 1.2 rad/s, ten times what a runaway drive reaches.)
    pub fn stiff_yaw_spring_near(&self, x: &State, g: &Geometry) -> bool {
        if self.jammed.iter().any(Option::is_some) {
            return true;
        }
        let Some((lo, hi, _)) = self.steering_stops else {
            return false;
        };
        let (mid, half) = (0.5 * (lo + hi), 0.5 * (hi - lo));
        (0..WHEELSETS).any(|i| (self.yaw_rel_bogie(i, x, g) - mid).abs() > 0.8 * half)
    }

    /// Yaw angle of wheelset `i` relative to its bogie frame.
    pub fn yaw_rel_bogie(&self, i: usize, x: &State, g: &Geometry) -> f64 {
        let j = bogie_of(i);
        x[wheelset_dof(i) + 1]
            + Track::heading_between(&g.points[bogie_body(j)], &g.points[wheelset_body(i)])
            - x[bogie_dof(j) + 1]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::baseline_segments;

    fn vehicle(variant: Variant) -> Vehicle {
        Vehicle::new(
            &VehicleParams::default(),
            &ContactParams::default(),
            variant,
            75.0 / 3.6,
        )
    }

    #[test]
    fn at_rest_on_straight_track_nothing_moves() {
        let v = vehicle(Variant::Conventional);
        let dx = v.derivatives(&State::zeros(), &v.straight_geometry(), &[0.0; 4]);
        assert_eq!(dx, State::zeros());
    }

    /// A wheelset pressed against the left rail with a steep positive
    /// angle of attack, on a curvature that cancels the tread's rolling
    /// radius difference and with no flange radius offset: the flange's
    /// creep force saturates along its slope, upwards, and the flange
    /// point's own Y/Q is Nadal's limit. Q is the wheel's load, what the
    /// flange carries comes off the tread, and the flange wears.
    #[test]
    fn a_saturated_flange_sits_at_nadals_limit() {
        let contact = ContactParams {
            flange_radius_offset_m: 0.0,
            ..ContactParams::default()
        };
        let v = Vehicle::new(&VehicleParams::default(), &contact, Variant::Active, 20.0);
        let mut g = v.straight_geometry();
        let k = wheelset_body(0);
        let mut x = State::zeros();
        let y = v.flange_clearance_m + 0.5e-3;
        x[wheelset_dof(0)] = y;
        x[wheelset_dof(0) + 1] = 0.05;
        g.points[k].curvature_1pm = v.conicity * y / (v.wheel_radius_m * v.contact_half_spacing_m);
        let c = v.wheelset_contact(0, &x, &g.points[k], g.cant_sin_cos[k]);
        let f = c.left.flange;
        assert!(f.normal_n > 0.0 && c.right.flange.normal_n == 0.0);
        assert!(f.xi_x.abs() < 1e-15, "{}", f.xi_x);
        // Up the flange, at full friction.
        assert!((f.ft_n - v.friction_coefficient * f.normal_n).abs() < 1e-6 * f.normal_n);
        let (sin_d, cos_d) = v.flange_angle_sin_cos;
        let flange_y = -f.normal_n * sin_d + f.ft_n * cos_d;
        let flange_z = f.normal_n * cos_d + f.ft_n * sin_d;
        let nadal = contact.nadal_limit();
        assert!(
            (-flange_y / flange_z - nadal).abs() < 1e-9,
            "{}",
            -flange_y / flange_z
        );
        // The flange pushes the wheelset back, its creep against it.
        assert!((c.flange_n - flange_y).abs() < 1e-9);
        assert!(c.flange_n < 0.0);
        // Q is the load the wheel carries; the tread has what is left.
        assert!((c.left.q_n - c.left.tread_load_n - flange_z).abs() < 1e-6);
        assert!((c.left.y_n - c.left.fy_n - flange_y).abs() < 1e-6);
        assert!(c.left.tread_load_n < c.left.q_n - 1e3);
        assert!(c.left.wear_index > crate::contact::wear_index(c.left.t_gamma_n));
    }

    /// The flange point rolls on a larger radius: it slips backwards, and
    /// its longitudinal creep force yaws the wheelset away from the rail.
    #[test]
    fn the_flanges_longitudinal_creep_steers_the_wheelset_off_the_rail() {
        let v = vehicle(Variant::Conventional);
        let g = v.straight_geometry();
        let k = wheelset_body(0);
        let mut x = State::zeros();
        x[wheelset_dof(0)] = v.flange_clearance_m + 1e-3;
        let c = v.wheelset_contact(0, &x, &g.points[k], g.cant_sin_cos[k]);
        let f = c.left.flange;
        let expect = c.left.xi_x - v.flange_radius_offset_m / v.wheel_radius_m;
        assert!((f.xi_x - expect).abs() < 1e-15);
        assert!(f.fx_n > 0.0);
        // Yaw moment b0 (F_right - F_left): clockwise, away from the left rail.
        let no_flange = v.contact_half_spacing_m * (c.right.fx_n - c.left.fx_n);
        let with = v.contact_half_spacing_m * (c.right.fx_total_n() - c.left.fx_total_n());
        assert!(with < no_flange);
    }

    #[test]
    fn a_wheelset_follows_its_rails_not_the_design_line() {
        // Rails shifted 2 mm to the left: a wheelset 2 mm to the left sees
        // the contact of a centred wheelset on smooth track, and reads 0.
        let v = vehicle(Variant::Active);
        let smooth = v.straight_geometry();
        let mut shifted = smooth;
        let k = wheelset_body(0);
        shifted.points[k].rail.alignment_m = 2e-3;
        let mut x = State::zeros();
        x[wheelset_dof(0)] = 2e-3;
        let a = v.wheelset_contact(0, &x, &shifted.points[k], shifted.cant_sin_cos[k]);
        let b = v.wheelset_contact(
            0,
            &State::zeros(),
            &smooth.points[k],
            smooth.cant_sin_cos[k],
        );
        assert_eq!(a, b);
        assert_eq!(v.in_rails(0, &x, &shifted.points[k]).0, 0.0);
        // Past the clearance of the actual rails, not of the design line.
        x[wheelset_dof(0)] = 2e-3 + v.flange_clearance_m + 1e-4;
        let c = v.wheelset_contact(0, &x, &shifted.points[k], shifted.cant_sin_cos[k]);
        assert!((c.flange_n + v.flange_stiffness_n_per_m * 1e-4).abs() < 1e-6);
    }

    #[test]
    fn rails_rolled_by_cross_level_push_the_whole_axle_load_down_the_slope() {
        // At rest on straight track whose rails under wheelset 1 roll left
        // high by 2 mrad: the wheelset's own weight and the load the primary
        // suspension puts on it both lean, 2 Q0 sin φ in all.
        let v = vehicle(Variant::Conventional);
        let track = Track::new(&baseline_segments()).unwrap();
        let mut g = v.geometry(&track, 20.0);
        let k = wheelset_body(0);
        let phi: f64 = 2e-3;
        g.points[k].rail.cross_level_rad = phi;
        g.cant_sin_cos[k] = phi.sin_cos();
        g.cross_level_sin[0] = phi.sin();
        let dx = v.derivatives(&State::zeros(), &g, &[0.0; 4]);
        let w = wheelset_dof(0);
        let expect = -2.0 * v.wheel_load_n * phi.sin() / v.inertia[w];
        assert!(
            (dx[NQ + w] - expect).abs() < 1e-9,
            "{} {expect}",
            dx[NQ + w]
        );
        // The other wheelsets feel nothing.
        assert_eq!(dx[NQ + wheelset_dof(1)], 0.0);
    }

    #[test]
    fn pure_rolling_offset_zeroes_the_longitudinal_creepage() {
        // With y = b0 r0 κ / λ and no yaw rate, ξx = b0 κ - λ y / r0 = 0.
        let v = vehicle(Variant::Active);
        let track = Track::new(&baseline_segments()).unwrap();
        let g = v.geometry(&track, 500.0);
        let kappa = g.points[wheelset_body(0)].curvature_1pm;
        let mut x = State::zeros();
        x[wheelset_dof(0)] = v.contact_half_spacing_m * v.wheel_radius_m * kappa / v.conicity;
        let c = v.wheelset_contact(
            0,
            &x,
            &g.points[wheelset_body(0)],
            g.cant_sin_cos[wheelset_body(0)],
        );
        assert!(c.left.xi_x.abs() < 1e-15 && c.right.xi_x.abs() < 1e-15);
        assert_eq!(c.flange_n, 0.0);
    }

    #[test]
    fn creep_steers_an_offset_wheelset_back_and_yaw_makes_it_drift() {
        let v = vehicle(Variant::Active);
        let g = v.straight_geometry();
        // Offset to the left: the left wheel rolls on a larger radius, runs
        // ahead and yaws the wheelset clockwise (negative), back to centre.
        let mut x = State::zeros();
        x[wheelset_dof(0)] = 1e-3;
        let c = v.wheelset_contact(
            0,
            &x,
            &g.points[wheelset_body(0)],
            g.cant_sin_cos[wheelset_body(0)],
        );
        let mz = v.contact_half_spacing_m * (c.right.fx_n - c.left.fx_n);
        assert!(mz < 0.0);
        // Yawed to the left and rolling forwards: the creep force pushes the
        // wheelset to the left, where it is heading.
        let mut x = State::zeros();
        x[wheelset_dof(0) + 1] = 1e-3;
        let c = v.wheelset_contact(
            0,
            &x,
            &g.points[wheelset_body(0)],
            g.cant_sin_cos[wheelset_body(0)],
        );
        assert!(c.left.fy_n > 0.0 && c.right.fy_n > 0.0);
    }

    #[test]
    fn unbalanced_acceleration_loads_the_outer_wheel_and_saturates_it_later() {
        // Steep yaw in the curve saturates both wheels: the loaded outer
        // (left) wheel then carries more force, in the ratio of the loads.
        let v = vehicle(Variant::Conventional);
        let track = Track::new(&baseline_segments()).unwrap();
        let g = v.geometry(&track, 500.0);
        let k = wheelset_body(0);
        let mut x = State::zeros();
        x[wheelset_dof(0) + 1] = 0.02;
        let c = v.wheelset_contact(0, &x, &g.points[k], g.cant_sin_cos[k]);
        let (sin, cos) = g.cant_sin_cos[k];
        let a = v.speed_mps.powi(2) / 300.0 * cos - 9.81 * sin;
        let shift = v.load_transfer_n_per_mps2 * a;
        // Independent: (7000 kg * 1.6 m + 1900 kg * 0.6 m + 1400 kg * 0.43 m) / 1.5 m.
        assert!(
            (v.load_transfer_n_per_mps2 - (7000.0 * 1.6 + 1900.0 * 0.6 + 1400.0 * 0.43) / 1.5)
                .abs()
                < 1e-9
        );
        assert!(shift > 0.0);
        let ratio = c.left.fy_n.hypot(c.left.fx_n) / c.right.fy_n.hypot(c.right.fx_n);
        let expect = (v.wheel_load_n + shift) / (v.wheel_load_n - shift);
        assert!((ratio - expect).abs() < 0.01, "{ratio} vs {expect}");
    }

    #[test]
    fn steering_stops_act_between_wheelset_and_bogie_beyond_their_range() {
        let v = vehicle(Variant::Active).with_steering_stops(-0.005, 0.005, 1e6);
        let g = v.straight_geometry();
        let iw = v.inertia[wheelset_dof(1) + 1];
        let kp = v.primary_yaw_n_m_per_rad;
        for (psi, stop) in [(0.004, 0.0), (0.007, -1e6 * 0.002), (-0.006, 1e6 * 0.001)] {
            let mut x = State::zeros();
            x[wheelset_dof(1) + 1] = psi;
            // Zero speed terms: the yaw creep moment is from ψ̇ and y only.
            let dx = v.derivatives(&x, &g, &[0.0; 4]);
            let m = dx[NQ + wheelset_dof(1) + 1] * iw;
            assert!((m - (-kp * psi + stop)).abs() < 1e-6, "ψ = {psi}: {m}");
        }
    }

    #[test]
    fn flange_spring_acts_only_beyond_the_clearance() {
        let v = vehicle(Variant::Conventional);
        let g = v.straight_geometry();
        let mut x = State::zeros();
        for (y, expect) in [
            (0.007, 0.0),
            (0.0085, -30e6 * 0.001),
            (-0.0085, 30e6 * 0.001),
        ] {
            x[wheelset_dof(2)] = y;
            let c = v.wheelset_contact(
                2,
                &x,
                &g.points[wheelset_body(2)],
                g.cant_sin_cos[wheelset_body(2)],
            );
            assert!(
                (c.flange_n - expect).abs() < 1e-6,
                "y = {y}: {}",
                c.flange_n
            );
        }
    }

    #[test]
    fn yaw_torque_is_equal_and_opposite_on_wheelset_and_bogie() {
        let v = vehicle(Variant::Active);
        let dx = v.derivatives(
            &State::zeros(),
            &v.straight_geometry(),
            &[1000.0, 0.0, 0.0, 0.0],
        );
        let iw = v.inertia[wheelset_dof(0) + 1];
        let ib = v.inertia[bogie_dof(0) + 1];
        assert!((dx[NQ + wheelset_dof(0) + 1] * iw - 1000.0).abs() < 1e-9);
        assert!((dx[NQ + bogie_dof(0) + 1] * ib + 1000.0).abs() < 1e-9);
        // Nothing else is pushed at the instant of application.
        for k in 0..NQ {
            if k != wheelset_dof(0) + 1 && k != bogie_dof(0) + 1 {
                assert_eq!(dx[NQ + k], 0.0, "dof {}", DOF_NAMES[k]);
            }
        }
    }

    #[test]
    fn bodies_placed_on_the_curve_centre_line_feel_the_versine_in_the_secondary() {
        // All bodies on the centre line of the circular curve with zero yaw:
        // the bogies lie κ L²/2 inside the car body's chord, so the secondary
        // springs pull the car body inwards (towards -y).
        let v = vehicle(Variant::Conventional);
        let track = Track::new(&baseline_segments()).unwrap();
        let g = v.geometry(&track, 500.0);
        let dx = v.derivatives(&State::zeros(), &g, &[0.0; 4]);
        let l = v.bogie_half_distance_m;
        let spring = 2.0 * v.secondary_lateral_n_per_m * (-l * l / 600.0);
        let phi = (0.152_f64 / 1.5).asin();
        let unbalanced =
            v.inertia[CAR] * (v.speed_mps.powi(2) / 300.0 * phi.cos() - 9.81 * phi.sin());
        let expect = (spring + unbalanced) / v.inertia[CAR];
        assert!(
            (dx[NQ + CAR] - expect).abs() < 1e-6,
            "{} {}",
            dx[NQ + CAR],
            expect
        );
    }
}
