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
pub mod yarp;
pub mod zenoh_flags;

pub use zenoh_flags::ZenohArgs;

use anyhow::bail;
use catchds::models::Uncertified;
use catchds_schemas::keys::RobotName;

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
