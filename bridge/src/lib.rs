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
//! - [`server`]: the queryables, liveliness tokens, claims, idle reclaim and the batch
//!   step spread over worker threads.
//! - [`keys`]: the `keys` backend: one env driving a robot's keys in real time (the physics
//!   service on its realtime clock, or the real iCub).
//! - [`models`]: loading the catcher's models from files.
//!
//! The Python client is the pip package in `bridge/python` (`import catchds`).
#![warn(missing_docs)]

pub mod action;
pub mod env;
pub mod expert;
pub mod keys;
pub mod models;
pub mod server;
pub mod spec;
