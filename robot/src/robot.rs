//! [`Robot`]: one robot, built once from its [`RobotDescription`] and passed to everything
//! that moves, senses or simulates it.
//!
//! The physics world builds its multibody from it, the catcher solves its IK on its chain,
//! the gym bridge and the YARP adapter clamp commands into its board limits, and the judge
//! of a catch uses its hand. A program builds it once (the default iCub v2, or a
//! description read from a file) and hands out clones; a clone shares the same parts.
//!
//! ```
//! use catchds_robot::{ArmVersion, Robot, RobotDescription};
//! let robot = Robot::default();
//! assert_eq!(robot.description(), &RobotDescription::icub(ArmVersion::V2));
//! let palm = robot.kinematics().fk(&robot.kinematics().rest());
//! assert!(palm.position_m.norm() > 0.1);
//! assert_eq!(robot.board_limits().len(), catchds_robot::BOARD_DOF);
//! ```

use std::sync::Arc;

use crate::description::{ArmVersion, BOARD_DOF, JointLimit, RobotDescription, RobotError};
use crate::hand::{ClosedPreset, Hand, HandError};
use crate::kinematics::{ArmKinematics, KinematicsError};

/// Why a robot could not be built from a description.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum BuildError {
    /// The description is invalid.
    #[error(transparent)]
    Description(#[from] RobotError),
    /// The arm chain could not be built.
    #[error(transparent)]
    Arm(#[from] KinematicsError),
    /// The hand could not be built.
    #[error(transparent)]
    Hand(#[from] HandError),
}

#[derive(Debug)]
struct Parts {
    description: RobotDescription,
    kinematics: ArmKinematics,
    hand: Hand,
    hand_sim: Hand,
    board_limits: [JointLimit; BOARD_DOF],
}

/// A validated robot: its description and what is derived from it once (the chain's
/// kinematics, the hand of Eq. 11, the 16 board limits). Cloning is cheap and shares them.
#[derive(Debug, Clone)]
pub struct Robot(Arc<Parts>);

impl Robot {
    /// Validates `description` and derives the chain, the hand and the board limits.
    pub fn new(description: RobotDescription) -> Result<Self, BuildError> {
        description.validate()?;
        let kinematics = ArmKinematics::new(&description.arm)?;
        let hand = Hand::new(&description.hand, ClosedPreset::Real)?;
        let hand_sim = Hand::new(&description.hand, ClosedPreset::Sim)?;
        let board_limits = description.board_limits();
        Ok(Self(Arc::new(Parts {
            description,
            kinematics,
            hand,
            hand_sim,
            board_limits,
        })))
    }

    /// The iCub right arm and hand of `version` (iKin's table, control-board limits).
    pub fn icub(version: ArmVersion) -> Self {
        Self::new(RobotDescription::icub(version))
            .expect("the built-in iCub description passes validation (unit-tested)")
    }

    /// What the robot was built from.
    pub fn description(&self) -> &RobotDescription {
        &self.0.description
    }

    /// Forward kinematics, Jacobian and palm pose of the arm chain.
    pub fn kinematics(&self) -> &ArmKinematics {
        &self.0.kinematics
    }

    /// The hand of Eq. 11 with the real robot's closing preset (the one every catch is
    /// judged and commanded with).
    pub fn hand(&self) -> &Hand {
        &self.0.hand
    }

    /// The hand with the simulator's closing preset (`hand_sequences.ini`'s `close` for
    /// iCub_SIM).
    pub fn hand_sim(&self) -> &Hand {
        &self.0.hand_sim
    }

    /// The 16 control-board joint limits: arm chain links 3–9, then the hand.
    pub fn board_limits(&self) -> &[JointLimit; BOARD_DOF] {
        &self.0.board_limits
    }
}

impl Default for Robot {
    /// The iCub v2, the robot of the paper.
    fn default() -> Self {
        Self::icub(ArmVersion::V2)
    }
}

impl PartialEq for Robot {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0) || self.0.description == other.0.description
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_derives_what_its_parts_build_on_their_own() {
        let robot = Robot::icub(ArmVersion::V1);
        let q = robot.kinematics().rest();
        let alone = ArmKinematics::icub(ArmVersion::V1);
        assert_eq!(robot.kinematics().fk(&q).position_m, alone.fk(&q).position_m);
        assert_eq!(robot.hand(), &Hand::icub(ClosedPreset::Real));
        assert_eq!(robot.hand_sim(), &Hand::icub(ClosedPreset::Sim));
        assert_eq!(
            robot.board_limits(),
            &RobotDescription::icub(ArmVersion::V1).board_limits()
        );
        assert_ne!(robot, Robot::default());
        assert_eq!(robot.clone(), robot);
    }

    #[test]
    fn an_invalid_description_is_refused_by_name() {
        let mut d = RobotDescription::icub(ArmVersion::V2);
        d.arm.limits[4].min_rad = f64::NAN;
        let err = Robot::new(d).unwrap_err();
        assert!(matches!(err, BuildError::Description(_)), "{err}");
        let mut d = RobotDescription::icub(ArmVersion::V2);
        d.hand.speed_rad_s[0] = 0.0;
        assert!(Robot::new(d).is_err());
    }
}
