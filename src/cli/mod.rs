//! The subcommands: one module each, parsing and checking its flags (errors name them),
//! calling the library (`catchds`, and the workspace crates), and printing.

pub mod bench;
pub mod controller;
pub mod demo;
pub mod gym;
pub mod kin;
pub mod physics;
pub mod record;
pub mod repro;
pub mod router;
pub mod status;
pub mod train;
pub mod view;
pub mod yarp;
pub mod zenoh_flags;

pub use zenoh_flags::ZenohArgs;

use std::path::Path;

use anyhow::{Context as _, bail};
use catchds::models::Uncertified;
use catchds_robot::{ArmVersion, Robot, RobotDescription};
use catchds_schemas::keys::RobotName;

/// The one robot of a run: the description in `file` (JSON,
/// `catchds_robot::RobotDescription`; missing fields take the iCub v2 defaults), or the
/// built-in iCub of `version`.
pub fn robot(file: Option<&Path>, version: ArmVersion) -> anyhow::Result<Robot> {
    let Some(path) = file else {
        return Ok(Robot::icub(version));
    };
    let what = || format!("--robot-description {}", path.display());
    // A regular file (checked before it is opened, so a FIFO cannot block the reader), and
    // a description is a few kilobytes.
    let meta = std::fs::metadata(path).with_context(what)?;
    if !meta.is_file() {
        bail!("{}: not a regular file; give a JSON robot description", what());
    }
    if meta.len() > MAX_ROBOT_DESCRIPTION_BYTES {
        bail!(
            "{}: {} bytes, more than the {MAX_ROBOT_DESCRIPTION_BYTES}-byte limit of a robot description",
            what(),
            meta.len()
        );
    }
    let text = std::fs::read_to_string(path).with_context(what)?;
    let description: RobotDescription = serde_json::from_str(&text).with_context(what)?;
    Robot::new(description).with_context(what)
}

/// The largest `--robot-description` file read \[bytes\].
pub const MAX_ROBOT_DESCRIPTION_BYTES: u64 = 1 << 20;

/// `--allow-uncertified`, for the commands that run the catcher on an arm.
#[derive(Debug, Clone, Copy, Default, clap::Args)]
pub struct UncertifiedArgs {
    /// Run a catching DS that has no stability certificate (an unconstrained
    /// `train ds --method gmr` model, say), with a warning: for experiments in simulation;
    /// refused with --robot icub.
    #[arg(long)]
    pub allow_uncertified: bool,
}

impl UncertifiedArgs {
    /// The policy for `robot`: `--allow-uncertified` is refused on the real robot.
    pub fn policy(self, robot: &RobotName) -> anyhow::Result<Uncertified> {
        if !self.allow_uncertified {
            return Ok(Uncertified::Refused);
        }
        if robot.as_str() == RobotName::hardware().as_str() {
            bail!(
                "--allow-uncertified is refused with --robot {robot}: the real arm only runs a certified DS"
            );
        }
        Ok(Uncertified::Allowed)
    }
}

/// The error of a recording (`--record`, `catchds view`) asked of a binary built without
/// the `rerun` feature.
#[cfg_attr(feature = "rerun", allow(dead_code))]
pub fn rerun_unavailable(what: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "{what}: this catchds was built without Rerun; build it with `cargo build --release --features rerun` \
         (README, \"Seeing a catch\")"
    )
}
