//! catchds-physics: the Rapier world the catcher is tested in: the iCub right arm
//! as a 7-joint multibody with position motors, the palm and ten finger segments driven by
//! the 9 hand joints, static torso, the ground and a ball with quadratic air drag, stepped
//! at 1 kHz and commanded at 50 Hz; the paper's three scenes, sensors and a catch detector
//! on top.
//!
//! - [`World`] ([`world`]): build from a [`WorldConfig`], drive with
//!   [`World::step_control`], read [`World::joint_state`], [`World::palm_pose`],
//!   [`World::ball_state`], [`World::hand_contacts`].
//! - [`hand`]: the palm and finger geometry and how the hand joints move the segments.
//! - [`config`]: the TOML-loadable world configuration with its documented defaults.
//! - [`scenario`]: [`Scenario`] = world + [`Scene`] (throw, slope, wire) + sensors +
//!   episode settings, from `physics/scenarios/*.toml` or a file; [`scene`]: what a seed
//!   draws for a scene.
//! - [`sim`]: [`Sim`], one episode: scene, [`sensors`] (noisy, delayed 100 Hz ball
//!   observations inside a region; joint states), catch detection from contacts
//!   ([`EpisodeEnd`]), CSV traces.
//! - [`ball`]: the flight law ẍ = g − k |ẋ| ẋ and an RK4 reference integrator.
//! - [`mod@bench`]: [`bench_steps`], [`bench_scenario`], [`bench_breakdown`]: µs per 1 ms
//!   step.
//!
//! # Determinism
//! A world is a pure function of its configuration and its inputs (commands, `set_ball`),
//! and a [`Sim`] of its scenario, seed and commands: no clock, no global RNG, no hash-map
//! iteration order. rapier3d is built with `enhanced-determinism` (libm instead of platform
//! float intrinsics, insertion-ordered maps), so the same inputs give bit-identical traces
//! on any machine, not just in one process (`tests/determinism.rs`: 10 seeds × 3 scenes,
//! byte-identical CSV). Measured cost of the feature with [`bench_steps`] (release, 2
//! solver iterations, before the fingers existed): 19.4 µs vs 18.6 µs median per 1 ms
//! step, about 4 %.
//!
//! # Speed
//! [`bench_breakdown`], release, 20 s of simulated time each, one solver iteration (the
//! default), arm and hand tracking a moving command; medians per 1 ms step on the shared
//! 2-core machine (load ≈ 2, so ±30 % between runs; best of two runs): arm multibody alone
//! 11.1 µs; + ten finger segments kept awake 15.2 µs; + fingers asleep (ball away) 11.5 µs;
//! the full `throw` scene (ball, drag, contacts, sensors, catch detector) 12.9–15.8 µs,
//! i.e. 63–78× real time at the median (the target: ≥ 50×). `slope` 13.6 µs,
//! `wire` 16.6 µs (the ball hangs near the hand, so the fingers stay awake). The multibody
//! dominates (Rapier's per-substep mass matrix: ~40 % of the time); two solver iterations
//! cost ~8 µs more.
//!
#![warn(missing_docs)]

pub mod ball;
pub mod bench;
pub mod config;
pub mod grasp;
pub mod hand;
pub mod scenario;
pub mod scene;
pub mod sensors;
#[cfg(feature = "zenoh")]
pub mod service;
pub mod sim;
pub mod world;

pub use ball::BallState;
pub use bench::{BenchReport, bench_breakdown, bench_scenario, bench_steps};
pub use config::{BallConfig, ConfigError, HandConfig, MotorConfig, SkinConfig, WorldConfig};
pub use scenario::{EpisodeConfig, Scenario, ScenarioError, Scene, SlopeScene, ThrowScene, WireScene};
pub use scene::{SceneInit, SlopeLayout, ThrowInit, WireMotion};
pub use sensors::SensorConfig;
pub use sim::{EpisodeEnd, SCENE_STREAM, SENSOR_STREAM, SettledWorlds, Sim};
pub use world::{
    Attach, CONTROL_DT_S, HandContact, HandPart, JointReading, PHYSICS_DT_S, Part, PhysicsError,
    STEPS_PER_CONTROL, Shape, TOUCH_DISTANCE_M, World,
};
