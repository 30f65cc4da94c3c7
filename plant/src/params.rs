//! The vehicle and contact parameters, with the project's baseline (the
//! paper's Table 1 plus `shared/notes/vehicle-model-baseline.md`) as the
//! default of every field.

use rt_core::param::{check_positive, check_range, ParamError};
use serde::{Deserialize, Serialize};

/// Which bogie the car runs on. Both are passive in `plant`; the active one
/// differs by its wheel profile (conicity) and, elsewhere, by its actuators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// The conventional bogie: conicity 0.05 by default, no actuators.
    Conventional,
    /// The active steering bogie: conicity 0.2 by default, actuators.
    Active,
}

impl Variant {
    /// The lower-case name used in reports.
    pub fn name(self) -> &'static str {
        match self {
            Variant::Conventional => "conventional",
            Variant::Active => "active",
        }
    }
}

/// Masses, inertias, dimensions and suspensions of the car.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct VehicleParams {
    /// Car body mass (Table 1: 28 t).
    pub car_body_mass_kg: f64,
    /// Car body yaw inertia (Table 1: 90 000 kg m^2; the baseline notes that
    /// this looks about ten times low for a 20 m body).
    pub car_body_yaw_inertia_kg_m2: f64,
    /// Bogie frame mass (Table 1: 3.8 t).
    pub bogie_mass_kg: f64,
    /// Bogie frame yaw inertia (Table 1: 3800 kg m^2).
    pub bogie_yaw_inertia_kg_m2: f64,
    /// Wheelset mass (Table 1: 1.4 t).
    pub wheelset_mass_kg: f64,
    /// Wheelset yaw inertia (Table 1: 965 kg m^2).
    pub wheelset_yaw_inertia_kg_m2: f64,
    /// Half the wheelbase of a bogie (Table 1: 2.1 m wheelbase).
    pub semi_wheelbase_m: f64,
    /// Half the distance between bogie centres (Table 1: 13.8 m).
    pub bogie_half_distance_m: f64,
    /// Nominal rolling radius r0.
    pub wheel_radius_m: f64,
    /// Half the track gauge, `a` in Eq. (7).
    pub half_gauge_m: f64,
    /// Lateral half-distance of the two wheel-rail contact points, b0.
    pub contact_half_spacing_m: f64,
    /// Equivalent conicity of the conventional bogie's wheels.
    pub conicity_conventional: f64,
    /// Equivalent conicity of the active bogie's wheels.
    pub conicity_active: f64,
    /// Height of the car body's centre of mass above the rail (assumed:
    /// the paper gives none); used for the quasi-static load transfer.
    pub car_body_cg_height_m: f64,
    /// Height of a bogie frame's centre of mass above the rail (assumed).
    pub bogie_cg_height_m: f64,
    /// The primary suspension (wheelset to bogie frame).
    pub primary: PrimaryParams,
    /// The secondary suspension (bogie frame to car body, air springs).
    pub secondary: SecondaryParams,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            car_body_mass_kg: 28_000.0,
            car_body_yaw_inertia_kg_m2: 90_000.0,
            bogie_mass_kg: 3_800.0,
            bogie_yaw_inertia_kg_m2: 3_800.0,
            wheelset_mass_kg: 1_400.0,
            wheelset_yaw_inertia_kg_m2: 965.0,
            semi_wheelbase_m: 1.05,
            bogie_half_distance_m: 6.9,
            wheel_radius_m: 0.43,
            half_gauge_m: 0.7175,
            contact_half_spacing_m: 0.75,
            conicity_conventional: 0.05,
            conicity_active: 0.2,
            car_body_cg_height_m: 1.6,
            bogie_cg_height_m: 0.6,
            primary: PrimaryParams::default(),
            secondary: SecondaryParams::default(),
        }
    }
}

/// The primary suspension, per axle box (two per wheelset).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct PrimaryParams {
    /// Longitudinal stiffness per axle box (Table 1: 6.6 MN/m).
    pub longitudinal_stiffness_n_per_m: f64,
    /// Lateral stiffness per axle box (Table 1: 4.4 MN/m).
    pub lateral_stiffness_n_per_m: f64,
    /// Longitudinal damping per axle box (Table 1: 0).
    pub longitudinal_damping_n_s_per_m: f64,
    /// Lateral damping per axle box (Table 1: 0).
    pub lateral_damping_n_s_per_m: f64,
    /// Half the lateral spacing of the axle boxes, b1 (assumed 1.0 m); the
    /// primary yaw stiffness is 2 k_x b1^2.
    pub axle_box_half_spacing_m: f64,
}

impl Default for PrimaryParams {
    fn default() -> Self {
        Self {
            longitudinal_stiffness_n_per_m: 6.6e6,
            lateral_stiffness_n_per_m: 4.4e6,
            longitudinal_damping_n_s_per_m: 0.0,
            lateral_damping_n_s_per_m: 0.0,
            axle_box_half_spacing_m: 1.0,
        }
    }
}

/// The secondary suspension, per air spring (two per bogie).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct SecondaryParams {
    /// Longitudinal stiffness per air spring (Table 1: 0.167 MN/m).
    pub longitudinal_stiffness_n_per_m: f64,
    /// Lateral stiffness per air spring (Table 1: 0.167 MN/m).
    pub lateral_stiffness_n_per_m: f64,
    /// Longitudinal damping per air spring (Table 1: 0).
    pub longitudinal_damping_n_s_per_m: f64,
    /// Lateral damping per air spring (Table 1: 0.096 MN s/m).
    pub lateral_damping_n_s_per_m: f64,
    /// Half the lateral spacing of the air springs (assumed 1.0 m).
    pub half_spacing_m: f64,
}

impl Default for SecondaryParams {
    fn default() -> Self {
        Self {
            longitudinal_stiffness_n_per_m: 0.167e6,
            lateral_stiffness_n_per_m: 0.167e6,
            longitudinal_damping_n_s_per_m: 0.0,
            lateral_damping_n_s_per_m: 0.096e6,
            half_spacing_m: 1.0,
        }
    }
}

/// Wheel-rail contact: materials, friction, flange.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct ContactParams {
    /// Young's modulus of wheel and rail steel.
    pub youngs_modulus_pa: f64,
    /// Poisson's ratio of wheel and rail steel.
    pub poisson_ratio: f64,
    /// Crown radius of the rail head (the lateral curvature of the contact).
    pub rail_crown_radius_m: f64,
    /// Coefficient of friction for creep saturation (Shen-Hedrick-Elkins).
    pub friction_coefficient: f64,
    /// Lateral clearance before the flange touches the rail.
    pub flange_clearance_m: f64,
    /// Lateral stiffness of the flange contact beyond the clearance (the
    /// lateral component of its normal force per metre of penetration);
    /// 5 MN/m to 10 GN/m: softer, the wheel would run off the rail.
    pub flange_stiffness_n_per_m: f64,
    /// Damping of the flange contact on the rate of penetration (its
    /// lateral part, like the stiffness). Without it the flange's friction,
    /// which yaws the wheelset with a force that grows with the
    /// penetration, drives a 14 Hz oscillation of a wheelset held at its
    /// flange that grows without bound (the conventional vehicle in the
    /// paper's curve: 0.3 mm at 29 s). 10 kN s/m is 2.4 % of critical for
    /// a wheelset on the 30 MN/m flange; it damps that oscillation out.
    pub flange_damping_n_s_per_m: f64,
    /// Contact angle of the flange, from the horizontal: the second contact
    /// point's normal leans this far from the vertical (the Nadal limit
    /// uses it).
    pub flange_angle_deg: f64,
    /// How much larger the rolling radius at the flange contact is than
    /// the nominal one; the flange point then slips longitudinally by
    /// about this over r0. The paper gives no profile: 3 mm puts the
    /// conventional vehicle's front outer wheel at the paper's wear index
    /// (0.70 against 0.72). A real profile's jump at flange contact is
    /// often larger, and the wear grows steeply with it (5.4 at 12 mm):
    /// set it from the profile in use.
    pub flange_radius_offset_m: f64,
    /// Acceleration of gravity.
    pub gravity_mps2: f64,
    /// Lateral distance between the rails' contact points over which cant is
    /// measured: the cant angle is asin(cant / cant-base).
    pub cant_base_m: f64,
    /// Shift wheel load from the inner to the outer wheel with the
    /// unbalanced lateral acceleration (quasi-static roll moment of the
    /// masses above each wheelset over the contact spacing). It sets each
    /// wheel's friction limit μN; the creep coefficients stay those of the
    /// static load, as the baseline prescribes. Off: every wheel carries the
    /// static load.
    pub load_transfer: bool,
    /// Overrides the computed longitudinal creep coefficient f11 (0: compute
    /// from Hertz contact and Kalker's table).
    pub f11_n: f64,
    /// Overrides the computed lateral creep coefficient f22 (0: compute).
    pub f22_n: f64,
}

impl Default for ContactParams {
    fn default() -> Self {
        Self {
            youngs_modulus_pa: 210e9,
            poisson_ratio: 0.28,
            rail_crown_radius_m: 0.30,
            friction_coefficient: 0.3,
            flange_clearance_m: 0.0075,
            flange_stiffness_n_per_m: 30e6,
            flange_damping_n_s_per_m: 10e3,
            flange_angle_deg: 70.0,
            flange_radius_offset_m: 0.003,
            gravity_mps2: 9.81,
            cant_base_m: 1.5,
            load_transfer: true,
            f11_n: 0.0,
            f22_n: 0.0,
        }
    }
}

impl VehicleParams {
    /// Checks every field against its physical range; `prefix` is the TOML
    /// table the fields live in (e.g. `vehicle`).
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |name: &str| format!("{prefix}.{name}");
        // Bounds wide enough for any rail vehicle from a 1/5 scale model to
        // a locomotive, narrow enough to catch a unit slip.
        for (name, v, lo, hi) in [
            ("car-body-mass-kg", self.car_body_mass_kg, 100.0, 1e6),
            (
                "car-body-yaw-inertia-kg-m2",
                self.car_body_yaw_inertia_kg_m2,
                10.0,
                1e8,
            ),
            ("bogie-mass-kg", self.bogie_mass_kg, 10.0, 1e5),
            (
                "bogie-yaw-inertia-kg-m2",
                self.bogie_yaw_inertia_kg_m2,
                1.0,
                1e6,
            ),
            ("wheelset-mass-kg", self.wheelset_mass_kg, 10.0, 1e4),
            (
                "wheelset-yaw-inertia-kg-m2",
                self.wheelset_yaw_inertia_kg_m2,
                1.0,
                1e5,
            ),
        ] {
            check_range(&k(name), v, lo, hi)?;
        }
        check_range(&k("semi-wheelbase-m"), self.semi_wheelbase_m, 0.3, 3.0)?;
        check_range(
            &k("bogie-half-distance-m"),
            self.bogie_half_distance_m,
            self.semi_wheelbase_m * 2.0,
            15.0,
        )?;
        check_range(&k("wheel-radius-m"), self.wheel_radius_m, 0.1, 0.8)?;
        check_range(&k("half-gauge-m"), self.half_gauge_m, 0.3, 1.0)?;
        check_range(
            &k("contact-half-spacing-m"),
            self.contact_half_spacing_m,
            0.3,
            1.0,
        )?;
        check_range(
            &k("conicity-conventional"),
            self.conicity_conventional,
            0.005,
            0.6,
        )?;
        check_range(&k("conicity-active"), self.conicity_active, 0.005, 0.6)?;
        check_range(
            &k("car-body-cg-height-m"),
            self.car_body_cg_height_m,
            0.0,
            4.0,
        )?;
        check_range(&k("bogie-cg-height-m"), self.bogie_cg_height_m, 0.0, 2.0)?;
        let p = |name: &str| format!("{prefix}.primary.{name}");
        check_positive(
            &p("longitudinal-stiffness-n-per-m"),
            self.primary.longitudinal_stiffness_n_per_m,
            1e9,
        )?;
        check_positive(
            &p("lateral-stiffness-n-per-m"),
            self.primary.lateral_stiffness_n_per_m,
            1e9,
        )?;
        check_range(
            &p("longitudinal-damping-n-s-per-m"),
            self.primary.longitudinal_damping_n_s_per_m,
            0.0,
            1e8,
        )?;
        check_range(
            &p("lateral-damping-n-s-per-m"),
            self.primary.lateral_damping_n_s_per_m,
            0.0,
            1e8,
        )?;
        check_range(
            &p("axle-box-half-spacing-m"),
            self.primary.axle_box_half_spacing_m,
            0.3,
            1.5,
        )?;
        let s = |name: &str| format!("{prefix}.secondary.{name}");
        check_positive(
            &s("longitudinal-stiffness-n-per-m"),
            self.secondary.longitudinal_stiffness_n_per_m,
            1e9,
        )?;
        check_positive(
            &s("lateral-stiffness-n-per-m"),
            self.secondary.lateral_stiffness_n_per_m,
            1e9,
        )?;
        check_range(
            &s("longitudinal-damping-n-s-per-m"),
            self.secondary.longitudinal_damping_n_s_per_m,
            0.0,
            1e8,
        )?;
        check_range(
            &s("lateral-damping-n-s-per-m"),
            self.secondary.lateral_damping_n_s_per_m,
            0.0,
            1e8,
        )?;
        check_range(
            &s("half-spacing-m"),
            self.secondary.half_spacing_m,
            0.3,
            1.5,
        )?;
        Ok(())
    }

    /// The conicity of the given bogie variant.
    pub fn conicity(&self, variant: Variant) -> f64 {
        match variant {
            Variant::Conventional => self.conicity_conventional,
            Variant::Active => self.conicity_active,
        }
    }

    /// The static vertical load on one wheel: an eighth of the body, a
    /// quarter of a bogie and half a wheelset.
    pub fn static_wheel_load_n(&self, gravity_mps2: f64) -> f64 {
        (self.car_body_mass_kg / 8.0 + self.bogie_mass_kg / 4.0 + self.wheelset_mass_kg / 2.0)
            * gravity_mps2
    }
}

impl ContactParams {
    /// Nadal's limit of the derailment quotient Y/Q for the flange angle
    /// and friction coefficient in use: (tan δ - μ) / (1 + μ tan δ), the
    /// Y/Q at which a flange sliding up its rail with full friction is in
    /// equilibrium.
    pub fn nadal_limit(&self) -> f64 {
        let t = self.flange_angle_deg.to_radians().tan();
        let mu = self.friction_coefficient;
        (t - mu) / (1.0 + mu * t)
    }

    /// Checks every field against its physical range.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |name: &str| format!("{prefix}.{name}");
        check_range(&k("youngs-modulus-pa"), self.youngs_modulus_pa, 1e9, 1e12)?;
        check_range(&k("poisson-ratio"), self.poisson_ratio, 0.0, 0.49)?;
        check_range(
            &k("rail-crown-radius-m"),
            self.rail_crown_radius_m,
            0.05,
            10.0,
        )?;
        check_range(
            &k("friction-coefficient"),
            self.friction_coefficient,
            0.01,
            1.0,
        )?;
        check_range(
            &k("flange-clearance-m"),
            self.flange_clearance_m,
            0.001,
            0.05,
        )?;
        // Softer than 5 MN/m, a flange force of 50 kN presses the wheel more
        // than 10 mm past the clearance, a third of a flange's height: the
        // wheel would be running off the rail, where the model has no
        // contact to describe.
        check_range(
            &k("flange-stiffness-n-per-m"),
            self.flange_stiffness_n_per_m,
            5e6,
            1e10,
        )?;
        check_range(
            &k("flange-damping-n-s-per-m"),
            self.flange_damping_n_s_per_m,
            0.0,
            1e7,
        )?;
        check_range(&k("flange-angle-deg"), self.flange_angle_deg, 45.0, 85.0)?;
        check_range(
            &k("flange-radius-offset-m"),
            self.flange_radius_offset_m,
            0.0,
            0.05,
        )?;
        check_range(&k("gravity-mps2"), self.gravity_mps2, 1.0, 30.0)?;
        check_range(&k("cant-base-m"), self.cant_base_m, 1.0, 2.0)?;
        check_range(&k("f11-n"), self.f11_n, 0.0, 1e9)?;
        check_range(&k("f22-n"), self.f22_n, 0.0, 1e9)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_wheel_load_matches_the_baseline() {
        VehicleParams::default().validate("vehicle").unwrap();
        ContactParams::default().validate("contact").unwrap();
        // Baseline notes: "the static wheel load (about 50.5 kN)".
        let n = VehicleParams::default().static_wheel_load_n(9.81);
        assert!((n - 50_521.5).abs() < 1.0, "{n}");
    }

    #[test]
    fn nadal_and_prudhomme_limits_have_their_textbook_values() {
        // 70° and μ 0.3: (2.747 - 0.3) / (1 + 0.3 * 2.747) = 1.342.
        let n = ContactParams::default().nadal_limit();
        assert!((n - 1.3416).abs() < 1e-3, "{n}");
        // μ 0 gives tan δ.
        let c = ContactParams {
            friction_coefficient: 0.01,
            ..ContactParams::default()
        };
        assert!(c.nadal_limit() > 2.6);
        // 101 kN axle load: 10 + 33.7 = 43.7 kN.
        let l = LimitParams::default().prudhomme_limit_n(101.0e3);
        assert!((l - 43_666.7).abs() < 1.0, "{l}");
        LimitParams::default().validate("limits").unwrap();
    }

    #[test]
    fn an_out_of_range_value_names_its_full_key() {
        let mut v = VehicleParams::default();
        v.primary.lateral_stiffness_n_per_m = -1.0;
        let e = v.validate("vehicle").unwrap_err();
        assert_eq!(e.key, "vehicle.primary.lateral-stiffness-n-per-m");
        let v = VehicleParams {
            wheelset_mass_kg: 1e-300,
            ..VehicleParams::default()
        };
        assert_eq!(
            v.validate("vehicle").unwrap_err().key,
            "vehicle.wheelset-mass-kg"
        );
    }

    /// A flange softer than 5 MN/m would let the wheel run off the rail
    /// (the config's probe ran a wheelset 112 mm out on 1e-6 N/m).
    #[test]
    fn a_flange_too_soft_to_hold_the_wheel_on_the_rail_is_refused() {
        let soft = ContactParams {
            flange_stiffness_n_per_m: 1e6,
            ..ContactParams::default()
        };
        let e = soft.validate("contact").unwrap_err();
        assert_eq!(e.key, "contact.flange-stiffness-n-per-m");
        ContactParams {
            flange_stiffness_n_per_m: 5e6,
            ..ContactParams::default()
        }
        .validate("contact")
        .unwrap();
    }
}

/// `[limits]`: the track-force criteria a run is judged by (EN 14363's
/// quantities). Nadal's limit of Y/Q comes from `[contact]`'s flange angle
/// and friction ([`ContactParams::nadal_limit`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", deny_unknown_fields, default)]
pub struct LimitParams {
    /// α of Prud'homme's limit of the track-shifting force, α (10 + P0/3)
    /// kN with P0 the static axle load in kN: 1.0 for passenger vehicles
    /// (EN 14363 uses 0.85 for freight wagons).
    pub prudhomme_factor: f64,
    /// The largest wheel unloading ΔQ/Q0 allowed (EN 14363's 0.6).
    pub wheel_unloading: f64,
}

impl Default for LimitParams {
    fn default() -> Self {
        Self {
            prudhomme_factor: 1.0,
            wheel_unloading: 0.6,
        }
    }
}

impl LimitParams {
    /// Checks every field.
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        let k = |name: &str| format!("{prefix}.{name}");
        check_range(&k("prudhomme-factor"), self.prudhomme_factor, 0.1, 2.0)?;
        check_range(&k("wheel-unloading"), self.wheel_unloading, 0.05, 1.0)?;
        Ok(())
    }

    /// Prud'homme's limit for a static axle load of `axle_load_n`, in N.
    pub fn prudhomme_limit_n(&self, axle_load_n: f64) -> f64 {
        self.prudhomme_factor * (10e3 + axle_load_n / 3.0)
    }
}
