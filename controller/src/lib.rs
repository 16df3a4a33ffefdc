//! catchds-controller: learning and control for catching, after Kim, Gribovskaya & Billard,
//! "Learning Motion Dynamics to Catch a Moving Object" (Humanoids 2010).
//!
//! Its parts follow the paper's:
//! - [`learning`]: demonstrations, the Gaussian mixture by EM, GMR and the DS ξ̇ = f(ξ)
//!   (Eq. 1), SEDS's stability constraints, reproduction metrics, catching demonstrations.
//! - [`timing`]: the timing controller, λ and T̂ against T (Eq. 2–6), on the DS and on a DMP
//!   (Eq. 7–9).
//! - [`object`]: the thrown object: recorded throws, the state filter, the learned dynamics
//!   ẍ = f_b(ẋ) (Eq. 10), the surfaces a ball rolls on, the parabola baseline, evaluation.
//! - [`arm`]: damped-least-squares IK for palm position and direction, the reachable
//!   workspace.
//! - [`catching`]: catch-point selection and the catcher, Algorithm 1 at 50 Hz.
//! - [`model`]: reading and writing DS model files, kept apart from the algorithms.
//!
//! The robot itself (description, kinematics, the hand of Eq. 11, seeded randomness) is
//! `catchds-robot`, which this crate and the physics both stand on.
//!
//! Everything here is pure: no I/O besides explicit file loading, no clock, no global RNG.
#![warn(missing_docs)]

pub mod arm;
pub mod catching;
pub mod learning;
pub mod model;
pub mod object;
pub mod timing;
