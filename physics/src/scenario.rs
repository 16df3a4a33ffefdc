//! Scenarios: the paper's three scenes as TOML files, seeded.
//!
//! Kim, Gribovskaya & Billard (Humanoids 2010) test the catcher on a ball thrown at the
//! robot, a ball rolling down a slope with obstacles and falling off its edge (Fig. 5), and a
//! ball bouncing on a wire pulled by a hand (Fig. 6). A [`Scenario`] is one of those scenes
//! ([`Scene`]) with the world, sensor and episode settings; [`crate::Sim::new`] turns it and
//! a seed into one episode. The same scenario and seed give the same initial conditions,
//! bit for bit (the scene draws from [`catchds_robot::rng::Rng`] stream 1 of the seed,
//! the sensors from stream 2, so changing the noise never changes the throw).
//!
//! # Files
//! TOML with `deny_unknown_fields` everywhere; every table and field is optional except
//! `[scene]` and its `kind`, and every default is written in the field's doc comment:
//! ```toml
//! [scene]
//! kind = "throw"            # "throw" | "slope" | "wire"
//! flight_time_s = [0.6, 1.0]
//! [sensors]
//! noise_std_m = 0.003
//! [episode]
//! max_duration_s = 3.0
//! [world.ball]
//! drag_coefficient = 0.55
//! ```
//! The built-ins ([`Scenario::builtin`]: `throw`, `slope`, `wire`) are
//! `physics/scenarios/*.toml`, compiled in. A scenario's name is not part of the file: it
//! is the built-in's name or the file's stem.
//!
//! Frames and units: iCub root frame (x backward, so "in front" is −x; y to the robot's
//! right; z up; origin on the torso-pitch axis, ground at z = −0.6 m by default); metres,
//! seconds, degrees only where a field name says `_deg`. A range `[lo, hi]` is sampled
//! uniformly.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, WorldConfig};
use crate::sensors::SensorConfig;

/// Why a scenario could not be had.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ScenarioError {
    /// No built-in scenario of that name.
    #[error("unknown scenario `{name}`: the built-in scenarios are {known}; or give a TOML file")]
    UnknownBuiltin {
        /// The name asked for.
        name: String,
        /// The built-in names, comma-separated.
        known: String,
    },
    /// The TOML text does not parse into a scenario (syntax, unknown field, wrong type).
    #[error("scenario `{name}`: {message}")]
    Parse {
        /// Scenario name.
        name: String,
        /// The TOML error, naming the field and position.
        message: String,
    },
    /// A scenario file could not be read or parsed.
    #[error("scenario file {path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What went wrong (the I/O or TOML error).
        message: String,
    },
    /// A setting is out of range.
    #[error("scenario `{name}`: {field} {reason}")]
    Invalid {
        /// Scenario name.
        name: String,
        /// Path of the field, e.g. `scene.flight_time_s`.
        field: String,
        /// What is wrong and what is allowed.
        reason: String,
    },
    /// The world configuration is invalid.
    #[error("scenario `{name}`: world.{source}")]
    World {
        /// Scenario name.
        name: String,
        /// The world's complaint.
        source: ConfigError,
    },
}

/// A uniform range `[lo, hi]` (lo ≤ hi; lo = hi is a constant).
pub type Range = [f64; 2];

/// A thrown ball (the paper's first experiment): released about 3 m in front of the robot
/// with a randomised release point and flight time, aimed at a random point; a fraction
/// [`ThrowScene::outside_fraction`] of throws is aimed out of the right arm's reach.
///
/// The initial velocity is solved (shooting on the drag ODE, [`crate::ball::rk4_flight`])
/// so that the ball, with the world's drag, passes through the aim point after the sampled
/// flight time; speed and direction follow from the release and aim points.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ThrowScene {
    /// Release x \[m\] (default: `[-3.2, -2.8]`: about 3 m in front of the robot).
    pub release_x_m: Range,
    /// Release y \[m\] (default: `[-0.3, 0.5]`).
    pub release_y_m: Range,
    /// Release z \[m\] (default: `[0.2, 0.7]`: 0.8–1.3 m above the ground, a thrower's hand).
    pub release_z_m: Range,
    /// Time from release to the aim point \[s\] (default: `[0.6, 1.0]`; with the defaults the
    /// release speed is about 3–6 m/s).
    pub flight_time_s: Range,
    /// Corner of the box the reachable aims are drawn from \[m\] (default:
    /// `[-0.30, 0.05, 0.0]`).
    pub target_min_m: [f64; 3],
    /// Opposite corner \[m\] (default: `[-0.25, 0.25, 0.28]`). The right arm's workspace is a
    /// shell around the shoulder, not a box; the default box is the part of it in front of
    /// the chest where `catchds_controller::arm::ReachModel` gives every point a positive
    /// margin (checked over 1,000 seeded aims in the tests).
    pub target_max_m: [f64; 3],
    /// Fraction of throws aimed out of reach (default: `0.3`). Those aims keep the x of
    /// the box but sit at a distance [`ThrowScene::outside_distance_m`] from
    /// [`ThrowScene::outside_centre_m`] in the y–z plane, in a direction drawn from
    /// −60° … 240° (0° = +y, 90° = up; straight down is left out).
    pub outside_fraction: f64,
    /// Centre of the out-of-reach ring \[m\] (default: `[-0.011, 0.110, 0.175]`, the right
    /// shoulder, ICUB.md).
    pub outside_centre_m: [f64; 3],
    /// Radius of the out-of-reach ring \[m\] (default: `[0.55, 0.9]`; shoulder-to-palm reach
    /// is ≈ 0.36 m, so every such aim is out of reach).
    pub outside_distance_m: Range,
}

impl Default for ThrowScene {
    fn default() -> Self {
        Self {
            release_x_m: [-3.2, -2.8],
            release_y_m: [-0.3, 0.5],
            release_z_m: [0.2, 0.7],
            flight_time_s: [0.6, 1.0],
            target_min_m: [-0.30, 0.05, 0.0],
            target_max_m: [-0.25, 0.25, 0.28],
            outside_fraction: 0.3,
            outside_centre_m: [-0.011, 0.110, 0.175],
            outside_distance_m: [0.55, 0.9],
        }
    }
}

/// A ball rolling down an inclined plane (a static box) with obstacles, falling off its
/// lower edge in front of the robot and through the arm's workspace (Fig. 5).
///
/// The plane descends towards the robot (+x); its lower edge is centred on
/// [`SlopeScene::edge_m`] and runs along y. Obstacles are upright cylinders (axis along the
/// plane's normal) standing on it; low side rails keep the ball on the plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SlopeScene {
    /// Centre of the lower edge of the plane's top surface \[m\] (default:
    /// `[-0.55, 0.20, 0.40]`: just in front of the workspace, above it).
    pub edge_m: [f64; 3],
    /// Inclination \[deg\] (default: `20.0`).
    pub angle_deg: f64,
    /// Length along the incline \[m\] (default: `1.2`).
    pub length_m: f64,
    /// Width \[m\] (default: `0.5`).
    pub width_m: f64,
    /// Friction of the plane, rails and obstacles (default: `0.8`).
    pub friction: f64,
    /// Restitution of the plane, rails and obstacles (default: `0.4`).
    pub restitution: f64,
    /// Height of the side rails above the plane \[m\]; 0 = no rails (default: `0.04`).
    pub rail_height_m: f64,
    /// Number of obstacles (default: `4`).
    pub obstacles: usize,
    /// Obstacle radius \[m\] (default: `[0.015, 0.03]`).
    pub obstacle_radius_m: Range,
    /// Obstacle height above the plane \[m\] (default: `0.05`).
    pub obstacle_height_m: f64,
    /// Where along the plane obstacles stand, as a fraction of the length measured from the
    /// lower edge (default: `[0.2, 0.75]`).
    pub obstacle_span: Range,
    /// Smallest free gap between two obstacles, and between an obstacle and a side of the
    /// plane \[m\] (default: `0.08`: wider than the ball, so it cannot get wedged).
    pub obstacle_gap_m: f64,
    /// Ball start, distance from the upper end along the plane \[m\] (default: `0.06`).
    pub start_from_top_m: f64,
    /// Ball start across the plane (0 = centre line) \[m\] (default: `[-0.12, 0.12]`).
    pub start_lateral_m: Range,
    /// Initial speed down the plane \[m/s\] (default: `[0.0, 0.4]`).
    pub start_speed_m_s: Range,
    /// Initial speed across the plane \[m/s\] (default: `[-0.15, 0.15]`).
    pub start_lateral_speed_m_s: Range,
}

impl Default for SlopeScene {
    fn default() -> Self {
        Self {
            edge_m: [-0.55, 0.20, 0.40],
            angle_deg: 20.0,
            length_m: 1.2,
            width_m: 0.5,
            friction: 0.8,
            restitution: 0.4,
            rail_height_m: 0.04,
            obstacles: 4,
            obstacle_radius_m: [0.015, 0.03],
            obstacle_height_m: 0.05,
            obstacle_span: [0.2, 0.75],
            obstacle_gap_m: 0.08,
            start_from_top_m: 0.06,
            start_lateral_m: [-0.12, 0.12],
            start_speed_m_s: [0.0, 0.4],
            start_lateral_speed_m_s: [-0.15, 0.15],
        }
    }
}

/// A ball hanging on a rope from an anchor that a simulated hand moves up and down
/// irregularly, so the ball bounces in front of the robot (Fig. 6).
///
/// The rope is a Rapier rope joint (inextensible, slack allowed) between a kinematic anchor
/// and the ball's centre. The anchor follows the sum of [`WireScene::components`] vertical
/// sinusoids with random amplitudes, frequencies and phases (scaled so the hand's peak
/// downward acceleration exceeds g, [`WireScene::min_peak_acceleration_m_s2`]), plus one slow sinusoid of
/// amplitude [`WireScene::lateral_amplitude_m`] in each of x and y and a drift that damps
/// the swing ([`WireScene::swing_damping_per_s`]), around its mean position
/// [`WireScene::anchor_m`]; the ball starts hanging at rest below the anchor's start. A fast downward stroke
/// lets the rope go slack and the ball fly, the next upward stroke snaps it taut: the ball
/// bounces. When the hand grasps the ball, the wire is let go (the rope joint is removed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WireScene {
    /// Mean anchor position \[m\] (default: `[-0.30, 0.20, 0.80]`).
    pub anchor_m: [f64; 3],
    /// Rope length \[m\] (default: `0.55`: the ball hangs at z ≈ 0.25 m, inside the right
    /// arm's reach and clear of the hand at its rest posture).
    pub rope_length_m: f64,
    /// Number of vertical sinusoids (default: `3`).
    pub components: usize,
    /// Amplitude of each vertical sinusoid \[m\] (default: `[0.03, 0.06]`).
    pub amplitude_m: Range,
    /// Frequency of each vertical sinusoid \[Hz\] (default: `[1.2, 2.5]`).
    pub frequency_hz: Range,
    /// The vertical amplitudes are scaled up, if needed, so that the anchor's largest
    /// downward acceleration over the first 10 s is at least this \[m/s²\]; more than g, so
    /// the hand drops faster than the ball falls, the rope goes slack and the ball flies
    /// (default: `16.0`; 0 = draw amplitudes as they come).
    pub min_peak_acceleration_m_s2: f64,
    /// Amplitude of the slow x and y sway \[m\] (default: `0.03`).
    pub lateral_amplitude_m: f64,
    /// Frequency of the sway \[Hz\] (default: `[0.15, 0.5]`).
    pub lateral_frequency_hz: Range,
    /// The hand damps the ball's swing as a person does, by drifting towards the point
    /// above the ball: on top of the drawn motion the anchor moves in x and y at c × (ball −
    /// anchor) with this c \[1/s\]; 0 turns it off (default: `2.0`: a damping ratio of about
    /// 0.25 for the 0.55 m pendulum; without it, the jerks pump the swing up to 25 cm).
    pub swing_damping_per_s: f64,
}

impl Default for WireScene {
    fn default() -> Self {
        Self {
            anchor_m: [-0.30, 0.20, 0.80],
            rope_length_m: 0.55,
            components: 3,
            amplitude_m: [0.03, 0.06],
            frequency_hz: [1.2, 2.5],
            min_peak_acceleration_m_s2: 16.0,
            lateral_amplitude_m: 0.03,
            lateral_frequency_hz: [0.15, 0.5],
            swing_damping_per_s: 2.0,
        }
    }
}

/// The scene of a scenario, tagged by `kind` in TOML.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Scene {
    /// A thrown ball (default time limit 3 s).
    Throw(ThrowScene),
    /// A ball rolling down a slope with obstacles (default time limit 6 s).
    Slope(SlopeScene),
    /// A ball bouncing on a wire (default time limit 8 s).
    Wire(WireScene),
}

impl Scene {
    /// The scene's kind as written in TOML.
    pub fn kind(&self) -> &'static str {
        match self {
            Scene::Throw(_) => "throw",
            Scene::Slope(_) => "slope",
            Scene::Wire(_) => "wire",
        }
    }

    /// Time limit when [`EpisodeConfig::max_duration_s`] is not set \[s\]: throw 3, slope 6,
    /// wire 8.
    pub fn default_max_duration_s(&self) -> f64 {
        match self {
            Scene::Throw(_) => 3.0,
            Scene::Slope(_) => 6.0,
            Scene::Wire(_) => 8.0,
        }
    }
}

/// How an episode ends (see [`crate::sim`] for the catch detector).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EpisodeConfig {
    /// Time limit \[s\]; `None` (absent in TOML) = the scene's default
    /// ([`Scene::default_max_duration_s`]: throw 3, slope 6, wire 8) (default: `None`).
    pub max_duration_s: Option<f64>,
    /// How long the grasped ball must stay in the hand, moving with it, to count as caught
    /// \[s\] (default: `0.5`).
    pub hold_s: f64,
    /// Hand closure 1 − ρ (ρ from [`catchds_robot::hand::Hand::grasp_of`], real-robot
    /// closing preset) needed to grasp (default: `0.5`).
    pub grasp_min_closure: f64,
    /// A grasped ball is let go when the closure falls below this (default: `0.3`).
    pub release_closure: f64,
    /// "Within the hand": ball centre within this distance of the palm origin \[m\]
    /// (default: `0.08`).
    pub hold_radius_m: f64,
    /// "Moving with it": ball speed relative to the palm origin at most this \[m/s\]
    /// (default: `0.5`).
    pub hold_speed_m_s: f64,
    /// Lower corner of the scene box; a ball leaving it is missed \[m\] (default:
    /// `[-4.5, -3.0, -1.0]`).
    pub bounds_min_m: [f64; 3],
    /// Upper corner of the scene box \[m\] (default: `[1.5, 3.0, 4.0]`).
    pub bounds_max_m: [f64; 3],
}

impl Default for EpisodeConfig {
    fn default() -> Self {
        Self {
            max_duration_s: None,
            hold_s: 0.5,
            grasp_min_closure: 0.5,
            release_closure: 0.3,
            hold_radius_m: 0.08,
            hold_speed_m_s: 0.5,
            bounds_min_m: [-4.5, -3.0, -1.0],
            bounds_max_m: [1.5, 3.0, 4.0],
        }
    }
}

/// A complete scenario: a scene with the world, sensor and episode settings.
///
/// ```
/// use catchds_physics::Scenario;
/// let s = Scenario::builtin("throw").unwrap();
/// assert_eq!(s.scene.kind(), "throw");
/// assert!(Scenario::builtin("juggle").is_err());
/// let custom = Scenario::from_toml("short", "[scene]\nkind = \"wire\"\n[episode]\nmax_duration_s = 2.0\n").unwrap();
/// assert_eq!(custom.max_duration_s(), 2.0);
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scenario {
    /// Name (the built-in's name or the file's stem; not read from the file).
    pub name: String,
    /// The physics world (default: [`WorldConfig::default`]).
    pub world: WorldConfig,
    /// The scene (required).
    pub scene: Scene,
    /// Ball and joint sensors (default: [`SensorConfig::default`]).
    pub sensors: SensorConfig,
    /// How episodes end (default: [`EpisodeConfig::default`]).
    pub episode: EpisodeConfig,
}

/// The file layout: a scenario without its name.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    #[serde(default)]
    world: WorldConfig,
    scene: Scene,
    #[serde(default)]
    sensors: SensorConfig,
    #[serde(default)]
    episode: EpisodeConfig,
}

const BUILTIN: [(&str, &str); 3] = [
    ("throw", include_str!("../scenarios/throw.toml")),
    ("slope", include_str!("../scenarios/slope.toml")),
    ("wire", include_str!("../scenarios/wire.toml")),
];
const BUILTIN_NAMES: [&str; 3] = ["throw", "slope", "wire"];

impl Scenario {
    /// The built-in scenario `name` (`throw`, `slope` or `wire`).
    pub fn builtin(name: &str) -> Result<Scenario, ScenarioError> {
        match BUILTIN.iter().find(|(n, _)| *n == name) {
            Some((n, text)) => Self::from_toml(n, text),
            None => Err(ScenarioError::UnknownBuiltin {
                name: name.to_string(),
                known: BUILTIN_NAMES.join(", "),
            }),
        }
    }

    /// Names of the built-in scenarios.
    pub fn builtin_names() -> &'static [&'static str] {
        &BUILTIN_NAMES
    }

    /// Parses and validates a scenario from TOML text, naming it `name`.
    pub fn from_toml(name: &str, text: &str) -> Result<Scenario, ScenarioError> {
        let file: ScenarioFile = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            name: name.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let s = Scenario {
            name: name.to_string(),
            world: file.world,
            scene: file.scene,
            sensors: file.sensors,
            episode: file.episode,
        };
        s.validate()?;
        Ok(s)
    }

    /// Reads, parses and validates a scenario file; its name is the file's stem.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let shown = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ScenarioError::File {
            path: shown.clone(),
            message: e.to_string(),
        })?;
        let name = path
            .file_stem()
            .map_or_else(|| shown.clone(), |s| s.to_string_lossy().into_owned());
        Self::from_toml(&name, &text).map_err(|e| match e {
            ScenarioError::Parse { message, .. } => ScenarioError::File { path: shown, message },
            other => other,
        })
    }

    /// The episode time limit in force \[s\].
    pub fn max_duration_s(&self) -> f64 {
        self.episode
            .max_duration_s
            .unwrap_or_else(|| self.scene.default_max_duration_s())
    }

    /// Checks every setting (finite numbers, ordered ranges, sensible bounds).
    pub fn validate(&self) -> Result<(), ScenarioError> {
        let name = &self.name;
        self.world.validate().map_err(|source| ScenarioError::World {
            name: name.clone(),
            source,
        })?;
        let v = Check { name };
        match &self.scene {
            Scene::Throw(t) => {
                v.range("scene.release_x_m", t.release_x_m)?;
                v.range("scene.release_y_m", t.release_y_m)?;
                v.range("scene.release_z_m", t.release_z_m)?;
                v.positive_range("scene.flight_time_s", t.flight_time_s)?;
                for i in 0..3 {
                    v.range(
                        &format!("scene.target_min_m/target_max_m[{i}]"),
                        [t.target_min_m[i], t.target_max_m[i]],
                    )?;
                    v.finite(&format!("scene.outside_centre_m[{i}]"), t.outside_centre_m[i])?;
                }
                v.fraction("scene.outside_fraction", t.outside_fraction)?;
                v.positive_range("scene.outside_distance_m", t.outside_distance_m)?;
            }
            Scene::Slope(s) => {
                for i in 0..3 {
                    v.finite(&format!("scene.edge_m[{i}]"), s.edge_m[i])?;
                }
                if !(s.angle_deg.is_finite() && s.angle_deg > 0.0 && s.angle_deg < 80.0) {
                    return v.bad(
                        "scene.angle_deg",
                        format!("is {}: give 0 < angle < 80°", s.angle_deg),
                    );
                }
                v.positive("scene.length_m", s.length_m)?;
                v.positive("scene.width_m", s.width_m)?;
                v.non_negative("scene.friction", s.friction)?;
                v.non_negative("scene.restitution", s.restitution)?;
                v.non_negative("scene.rail_height_m", s.rail_height_m)?;
                v.positive_range("scene.obstacle_radius_m", s.obstacle_radius_m)?;
                v.positive("scene.obstacle_height_m", s.obstacle_height_m)?;
                v.range("scene.obstacle_span", s.obstacle_span)?;
                if s.obstacle_span[0] < 0.0 || s.obstacle_span[1] > 1.0 {
                    return v.bad("scene.obstacle_span", "must lie within [0, 1]".into());
                }
                v.non_negative("scene.obstacle_gap_m", s.obstacle_gap_m)?;
                if s.obstacles > 64 {
                    return v.bad("scene.obstacles", format!("is {}: at most 64", s.obstacles));
                }
                v.non_negative("scene.start_from_top_m", s.start_from_top_m)?;
                if s.start_from_top_m >= s.length_m {
                    return v.bad("scene.start_from_top_m", "must be shorter than length_m".into());
                }
                v.range("scene.start_lateral_m", s.start_lateral_m)?;
                if s.start_lateral_m[0].abs().max(s.start_lateral_m[1].abs()) >= 0.5 * s.width_m {
                    return v.bad("scene.start_lateral_m", "must stay within ±width_m/2".into());
                }
                v.range("scene.start_speed_m_s", s.start_speed_m_s)?;
                v.range("scene.start_lateral_speed_m_s", s.start_lateral_speed_m_s)?;
            }
            Scene::Wire(w) => {
                for i in 0..3 {
                    v.finite(&format!("scene.anchor_m[{i}]"), w.anchor_m[i])?;
                }
                v.positive("scene.rope_length_m", w.rope_length_m)?;
                if w.components > 16 {
                    return v.bad("scene.components", format!("is {}: at most 16", w.components));
                }
                v.range("scene.amplitude_m", w.amplitude_m)?;
                v.non_negative("scene.amplitude_m[0]", w.amplitude_m[0])?;
                v.positive_range("scene.frequency_hz", w.frequency_hz)?;
                v.non_negative("scene.min_peak_acceleration_m_s2", w.min_peak_acceleration_m_s2)?;
                if w.min_peak_acceleration_m_s2 > 0.0 && (w.components == 0 || w.amplitude_m[1] <= 0.0) {
                    return v.bad(
                        "scene.min_peak_acceleration_m_s2",
                        "needs at least one vertical component with a positive amplitude".into(),
                    );
                }
                v.non_negative("scene.lateral_amplitude_m", w.lateral_amplitude_m)?;
                v.positive_range("scene.lateral_frequency_hz", w.lateral_frequency_hz)?;
                v.non_negative("scene.swing_damping_per_s", w.swing_damping_per_s)?;
            }
        }
        self.sensors
            .validate()
            .map_err(|(field, reason)| ScenarioError::Invalid {
                name: name.clone(),
                field: format!("sensors.{field}"),
                reason,
            })?;
        let e = &self.episode;
        if let Some(t) = e.max_duration_s {
            v.positive("episode.max_duration_s", t)?;
        }
        v.positive("episode.hold_s", e.hold_s)?;
        v.fraction("episode.grasp_min_closure", e.grasp_min_closure)?;
        v.fraction("episode.release_closure", e.release_closure)?;
        if e.release_closure > e.grasp_min_closure {
            return v.bad(
                "episode.release_closure",
                "must not exceed grasp_min_closure (else a grasp is let go at once)".into(),
            );
        }
        v.positive("episode.hold_radius_m", e.hold_radius_m)?;
        v.positive("episode.hold_speed_m_s", e.hold_speed_m_s)?;
        for i in 0..3 {
            v.range(
                &format!("episode.bounds_min_m/bounds_max_m[{i}]"),
                [e.bounds_min_m[i], e.bounds_max_m[i]],
            )?;
        }
        Ok(())
    }
}

struct Check<'a> {
    name: &'a str,
}

impl Check<'_> {
    fn bad(&self, field: &str, reason: String) -> Result<(), ScenarioError> {
        Err(ScenarioError::Invalid {
            name: self.name.to_string(),
            field: field.to_string(),
            reason,
        })
    }

    fn finite(&self, field: &str, x: f64) -> Result<(), ScenarioError> {
        if x.is_finite() {
            Ok(())
        } else {
            self.bad(field, format!("is {x}: write a finite number"))
        }
    }

    fn positive(&self, field: &str, x: f64) -> Result<(), ScenarioError> {
        if x.is_finite() && x > 0.0 {
            Ok(())
        } else {
            self.bad(field, format!("is {x}: it must be a finite number > 0"))
        }
    }

    fn non_negative(&self, field: &str, x: f64) -> Result<(), ScenarioError> {
        if x.is_finite() && x >= 0.0 {
            Ok(())
        } else {
            self.bad(field, format!("is {x}: it must be a finite number ≥ 0"))
        }
    }

    fn fraction(&self, field: &str, x: f64) -> Result<(), ScenarioError> {
        if x.is_finite() && (0.0..=1.0).contains(&x) {
            Ok(())
        } else {
            self.bad(field, format!("is {x}: it must lie within [0, 1]"))
        }
    }

    fn range(&self, field: &str, r: Range) -> Result<(), ScenarioError> {
        if r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] {
            Ok(())
        } else {
            self.bad(
                field,
                format!("is [{}, {}]: give finite [lo, hi] with lo ≤ hi", r[0], r[1]),
            )
        }
    }

    fn positive_range(&self, field: &str, r: Range) -> Result<(), ScenarioError> {
        self.range(field, r)?;
        if r[0] > 0.0 {
            Ok(())
        } else {
            self.bad(field, format!("is [{}, {}]: both ends must be > 0", r[0], r[1]))
        }
    }
}
