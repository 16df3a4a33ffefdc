//! catchds-controller: learning and control for catching, after Kim, Gribovskaya & Billard,
//! "Learning Motion Dynamics to Catch a Moving Object" (Humanoids 2010).
//!
//! - [`gmm`]: Gaussian mixtures by EM (the encoding of demonstrations).
//! - [`gmr`]: Gaussian mixture regression (Eq. 1, Eq. 10).
//! - [`ds`], [`seds`]: a DS ξ̇ = f(ξ) learned from demonstrations, certified globally
//!   asymptotically stable (SEDS).
//! - [`model`]: model files.
//! - [`data`], [`metrics`]: demonstrations and reproduction metrics.
//!
//! The robot itself (description, kinematics, the hand of Eq. 11, seeded randomness) is
//! `catchds-robot`, which this crate and the physics both stand on.
//!
//! Everything here is pure: no I/O besides explicit file loading, no clock, no global RNG.
#![warn(missing_docs)]

pub mod ball;
pub mod catcher;
pub mod catchpoint;
pub mod data;
pub mod demos;
pub mod dmp;
pub mod ds;
pub mod gmm;
pub mod gmr;
pub mod ik;
pub mod metrics;
pub mod model;
pub mod reach;
pub mod seds;
pub mod timing;
