//! catchds as a library: what the `catchds` commands run, apart from their flags.
//!
//! - [`demo`]: the main job's trials over the robot's keys, the ground-truth judge, the
//!   summaries, the files and plots of `demo --out`;
//! - [`controller_service`]: the catcher (Algorithm 1) behind the robot's Zenoh keys;
//! - [`models`]: the catcher's model directory, trained from the shipped data when missing;
//! - [`throws`]: ball throws recorded in a scene (the ball model's data and ground truth);
//! - [`record`]: catching demonstrations recorded from a robot's joint states;
//! - [`scenes`]: scenes by name or file;
//! - [`net`], [`outputs`], [`progress`], [`plot`]: Zenoh errors and runtime, output paths
//!   checked before work starts, progress bars that logs draw above, PNG/SVG plots.
//!
//! The algorithms are in the workspace crates: `catchds-controller` (learning, timing, arm,
//! object, catching), `catchds-physics`, `catchds-robot`, `catchds-bridge`, `catchds-yarp`;
//! ARCHITECTURE.md draws the graph.

pub mod controller_service;
pub mod demo;
pub mod models;
pub mod net;
pub mod outputs;
pub mod plot;
pub mod progress;
pub mod record;
pub mod scenes;
pub mod throws;
#[cfg(feature = "rerun")]
pub mod viz;
