//! Every Zenoh key expression of catchds (DESIGN.md's key table). Services build keys
//! here and nowhere else. The robot segment mirrors the iCub's YARP prefixes: `icubSim` in
//! simulation, `icub` on hardware; switching between them changes nothing else.

use std::fmt;
use std::str::FromStr;

/// Root of every catchds key.
pub const ROOT: &str = "catchds";

/// A name that becomes one key segment (a robot, a service, an env id): 1–64 characters
/// from `[A-Za-z0-9_-]`, so it can never contain `/`, a wildcard or a Zenoh verbatim chunk.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RobotName(String);

/// Why a name cannot be a key segment.
#[derive(Debug, thiserror::Error, Clone, PartialEq, Eq)]
#[error("{name:?} cannot be a key segment: use 1 to 64 characters from [A-Za-z0-9_-] (e.g. icubSim, icub)")]
pub struct InvalidName {
    /// The name that was refused.
    pub name: String,
}

fn check_segment(name: &str) -> Result<(), InvalidName> {
    let ok = !name.is_empty()
        && name.len() <= 64
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(InvalidName {
            name: name.to_string(),
        })
    }
}

impl RobotName {
    /// The simulated iCub (`icubSim`).
    pub fn sim() -> Self {
        Self("icubSim".to_string())
    }
    /// The real iCub (`icub`).
    pub fn hardware() -> Self {
        Self("icub".to_string())
    }
    /// Validates `name` as a robot segment.
    pub fn new(name: &str) -> Result<Self, InvalidName> {
        check_segment(name)?;
        Ok(Self(name.to_string()))
    }
    /// The name as it appears in keys.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl FromStr for RobotName {
    type Err = InvalidName;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl fmt::Display for RobotName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// An env id of the gym bridge: a validated key segment, like [`RobotName`].
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct EnvId(String);

impl EnvId {
    /// Validates `id` as an env segment.
    pub fn new(id: &str) -> Result<Self, InvalidName> {
        check_segment(id)?;
        Ok(Self(id.to_string()))
    }
    /// The env id of index `i` (`"0"`, `"1"`, …).
    pub fn index(i: usize) -> Self {
        Self(i.to_string())
    }
    /// The id as it appears in keys.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl fmt::Display for EnvId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// A service name in liveliness tokens: a validated key segment.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ServiceName(String);

impl ServiceName {
    /// Validates `name` as a service segment.
    pub fn new(name: &str) -> Result<Self, InvalidName> {
        check_segment(name)?;
        Ok(Self(name.to_string()))
    }
    /// The name as it appears in keys.
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

/// `catchds/{robot}/right_arm/state`
pub fn joint_state(robot: &RobotName) -> String {
    format!("{ROOT}/{robot}/right_arm/state")
}
/// `catchds/{robot}/right_arm/command`
pub fn joint_command(robot: &RobotName) -> String {
    format!("{ROOT}/{robot}/right_arm/command")
}
/// `catchds/{robot}/ball/observation`
pub fn ball_observation(robot: &RobotName) -> String {
    format!("{ROOT}/{robot}/ball/observation")
}
/// `catchds/{robot}/catch/plan`
pub fn catch_plan(robot: &RobotName) -> String {
    format!("{ROOT}/{robot}/catch/plan")
}
/// `catchds/{robot}/catch/prediction`
pub fn catch_prediction(robot: &RobotName) -> String {
    format!("{ROOT}/{robot}/catch/prediction")
}
/// `catchds/{robot}/sim/reset` (simulation only)
pub fn sim_reset(robot: &RobotName) -> String {
    format!("{ROOT}/{robot}/sim/reset")
}
/// `catchds/{robot}/sim/step` (simulation, lockstep clock only)
pub fn sim_step(robot: &RobotName) -> String {
    format!("{ROOT}/{robot}/sim/step")
}
/// `catchds/{robot}/sim/events` (simulation only)
pub fn sim_events(robot: &RobotName) -> String {
    format!("{ROOT}/{robot}/sim/events")
}
/// `catchds/gym/{env}/reset`
pub fn gym_reset(env: &EnvId) -> String {
    format!("{ROOT}/gym/{env}/reset")
}
/// `catchds/gym/{env}/step`
pub fn gym_step(env: &EnvId) -> String {
    format!("{ROOT}/gym/{env}/step")
}
/// `catchds/gym/{env}/spec`
pub fn gym_spec(env: &EnvId) -> String {
    format!("{ROOT}/gym/{env}/spec")
}
/// `catchds/gym/batch/step`: steps many envs in one query.
pub fn gym_batch_step() -> String {
    format!("{ROOT}/gym/batch/step")
}
/// `catchds/@alive/{robot}/{service}`: the liveliness token of a running service.
pub fn alive(robot: &RobotName, service: &ServiceName) -> String {
    format!("{ROOT}/@alive/{robot}/{}", service.as_str())
}
/// `catchds/@alive/**`: every liveliness token.
pub fn alive_all() -> String {
    format!("{ROOT}/@alive/**")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_follow_the_design_table() {
        let r = RobotName::sim();
        assert_eq!(joint_state(&r), "catchds/icubSim/right_arm/state");
        assert_eq!(joint_command(&r), "catchds/icubSim/right_arm/command");
        assert_eq!(ball_observation(&r), "catchds/icubSim/ball/observation");
        assert_eq!(catch_plan(&r), "catchds/icubSim/catch/plan");
        assert_eq!(catch_prediction(&r), "catchds/icubSim/catch/prediction");
        assert_eq!(sim_reset(&r), "catchds/icubSim/sim/reset");
        assert_eq!(sim_events(&r), "catchds/icubSim/sim/events");
        let e = EnvId::index(3);
        assert_eq!(gym_step(&e), "catchds/gym/3/step");
        let s = ServiceName::new("physics").unwrap();
        assert_eq!(alive(&RobotName::hardware(), &s), "catchds/@alive/icub/physics");
    }

    #[test]
    fn switching_robot_changes_only_the_robot_segment() {
        let sim = joint_command(&RobotName::sim());
        let hw = joint_command(&RobotName::hardware());
        assert_eq!(sim.replace("icubSim", "icub"), hw);
    }

    #[test]
    fn names_that_would_break_a_key_are_refused() {
        for bad in ["", "a/b", "icub*", "**", "$*", "x y", &"a".repeat(65)] {
            assert!(RobotName::new(bad).is_err(), "{bad:?} accepted");
            assert!(EnvId::new(bad).is_err(), "{bad:?} accepted");
        }
        assert!("icub-2_sim".parse::<RobotName>().is_ok());
        let msg = RobotName::new("a/b").unwrap_err().to_string();
        assert!(msg.contains("[A-Za-z0-9_-]"), "{msg}");
    }
}
