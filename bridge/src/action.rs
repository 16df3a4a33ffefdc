//! Action modes: from a normalised action to the 16 position targets of the right_arm
//! board (and back, for the expert's action). The formulas are in [`crate::spec`].
//!
//! The `task` mode solves the palm target with damped least squares IK (the catcher's
//! solver, [`IkSolver`]) warm-started from the previous solution, without restarts
//! (30 iterations at most): a stream of nearby targets converges over a few steps, and an
//! unreachable target costs bounded time and gives the closest configuration found.

use catchds_controller::arm::{IkConfig, IkSolver, IkTarget};
use catchds_robot::hand::Hand;
use catchds_robot::kinematics::{ArmKinematics, JointVector};
use catchds_robot::{ARM_DOF, BOARD_DOF, JointLimit, Robot};
use nalgebra::Vector3;

use crate::spec::{RESIDUAL_FRACTION, TASK_OFFSET_M};
use catchds_schemas::gym::ActionMode;

/// Why an action was refused.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ActionError {
    /// The action has the wrong number of entries for the mode.
    #[error("a `{mode}` action has {expected} entries, got {got}; check the env's action_mode")]
    Shape {
        /// Mode name.
        mode: &'static str,
        /// Entries the mode takes.
        expected: usize,
        /// Entries sent.
        got: usize,
    },
    /// An entry is NaN or infinite.
    #[error("action[{index}] is {value}: every entry must be a finite number in [-1, 1]")]
    NonFinite {
        /// Offending entry.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// `residual` needs the catcher's command, and this server has no models.
    #[error("the `residual` mode needs the catcher, and this server runs without models (--no-expert)")]
    NoExpert,
}

/// Maps actions to commands for one env (the IK warm start is per env).
#[derive(Debug, Clone)]
pub struct ActionMapper {
    limits: [JointLimit; BOARD_DOF],
    kin: ArmKinematics,
    ik: IkSolver,
    hand: Hand,
    rest: JointVector,
    rest_palm_m: Vector3<f64>,
    rest_direction: Vector3<f64>,
    q_ik: JointVector,
}

impl ActionMapper {
    /// A mapper for `robot`'s right arm.
    pub fn new(robot: &Robot) -> Result<Self, String> {
        let kin = robot.kinematics().clone();
        let cfg = IkConfig {
            max_iterations: 30,
            max_restarts: 0,
            ..IkConfig::default()
        };
        let ik = IkSolver::new(kin.clone(), cfg).map_err(|e| e.to_string())?;
        let rest = kin.rest();
        let pose = kin.fk(&rest);
        Ok(Self {
            limits: *robot.board_limits(),
            hand: robot.hand().clone(),
            rest_palm_m: pose.position_m,
            rest_direction: pose.palm_direction(),
            kin,
            ik,
            q_ik: rest,
            rest,
        })
    }

    /// Forgets the IK warm start (a new episode starts at rest).
    pub fn reset(&mut self) {
        self.q_ik = self.rest;
    }

    /// The command of the rest posture with the hand open (what the catcher sends at rest).
    pub fn rest_command(&self) -> [f64; BOARD_DOF] {
        self.board(&self.rest, self.hand.open())
    }

    fn board(&self, q: &JointVector, hand: &[f64; 9]) -> [f64; BOARD_DOF] {
        let mut c = catchds_robot::kinematics::board_vector(q, hand);
        for i in 0..BOARD_DOF {
            c[i] = self.limits[i].clamp(c[i]);
        }
        c
    }

    /// The command for `action` in `mode` (`expert`: the catcher's command, needed by
    /// `residual`); also whether any entry was clipped into \[-1, 1\].
    pub fn command(
        &mut self,
        mode: ActionMode,
        action: &[f64],
        expert: Option<&[f64; BOARD_DOF]>,
    ) -> Result<([f64; BOARD_DOF], bool), ActionError> {
        if action.len() != mode.dim() {
            return Err(ActionError::Shape {
                mode: mode.as_str(),
                expected: mode.dim(),
                got: action.len(),
            });
        }
        if let Some(index) = action.iter().position(|v| !v.is_finite()) {
            return Err(ActionError::NonFinite {
                index,
                value: action[index],
            });
        }
        let clipped = action.iter().any(|v| v.abs() > 1.0);
        let a = |i: usize| action[i].clamp(-1.0, 1.0);
        let mut c = [0.0; BOARD_DOF];
        match mode {
            ActionMode::Joint => {
                for (i, l) in self.limits.iter().enumerate() {
                    c[i] = l.min_rad + 0.5 * (a(i) + 1.0) * (l.max_rad - l.min_rad);
                }
            }
            ActionMode::Residual => {
                let base = expert.ok_or(ActionError::NoExpert)?;
                for (i, l) in self.limits.iter().enumerate() {
                    let half = 0.5 * (l.max_rad - l.min_rad);
                    c[i] = l.clamp(base[i] + a(i) * RESIDUAL_FRACTION * half);
                }
            }
            ActionMode::Task => {
                let p = self.rest_palm_m + TASK_OFFSET_M * Vector3::new(a(0), a(1), a(2));
                let mut o = Vector3::new(a(3), a(4), a(5));
                if o.norm() < 1e-3 {
                    o = self.rest_direction;
                }
                let rho = 0.5 * (a(6) + 1.0);
                if let Ok(target) = IkTarget::normalised([p.x, p.y, p.z], [o.x, o.y, o.z]) {
                    let sol = self.ik.solve(&target, &self.q_ik);
                    if sol.q.iter().all(|v| v.is_finite()) {
                        self.q_ik = sol.q;
                    }
                }
                let hand = self.hand.joints(rho).unwrap_or(*self.hand.open());
                c = self.board(&self.q_ik, &hand);
            }
        }
        Ok((c, clipped))
    }

    /// The action in `mode` that stands for `command` (the expert's action): `joint` inverts
    /// the linear map, `task` takes the forward kinematics of the arm joints and the ρ that
    /// best explains the hand joints, `residual` is zero. Clipped into \[-1, 1\].
    pub fn action_of(&self, mode: ActionMode, command: &[f64; BOARD_DOF]) -> Vec<f64> {
        let unit = |v: f64| if v.is_finite() { v.clamp(-1.0, 1.0) } else { 0.0 };
        match mode {
            ActionMode::Joint => self
                .limits
                .iter()
                .zip(command)
                .map(|(l, &q)| unit(2.0 * (q - l.min_rad) / (l.max_rad - l.min_rad) - 1.0))
                .collect(),
            ActionMode::Residual => vec![0.0; BOARD_DOF],
            ActionMode::Task => {
                let q = catchds_robot::kinematics::with_arm(&self.rest, command);
                let pose = self.kin.fk(&q);
                let d = (pose.position_m - self.rest_palm_m) / TASK_OFFSET_M;
                let o = pose.palm_direction();
                let mut hand = [0.0; 9];
                hand.copy_from_slice(&command[ARM_DOF..]);
                let rho = self.hand.grasp_of(&hand).unwrap_or(1.0);
                [d.x, d.y, d.z, o.x, o.y, o.z, 2.0 * rho - 1.0]
                    .into_iter()
                    .map(unit)
                    .collect()
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joint_actions_span_the_limits_and_invert() {
        let robot = Robot::default();
        let mut m = ActionMapper::new(&robot).unwrap();
        let limits = *robot.board_limits();
        let (lo, _) = m.command(ActionMode::Joint, &[-1.0; 16], None).unwrap();
        let (hi, clipped) = m.command(ActionMode::Joint, &[2.0; 16], None).unwrap();
        assert!(clipped);
        for i in 0..16 {
            assert!((lo[i] - limits[i].min_rad).abs() < 1e-12);
            assert!((hi[i] - limits[i].max_rad).abs() < 1e-12);
        }
        let a: Vec<f64> = (0..16).map(|i| -0.9 + 0.1 * i as f64).collect();
        let (c, clipped) = m.command(ActionMode::Joint, &a, None).unwrap();
        assert!(!clipped);
        let back = m.action_of(ActionMode::Joint, &c);
        for i in 0..16 {
            assert!((back[i] - a[i]).abs() < 1e-9, "{i}: {} vs {}", back[i], a[i]);
        }
    }

    #[test]
    fn bad_shapes_and_values_are_refused() {
        let mut m = ActionMapper::new(&Robot::default()).unwrap();
        assert_eq!(
            m.command(ActionMode::Task, &[0.0; 16], None).unwrap_err(),
            ActionError::Shape {
                mode: "task",
                expected: 7,
                got: 16
            }
        );
        let mut a = [0.0; 16];
        a[4] = f64::INFINITY;
        assert!(matches!(
            m.command(ActionMode::Joint, &a, None),
            Err(ActionError::NonFinite { index: 4, .. })
        ));
        assert_eq!(
            m.command(ActionMode::Residual, &[0.0; 16], None).unwrap_err(),
            ActionError::NoExpert
        );
    }

    #[test]
    fn a_zero_residual_is_the_expert_and_a_rest_task_is_rest() {
        let mut m = ActionMapper::new(&Robot::default()).unwrap();
        let expert = m.rest_command();
        let (c, _) = m
            .command(ActionMode::Residual, &[0.0; 16], Some(&expert))
            .unwrap();
        assert_eq!(c, expert);
        // The task action of the rest command, sent back, keeps the arm at rest.
        let a = m.action_of(ActionMode::Task, &expert);
        assert!(a[..3].iter().all(|v| v.abs() < 1e-9), "{a:?}");
        let (c, _) = m.command(ActionMode::Task, &a, None).unwrap();
        for i in 0..ARM_DOF {
            assert!(
                (c[i] - expert[i]).abs() < 1e-3,
                "joint {i}: {} vs {}",
                c[i],
                expert[i]
            );
        }
        // An offset target moves the palm there (within the IK's reach).
        let mut a2 = a.clone();
        a2[2] = 0.2 / TASK_OFFSET_M * 0.3; // 6 cm up
        for _ in 0..5 {
            let _ = m.command(ActionMode::Task, &a2, None).unwrap();
        }
        let (c, _) = m.command(ActionMode::Task, &a2, None).unwrap();
        let back = m.action_of(ActionMode::Task, &c);
        assert!((back[2] - a2[2]).abs() < 0.02, "{back:?} vs {a2:?}");
    }
}
