//! Configuration of the physics world: the ball, the air, the arm's position motors, the
//! ground and the solver. Plain `pub` fields, serde with `deny_unknown_fields`, the default
//! written in each field's doc comment; [`WorldConfig::validate`] checks it once before a
//! [`crate::World`] is built from it.

use catchds_robot::ARM_DOF;
use serde::{Deserialize, Serialize};

/// What is wrong with a [`WorldConfig`].
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ConfigError {
    /// A number that must be finite and positive is not.
    #[error("{field} is {value}: it must be a finite number > 0 (SI units)")]
    NotPositive {
        /// Path of the field, e.g. `ball.radius_m`.
        field: String,
        /// The value found.
        value: f64,
    },
    /// A number that must be finite and non-negative is not.
    #[error("{field} is {value}: it must be a finite number ≥ 0 (SI units)")]
    Negative {
        /// Path of the field.
        field: String,
        /// The value found.
        value: f64,
    },
    /// A number that must be finite is not.
    #[error("{field} is {value}: write a finite number")]
    NonFinite {
        /// Path of the field.
        field: String,
        /// The value found.
        value: f64,
    },
}

/// The ball: a rigid sphere with quadratic air drag F = −½ ρ C_d A |v| v, A = π r².
/// Defaults are close to a tennis ball.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BallConfig {
    /// Radius \[m\] (default: `0.033`).
    pub radius_m: f64,
    /// Mass \[kg\] (default: `0.058`).
    pub mass_kg: f64,
    /// Restitution coefficient, 0 = no bounce, 1 = elastic (default: `0.7`).
    pub restitution: f64,
    /// Coulomb friction coefficient (default: `0.6`).
    pub friction: f64,
    /// Drag coefficient C_d; 0 turns drag off (default: `0.55`).
    pub drag_coefficient: f64,
    /// Air density ρ [kg/m³] (default: `1.2`, air at 20 °C at sea level).
    pub air_density_kg_m3: f64,
}

impl Default for BallConfig {
    fn default() -> Self {
        Self {
            radius_m: 0.033,
            mass_kg: 0.058,
            restitution: 0.7,
            friction: 0.6,
            drag_coefficient: 0.55,
            air_density_kg_m3: 1.2,
        }
    }
}

impl BallConfig {
    /// The drag constant k of the acceleration a_drag = −k |v| v [1/m]:
    /// k = ½ ρ C_d π r² / m.
    pub fn drag_per_mass(&self) -> f64 {
        0.5 * self.air_density_kg_m3 * self.drag_coefficient * std::f64::consts::PI * self.radius_m.powi(2)
            / self.mass_kg
    }
}

/// The arm's joint position motors (one per arm joint, board joints 0–6).
///
/// Each joint runs Rapier's implicit PD motor in *acceleration* form
/// (q̈ = k (q* − q) + c (q̇* − q̇) on the joint's own effective inertia), with its torque
/// bounded by `max_torque_nm`. The target q* is not the raw command: it moves towards the
/// (clamped) command at no more than `max_speed_rad_s`, and q̇* is that ramp's speed, so a
/// 20 ms command stream is followed without lag and a step is taken at the speed limit.
/// An integral term (like the iCub's own position PIDs) trims the steady error gravity
/// leaves a PD with: b += k_i (q* − q) dt each 1 ms, |b| ≤ `integral_limit_rad`, and the
/// motor aims at q* + b.
///
/// Tuning (20° step in all 7 joints at once from the rest posture, 4 rad/s ramp, measured;
/// "settled" = every joint within 1° from then on):
/// ω = 80, ζ = 1.5, no integral: 1.02 s, 1.7° gravity sag left; ω = 120, ζ = 1, k_i = 30:
/// 0.36 s (integral-driven oscillation); ω = 120, k_i = 10: 0.28 s; **ω = 200, ζ = 1.5,
/// k_i = 5: 0.10 s** (the ramp itself takes 0.087 s), 0.47° worst after the ramp, 0.004°
/// after 1 s; ω = 300: same settling. The defaults are ω = 200 rad/s, ζ = 1.5
/// (k = ω², c = 2ζω).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotorConfig {
    /// PD stiffness k [1/s²] (default: `40000.0`).
    pub stiffness: f64,
    /// PD damping c [1/s] (default: `600.0`).
    pub damping: f64,
    /// Integral gain k_i [1/s]; 0 turns the integral term off (default: `5.0`).
    pub integral_gain: f64,
    /// Bound of the integral term |b| \[rad\] (anti-windup) (default: `0.2`).
    pub integral_limit_rad: f64,
    /// Torque bound per joint [N·m] (default: `[40, 40, 20, 20, 5, 5, 5]`, shoulder to wrist).
    pub max_torque_nm: [f64; ARM_DOF],
    /// Speed bound of the target ramp per joint [rad/s] (default: `[4.0; 7]`, ≈ 230°/s).
    pub max_speed_rad_s: [f64; ARM_DOF],
}

impl Default for MotorConfig {
    fn default() -> Self {
        Self {
            stiffness: 40000.0,
            damping: 600.0,
            integral_gain: 5.0,
            integral_limit_rad: 0.2,
            max_torque_nm: [40.0, 40.0, 20.0, 20.0, 5.0, 5.0, 5.0],
            max_speed_rad_s: [4.0; ARM_DOF],
        }
    }
}

/// The hand's contact surfaces: the palm box and the finger links (see [`crate::hand`]).
///
/// Palm and fingers use restitution 0 combined by `Min` (whatever the ball's restitution, a
/// ball hitting the hand does not bounce off it: the contact is plastic, like a ball landing
/// in a gloved hand) and their friction combined by `Max` (the grippy hand wins over the
/// ball's own coefficient), so μ = `friction` for every ball–hand contact. These rules are
/// what the catch detector's force-closure test ([`crate::grasp`]) takes μ from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HandConfig {
    /// Build the 10 finger segments (kinematic capsules driven by the 9 hand joints); `false`
    /// leaves only the palm box, e.g. to measure what the fingers cost (default: `true`).
    pub fingers: bool,
    /// Coulomb friction of the palm and finger surfaces, combined with the ball's by `Max`
    /// (default: `1.0`).
    pub friction: f64,
    /// Restitution of the palm and finger surfaces, combined with the ball's by `Min`
    /// (default: `0.0`: a ball hitting the hand does not bounce).
    pub restitution: f64,
    /// The finger segments are simulated only while the ball is within this distance of
    /// the palm origin (or grasped); farther away they sleep, costing nothing, and cannot
    /// be touched. 0 keeps them always awake \[m\] (default: `0.4`).
    pub finger_wake_distance_m: f64,
    /// The tactile skin over the palm and the finger pads (see [`SkinConfig`] and
    /// `physics/CONTACT.md`).
    pub skin: SkinConfig,
}

/// The iCub's tactile skin on the palm and the fingers, as a contact model: a compliant
/// layer that takes rolling energy from a ball, which a rigid contact keeps. The model and
/// its limits are in `physics/CONTACT.md`.
///
/// Rapier has no rolling friction. Before every 1 ms step, each hand part the ball pressed
/// on in the last step (normal impulse N·dt) adds a couple to the ball, up to
/// τ = μ_r r N on the ball's rolling relative to that part (its spin less the part's, less
/// the spin about the normal; r the ball's radius). The couple asked for is the one that,
/// under the rolling contact, would stop that rolling within the step and hold the ball
/// against the tangential pull of gravity and drag. Rapier's contacts then share it out
/// between the ball's spin and its speed along the surface. A ball resting on a surface
/// tilted by θ stays put when μ_r ≥ tan θ, and one rolling down it at v stops within
/// v² / (2 · 5/7 g (μ_r cos θ − sin θ)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SkinConfig {
    /// Rolling-resistance coefficient μ_r of the skin, the lever arm of the normal force
    /// ahead of the contact over the ball's radius; 0 is the rigid palm (default: `0.3`).
    ///
    /// No measured figure exists for a ball on the iCub skin. The value comes from the
    /// layer's geometry: the skin's dielectric is a soft silicone foam about 2 mm thick
    /// over the taxels (Schmitz et al., IEEE T-RO 27(3), 2011; Maiolino et al., IEEE
    /// Sensors J. 13(10), 2013, for the later fabric layer). A ball arriving at catching
    /// speed presses the layer through, and a layer that recovers slowly leaves the ball
    /// in its own dimple: rolling out means climbing the dimple's rim, a lever arm of the
    /// contact's half-width a = √(2 r δ), so μ_r ≈ a / r = √(2δ / r) = 0.35 for δ = 2 mm
    /// and r = 33 mm. 0.3 is under that, the layer not quite pressed through. A fully
    /// elastic layer with Tabor's hysteresis model (Proc. R. Soc. A 229, 1955) gives
    /// μ_r = (3/16) α a/r, about 0.05 for a loss fraction α of 0.8. 0.3 also holds a ball
    /// on a palm tilted 15° (tan 15° = 0.27). `physics/CONTACT.md` gives the catch rates
    /// from 0.05 to 0.5.
    pub rolling_resistance: f64,
    /// The finger segments get the skin's rolling resistance too, not only the palm
    /// (default: `false`; `physics/CONTACT.md` has the catch rates either way).
    pub on_fingers: bool,
    /// The upper bound of issue 6, not a material: the ball's spin is set to the palm's at
    /// every step it touches the palm, as a skin that stops all rolling would. Replaces
    /// `rolling_resistance` on the palm (default: `false`).
    pub no_roll_bound: bool,
    /// Natural frequency of Rapier's contact softness for the ball's contacts with the
    /// robot (the palm, the arm links), the only contacts between two moving bodies in this
    /// world \[Hz\] (default: `30.0`, Rapier's own default, as before the skin was modelled:
    /// no measured modulus of the skin's foam was found to set it from).
    pub contact_frequency_hz: f64,
    /// Damping ratio of that softness (default: `10.0`, Rapier's own default).
    pub contact_damping_ratio: f64,
}

impl Default for SkinConfig {
    fn default() -> Self {
        Self {
            rolling_resistance: 0.3,
            on_fingers: false,
            no_roll_bound: false,
            contact_frequency_hz: 30.0,
            contact_damping_ratio: 10.0,
        }
    }
}

impl Default for HandConfig {
    fn default() -> Self {
        Self {
            fingers: true,
            friction: 1.0,
            restitution: 0.0,
            finger_wake_distance_m: 0.4,
            skin: SkinConfig::default(),
        }
    }
}

/// Everything a [`crate::World`] is built from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// The ball (default: see [`BallConfig`]).
    pub ball: BallConfig,
    /// The arm motors (default: see [`MotorConfig`]).
    pub motor: MotorConfig,
    /// The hand's fingers and contact material (default: see [`HandConfig`]).
    pub hand: HandConfig,
    /// Height of the ground plane in the root frame \[m\] (default: `-0.6`: the root frame's
    /// origin is on the torso-pitch axis, about 0.6 m above the soles of a standing iCub).
    pub ground_z_m: f64,
    /// Gravity along −z [m/s²] (default: `9.81`).
    pub gravity_m_s2: f64,
    /// Rapier solver iterations (substeps) per 1 ms step (default: `1`). Measured: 1, 2 and 4
    /// give the same arm step response (within 1° after 0.10 s); drag-free flight error over
    /// 1 s is 0.08 mm with 1–2 and 0.45 mm with 4 (f32 rounding per substep); every test
    /// (catching, CCD over 1,000 throws, long random runs) passes with 1. Rapier rebuilds the
    /// arm's mass matrix every substep, so 2 costs about 1.6× the time of 1 per step and 4
    /// about 3× (see [`crate::bench_breakdown`]).
    pub solver_iterations: usize,
    /// Time the arm holds its rest posture inside [`crate::World::new`] before the clock
    /// starts, so the motors' integral terms already carry the gravity load \[s\]
    /// (default: `0.5`).
    pub settle_s: f64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            ball: BallConfig::default(),
            motor: MotorConfig::default(),
            hand: HandConfig::default(),
            ground_z_m: -0.6,
            gravity_m_s2: 9.81,
            solver_iterations: 1,
            settle_s: 0.5,
        }
    }
}

fn positive(field: impl Fn() -> String, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::NotPositive {
            field: field(),
            value,
        })
    }
}

fn non_negative(field: impl Fn() -> String, value: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(ConfigError::Negative {
            field: field(),
            value,
        })
    }
}

impl WorldConfig {
    /// Checks every number (finite, and positive where a zero would make no sense).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let b = &self.ball;
        positive(|| "ball.radius_m".into(), b.radius_m)?;
        positive(|| "ball.mass_kg".into(), b.mass_kg)?;
        non_negative(|| "ball.restitution".into(), b.restitution)?;
        non_negative(|| "ball.friction".into(), b.friction)?;
        non_negative(|| "ball.drag_coefficient".into(), b.drag_coefficient)?;
        non_negative(|| "ball.air_density_kg_m3".into(), b.air_density_kg_m3)?;
        let m = &self.motor;
        positive(|| "motor.stiffness".into(), m.stiffness)?;
        non_negative(|| "motor.damping".into(), m.damping)?;
        non_negative(|| "motor.integral_gain".into(), m.integral_gain)?;
        non_negative(|| "motor.integral_limit_rad".into(), m.integral_limit_rad)?;
        for i in 0..ARM_DOF {
            positive(|| format!("motor.max_torque_nm[{i}]"), m.max_torque_nm[i])?;
            positive(|| format!("motor.max_speed_rad_s[{i}]"), m.max_speed_rad_s[i])?;
        }
        non_negative(|| "hand.friction".into(), self.hand.friction)?;
        non_negative(|| "hand.restitution".into(), self.hand.restitution)?;
        non_negative(
            || "hand.finger_wake_distance_m".into(),
            self.hand.finger_wake_distance_m,
        )?;
        let skin = &self.hand.skin;
        non_negative(|| "hand.skin.rolling_resistance".into(), skin.rolling_resistance)?;
        positive(
            || "hand.skin.contact_frequency_hz".into(),
            skin.contact_frequency_hz,
        )?;
        positive(
            || "hand.skin.contact_damping_ratio".into(),
            skin.contact_damping_ratio,
        )?;
        if !self.ground_z_m.is_finite() {
            return Err(ConfigError::NonFinite {
                field: "ground_z_m".into(),
                value: self.ground_z_m,
            });
        }
        non_negative(|| "gravity_m_s2".into(), self.gravity_m_s2)?;
        positive(|| "solver_iterations".into(), self.solver_iterations as f64)?;
        non_negative(|| "settle_s".into(), self.settle_s)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_round_trip_through_toml() {
        let c = WorldConfig::default();
        c.validate().unwrap();
        let text = toml::to_string(&c).unwrap();
        let back: WorldConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn unknown_fields_and_bad_numbers_are_refused() {
        assert!(toml::from_str::<WorldConfig>("[ball]\nradius = 0.03\n").is_err());
        let partial: WorldConfig = toml::from_str("[ball]\ndrag_coefficient = 0.0\n").unwrap();
        assert_eq!(partial.ball.drag_coefficient, 0.0);
        assert_eq!(partial.ball.radius_m, 0.033);
        let mut c = WorldConfig::default();
        c.ball.mass_kg = 0.0;
        assert!(
            matches!(c.validate(), Err(ConfigError::NotPositive { field, .. }) if field == "ball.mass_kg")
        );
        let mut c = WorldConfig::default();
        c.motor.max_speed_rad_s[3] = f64::NAN;
        assert!(c.validate().is_err());
    }

    #[test]
    fn drag_constant_matches_the_formula() {
        let b = BallConfig::default();
        // ½ · 1.2 · 0.55 · π · 0.033² / 0.058
        let expected = 0.5 * 1.2 * 0.55 * std::f64::consts::PI * 0.033 * 0.033 / 0.058;
        assert!((b.drag_per_mass() - expected).abs() < 1e-12);
        assert!((b.drag_per_mass() - 0.019_45).abs() < 1e-4);
    }
}
