//! catchds-bridge: the gymnasium-style env server over Zenoh.
//!
//! - [`mod@env`]: one env on the `embedded` backend (an in-process physics world stepped in
//!   lockstep, one step = one 20 ms control period), with its observation, action modes,
//!   reward and expert.
//! - [`spec`]: the observation layout and bounds, the action spaces, the reward.
//! - [`action`]: the `joint`, `task` and `residual` action modes.
//! - [`expert`]: the catcher (Algorithm 1) fed an env's sensor messages.
//! - The requests and replies of `catchds/gym/{env}/{reset,step,spec}` and
//!   `catchds/gym/batch/step` are [`catchds_schemas::gym`], beside the other wire messages.
//! - [`host`]: the envs of one server without the network: claims, idle reclaim and the
//!   batch step spread over worker threads, encoded requests in and replies out.
//! - [`server`]: the host's queryables and liveliness tokens over Zenoh.
//! - [`keys`]: the `keys` backend: one env driving a robot's keys in real time (the physics
//!   service on its realtime clock, or the real iCub).
//! - [`models`]: loading the catcher's models from files.
//!
//! `server` and `keys` need the `zenoh` feature (on by default); without it the crate is the
//! envs alone, what the Python package's in-process env links.
//!
//! The Python client is the pip package in `bridge/python` (`import catchds`).
#![warn(missing_docs)]

pub mod action;
pub mod env;
pub mod expert;
pub mod host;
#[cfg(feature = "zenoh")]
pub mod keys;
pub mod models;
#[cfg(feature = "zenoh")]
pub mod server;
pub mod spec;
