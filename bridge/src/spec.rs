//! The env's spaces and reward: what `catchds/gym/{env}/spec` documents.
//!
//! # Observation (38 × float32, every entry clipped into its bounds)
//! | index | name | meaning | bounds |
//! |---|---|---|---|
//! | 0–15 | `q/<joint>` | latest measured joint positions \[rad\], board order (7 arm, 9 hand) | joint limits ± 0.2 rad |
//! | 16–31 | `qd/<joint>` | latest measured joint velocities \[rad/s\] | ± 30 rad/s |
//! | 32–34 | `ball/x..z` | latest ball observation (noisy, delayed, root frame) \[m\]; zeros before the first | the measuring regions of the server's scenarios ± 0.25 m (and 0) |
//! | 35 | `ball/detected` | 1 if an observation was delivered during the last step, else 0 | \[0, 1\] |
//! | 36 | `ball/age_s` | time since the latest observation was measured \[s\]; the upper bound before the first | \[0, T_max\] |
//! | 37 | `time_s` | episode time \[s\] | \[0, T_max\] |
//!
//! T_max is the longest time limit of the server's scenarios + 1 s. The joint values are
//! the last 100 Hz joint state the sensors delivered (on the `keys` backend: the last
//! `right_arm/state`); the ball values come from `ball/observation` only, never from the
//! true ball.
//!
//! # Actions (float32, every entry in \[-1, 1\]; outside values are clipped)
//! - `joint` (16): target q_i = min_i + (a_i + 1)/2 (max_i − min_i) over the board limits.
//! - `task` (7): palm position = rest palm position + 0.3 m × a\[0..3\]; palm direction
//!   a\[3..6\] (normalised; shorter than 1e-3 keeps the rest direction); grasp
//!   ρ = (a\[6\] + 1)/2 (1 open, 0 closed). Damped least squares IK from the last solution
//!   gives the 7 arm joints, Eq. 11 the 9 hand joints.
//! - `residual` (16): target = the catcher's command + a_i × 0.25 × (max_i − min_i)/2,
//!   clamped into the limits. a = 0 is the expert.
//!
//! # Reward
//! r = 1.0 × (d_prev − d) + 10 × \[caught this step\] − 1.0 × Σ_i (u_i − u_prev,i)², with
//! d the true palm–ball distance \[m\] (potential-based shaping: over an episode it sums to
//! d_0 − d_end, so it does not change which policy is optimal) and u the 16-joint command
//! in force \[rad\] (the effort term penalises jerky commands in every action mode).

use catchds_physics::scenario::Scenario;
use catchds_robot::{BOARD_DOF, Robot};

use catchds_schemas::gym::{ActionMode, ActionSpec, BoxSpec, RewardSpec};

/// Entries of the observation.
pub const OBS_DIM: usize = 2 * BOARD_DOF + 6;
/// Index of the first joint velocity.
pub const OBS_QD: usize = BOARD_DOF;
/// Index of the ball position.
pub const OBS_BALL: usize = 2 * BOARD_DOF;
/// Index of the detected flag.
pub const OBS_DETECTED: usize = OBS_BALL + 3;
/// Index of the observation age.
pub const OBS_AGE: usize = OBS_BALL + 4;
/// Index of the episode time.
pub const OBS_TIME: usize = OBS_BALL + 5;

/// Margin of the joint position bounds beyond the board limits \[rad\].
pub const Q_MARGIN_RAD: f64 = 0.2;
/// Bound of the joint velocities \[rad/s\].
pub const QD_MAX_RAD_S: f64 = 30.0;
/// Margin of the ball position bounds beyond the measuring regions \[m\].
pub const BALL_MARGIN_M: f64 = 0.25;
/// Range of the `task` mode's palm offset per unit of action \[m\].
pub const TASK_OFFSET_M: f64 = 0.3;
/// Fraction of the half joint range a `residual` action of 1 adds.
pub const RESIDUAL_FRACTION: f64 = 0.25;

/// The reward's weights (defaults in [`RewardConfig::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RewardConfig {
    /// Per metre the palm–ball distance shrinks (default `1.0`).
    pub approach_per_m: f64,
    /// On the step the ball is caught (default `10.0`).
    pub catch_bonus: f64,
    /// Per rad² of command change, summed over the 16 joints (default `1.0`).
    pub effort_per_rad2: f64,
}

impl Default for RewardConfig {
    fn default() -> Self {
        Self {
            approach_per_m: 1.0,
            catch_bonus: 10.0,
            effort_per_rad2: 1.0,
        }
    }
}

impl RewardConfig {
    /// The spec's description of this reward.
    pub fn spec(&self) -> RewardSpec {
        RewardSpec {
            approach_per_m: self.approach_per_m,
            catch_bonus: self.catch_bonus,
            effort_per_rad2: self.effort_per_rad2,
            doc: format!(
                "r = {a} * (d_prev - d) + {c} * [caught this step] - {e} * sum_i (u_i - u_prev_i)^2; \
                 d: true palm-ball distance [m] (potential-based shaping), u: 16-joint command in force [rad]",
                a = self.approach_per_m,
                c = self.catch_bonus,
                e = self.effort_per_rad2
            ),
        }
    }
}

/// The observation bounds and names of one server (they depend on its scenarios).
#[derive(Debug, Clone, PartialEq)]
pub struct ObsSpace {
    /// Lower bounds.
    pub low: [f64; OBS_DIM],
    /// Upper bounds.
    pub high: [f64; OBS_DIM],
    /// The longest episode time any scenario allows + 1 s \[s\].
    pub t_max_s: f64,
    /// Entry names (`q/<joint>`, `qd/<joint>` with the robot's joint names, `ball/x`, …).
    pub names: Vec<String>,
}

impl ObsSpace {
    /// Bounds covering every scenario in `scenarios`.
    pub fn new<'a>(robot: &Robot, scenarios: impl IntoIterator<Item = &'a Scenario>) -> Self {
        let limits = robot.board_limits();
        let mut low = [0.0; OBS_DIM];
        let mut high = [0.0; OBS_DIM];
        for i in 0..BOARD_DOF {
            low[i] = limits[i].min_rad - Q_MARGIN_RAD;
            high[i] = limits[i].max_rad + Q_MARGIN_RAD;
            low[OBS_QD + i] = -QD_MAX_RAD_S;
            high[OBS_QD + i] = QD_MAX_RAD_S;
        }
        // Zeros stand for "no observation yet", so 0 is always inside.
        let mut lo = [0.0f64; 3];
        let mut hi = [0.0f64; 3];
        let mut t_max: f64 = 0.0;
        for s in scenarios {
            for k in 0..3 {
                lo[k] = lo[k].min(s.sensors.region_min_m[k] - BALL_MARGIN_M);
                hi[k] = hi[k].max(s.sensors.region_max_m[k] + BALL_MARGIN_M);
            }
            t_max = t_max.max(s.max_duration_s());
        }
        let t_max_s = t_max + 1.0;
        low[OBS_BALL..OBS_BALL + 3].copy_from_slice(&lo);
        high[OBS_BALL..OBS_BALL + 3].copy_from_slice(&hi);
        high[OBS_DETECTED] = 1.0;
        high[OBS_AGE] = t_max_s;
        high[OBS_TIME] = t_max_s;
        Self {
            low,
            high,
            t_max_s,
            names: Self::names(robot),
        }
    }

    /// Clips `obs` into the bounds (NaN becomes the lower bound).
    pub fn clip(&self, obs: &mut [f64; OBS_DIM]) {
        for i in 0..OBS_DIM {
            let v = obs[i];
            obs[i] = if v.is_nan() {
                self.low[i]
            } else {
                v.max(self.low[i]).min(self.high[i])
            };
        }
    }

    fn names(robot: &Robot) -> Vec<String> {
        let joints = robot.description().board_joint_names();
        let mut n: Vec<String> = joints.iter().map(|j| format!("q/{j}")).collect();
        n.extend(joints.iter().map(|j| format!("qd/{j}")));
        for s in [
            "ball/x",
            "ball/y",
            "ball/z",
            "ball/detected",
            "ball/age_s",
            "time_s",
        ] {
            n.push(s.to_string());
        }
        n
    }

    /// The spec's observation space.
    pub fn spec(&self) -> BoxSpec {
        BoxSpec {
            names: self.names.clone(),
            low: self.low.to_vec(),
            high: self.high.to_vec(),
            dtype: "float32".into(),
            doc: "q [rad] x16, qd [rad/s] x16 (latest joint state, board order), ball x,y,z [m] \
                  (latest noisy ball observation, root frame; zeros before the first), ball detected \
                  (1 if an observation arrived during the last step), ball age [s] (since its \
                  measurement), episode time [s]; clipped into the bounds"
                .into(),
        }
    }
}

/// The action space of `mode` for `robot`'s joints.
pub fn action_spec(robot: &Robot, mode: ActionMode) -> ActionSpec {
    let joints = robot.description().board_joint_names();
    let n = mode.dim();
    let (names, doc): (Vec<String>, &str) = match mode {
        ActionMode::Joint => (
            joints.iter().map(|j| format!("target/{j}")).collect(),
            "16 joint position targets, -1..1 mapped linearly onto each joint's board limits",
        ),
        ActionMode::Residual => (
            joints.iter().map(|j| format!("residual/{j}")).collect(),
            "16 offsets added to the catcher's command: a * 0.25 * (max - min) / 2 [rad], clamped into the limits",
        ),
        ActionMode::Task => (
            [
                "palm/dx", "palm/dy", "palm/dz", "palm/ox", "palm/oy", "palm/oz", "grasp",
            ]
            .iter()
            .map(|s| s.to_string())
            .collect(),
            "palm position = rest palm position + 0.3 m * a[0:3] (root frame); palm direction a[3:6] \
             (normalised; |a[3:6]| < 1e-3 keeps the rest direction); grasp rho = (a[6] + 1) / 2 (1 open, 0 closed)",
        ),
    };
    ActionSpec {
        mode,
        space: BoxSpec {
            names,
            low: vec![-1.0; n],
            high: vec![1.0; n],
            dtype: "float32".into(),
            doc: format!("{doc}; values outside [-1, 1] are clipped"),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_cover_the_builtin_scenes_and_zero() {
        let scenes: Vec<Scenario> = Scenario::builtin_names()
            .iter()
            .map(|n| Scenario::builtin(n).unwrap())
            .collect();
        let space = ObsSpace::new(&Robot::default(), &scenes);
        for i in 0..OBS_DIM {
            assert!(space.low[i] < space.high[i], "entry {i}");
            assert!(space.low[i].is_finite() && space.high[i].is_finite());
        }
        for k in 0..3 {
            assert!(space.low[OBS_BALL + k] <= 0.0 && space.high[OBS_BALL + k] >= 0.0);
        }
        assert_eq!(space.names.len(), OBS_DIM);
        assert!(space.t_max_s >= 9.0, "the wire scene runs 8 s");
        let mut o = [f64::NAN; OBS_DIM];
        o[OBS_TIME] = 1e9;
        space.clip(&mut o);
        assert_eq!(o[0], space.low[0]);
        assert_eq!(o[OBS_TIME], space.high[OBS_TIME]);
    }

    #[test]
    fn observation_and_action_names_are_the_described_robots() {
        let mut description = catchds_robot::RobotDescription::icub(catchds_robot::ArmVersion::V2);
        description.arm.joint_names[catchds_robot::TORSO_DOF + 3] = "elbow".into();
        let robot = Robot::new(description).unwrap();
        let scenes = [Scenario::builtin("throw").unwrap()];
        let names = ObsSpace::new(&robot, &scenes).spec().names;
        assert_eq!(
            (names[3].as_str(), names[16 + 3].as_str()),
            ("q/elbow", "qd/elbow")
        );
        let joint = action_spec(&robot, ActionMode::Joint);
        assert_eq!(joint.space.names[3], "target/elbow");
        let default = ObsSpace::new(&Robot::default(), &scenes).spec().names;
        assert_eq!(default[3], "q/r_elbow");
    }

    #[test]
    fn action_spaces_are_normalised() {
        for m in ActionMode::ALL {
            let s = action_spec(&Robot::default(), m);
            assert_eq!(s.space.names.len(), m.dim());
            assert!(s.space.low.iter().all(|&v| v == -1.0));
            assert!(s.space.high.iter().all(|&v| v == 1.0));
        }
    }
}
