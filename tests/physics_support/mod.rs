#![allow(clippy::unwrap_used, clippy::expect_used)]
//! Helpers shared by the physics integration tests that pose the arm by IK (they need the
//! controller as well as the physics, so they live here and not in physics/tests).
#![allow(dead_code)]

use catchds_controller::arm::{IkConfig, IkSolver, IkTarget};
use catchds_physics::{Scenario, Sim};
use catchds_robot::Robot;
use catchds_robot::kinematics::ArmKinematics;
use catchds_robot::{ARM_DOF, ArmVersion, BOARD_DOF, JointLimit, RobotDescription};
use nalgebra::Vector3;

pub const DEG: f64 = std::f64::consts::PI / 180.0;

pub fn limits() -> [JointLimit; BOARD_DOF] {
    RobotDescription::icub(ArmVersion::V2).board_limits()
}

/// Largest excursion beyond the joint limits \[rad\] (0 if inside).
pub fn limit_excess(q: &[f64; BOARD_DOF]) -> f64 {
    q.iter()
        .zip(limits())
        .map(|(v, l)| (l.min_rad - v).max(v - l.max_rad).max(0.0))
        .fold(0.0, f64::max)
}

/// Arm joints (board 0–6) that put the palm at (−0.35, 0.10, 0.10) m facing straight up,
/// from the damped-least-squares IK (reachable there to 0.1 mm and 0.03°).
pub fn palm_up_arm() -> [f64; ARM_DOF] {
    let kin = ArmKinematics::icub(ArmVersion::V2);
    let ik = IkSolver::new(kin.clone(), IkConfig::default()).expect("default IK config");
    let target = IkTarget::new([-0.35, 0.10, 0.10], [0.0, 0.0, 1.0]).expect("unit direction");
    let sol = ik.solve(&target, &kin.rest());
    assert!(sol.reachable, "palm-up target unreachable: {sol:?}");
    catchds_robot::kinematics::arm_joints(&sol.q)
}

/// A ball parked in the air far from the robot (re-placed every period it hardly falls).
pub fn parked() -> Vector3<f64> {
    Vector3::new(-1.5, -1.0, 1.0)
}

/// A throw-scenario episode with a long time limit, the arm moved (1 s) to the palm-up
/// posture with the hand open while the ball is kept parked; returns it and the command.
pub fn palm_up_sim(max_duration_s: f64) -> (Sim, [f64; BOARD_DOF]) {
    let mut scenario = Scenario::builtin("throw").expect("built-in");
    scenario.episode.max_duration_s = Some(max_duration_s);
    let mut sim = Sim::new(&Robot::default(), &scenario, 1).expect("sim");
    let mut cmd = sim.hold_command();
    cmd[..ARM_DOF].copy_from_slice(&palm_up_arm());
    for _ in 0..50 {
        sim.set_ball(parked(), Vector3::zeros()).expect("finite");
        sim.step_control(&cmd).expect("in-limit command");
    }
    assert!(sim.outcome().is_none(), "{:?}", sim.outcome());
    (sim, cmd)
}
