//! catchds-physics: the Rapier world the catcher is tested in (issue 5): the iCub right arm
//! as a 7-joint multibody with position motors, the palm, static torso, the ground and a
//! ball with quadratic air drag, stepped at 1 kHz and commanded at 50 Hz.
//!
//! - [`World`] ([`world`]): build from a [`WorldConfig`], drive with
//!   [`World::step_control`], read [`World::joint_state`], [`World::palm_pose`],
//!   [`World::ball_state`].
//! - [`config`]: the TOML-loadable configuration with its documented defaults.
//! - [`ball`]: the flight law ẍ = g − k |ẋ| ẋ and an RK4 reference integrator.
//! - [`mod@bench`]: [`bench_steps`], µs per 1 ms step.
//!
//! # Determinism
//! A world is a pure function of its configuration and its inputs (commands, `set_ball`):
//! no clock, no RNG, no hash-map iteration order. rapier3d is built with
//! `enhanced-determinism` (libm instead of platform float intrinsics, insertion-ordered
//! maps), so the same inputs give bit-identical traces on any machine, not just in one
//! process. Measured cost with [`bench_steps`] (release, 20 s, 3 runs each, shared 2-core
//! machine): 19.4 µs vs 18.6 µs median per 1 ms step with 2 solver iterations, 34.5 vs
//! 33.5 µs with 4, i.e. about 4 %.
//!
//! # Speed (same measurement)
//! Arm tracking a moving command, hand moving, a ball thrown at the palm every second:
//! 19.4 µs median per 1 ms step with the default 2 solver iterations (≈ 46–52× real time),
//! 34.5 µs with 4. 9 bodies, at most 2 contact pairs.
//!
#![warn(missing_docs)]

pub mod ball;
pub mod bench;
pub mod config;
pub mod world;

pub use ball::BallState;
pub use bench::{BenchReport, bench_steps};
pub use config::{BallConfig, ConfigError, MotorConfig, WorldConfig};
pub use world::{CONTROL_DT_S, JointReading, PHYSICS_DT_S, PhysicsError, STEPS_PER_CONTROL, World};
