//! catchds-robot: the iCub right arm and hand as fact, with no policy in it. The physics
//! world and the controller both stand on it; it depends only on the wire schemas.
//!
//! - [`description`] (re-exported at the root): the iKin `iCubArm` DH tables, joint limits
//!   and names, the 16-joint `right_arm` control board (7 arm + 9 hand) and the hand presets,
//!   with their sources.
//! - [`kinematics`]: forward kinematics, the geometric Jacobian, palm pose and link frames
//!   of that chain.
//! - [`hand`]: the fingers as a function of the grasp variable ρ, Eq. 11 of Kim,
//!   Gribovskaya & Billard (2010), and its inverse.
//! - [`robot`] (re-exported at the root): [`Robot`], one validated robot built once from a
//!   description and passed to the world, the catcher, the bridge and the YARP adapter.
//! - [`rng`]: the seeded random streams every simulation and learning run draws from.
//! - [`stats`]: quantiles (one stated convention), median, MAD and the Wilson interval.
//!
//! Everything here is pure: no I/O, no clock, no global RNG.
#![warn(missing_docs)]

pub mod description;
pub mod hand;
pub mod kinematics;
pub mod rng;
pub mod robot;
pub mod stats;

pub use description::*;
pub use robot::{BuildError, Robot};
