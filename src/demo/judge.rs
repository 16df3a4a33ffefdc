//! The ground truth of a trial: the scene replayed in-process with the arm at rest, and
//! whether its true ball path is catchable from rest ([`Judge`]).

use catchds_controller::arm::{IkConfig, IkSolver, ReachConfig, ReachModel};
use catchds_controller::catching::{CatchConfig, CatchPlanner};
use catchds_controller::object::PathPoint;
use catchds_physics::scenario::Scenario;
use catchds_physics::sim::{SettledWorlds, Sim};
use catchds_robot::Robot;
use catchds_robot::kinematics::ArmKinematics;

use crate::throws::{ARM_SPAN_M, SHOULDER_M};

/// Ground truth of one trial: the true ball path with the arm at rest, and whether it is
/// catchable from rest.
pub struct Truth {
    /// Ball path every 20 ms until it reaches the ground, leaves or the episode ends.
    pub path: Vec<PathPoint>,
    /// Catchable from rest.
    pub catchable: bool,
    /// The replay world's fixed parts (the torso, the ground, the scene's own), for drawing.
    pub parts: Vec<catchds_physics::Part>,
    /// The wire scene's anchor every 20 ms of the replay (empty in other scenes): the
    /// anchor of the trial until the hand touches the ball or the replay ends.
    pub anchor: Vec<[f64; 3]>,
}

/// Step of the true path the judge plans on \[s\] (the simulated path, every control
/// period, refined on the Hermite interpolant of each period's two states).
const JUDGE_PATH_STEP_S: f64 = 0.005;

/// IK solves the judge may spend on one path (the catcher's planner: 3).
const JUDGE_IK_ATTEMPTS: usize = 200;

/// Judges catchability on the true path.
pub struct Judge {
    /// The settled worlds each replay copies (shared by the threads that judge).
    worlds: std::sync::Mutex<SettledWorlds>,
    kin: ArmKinematics,
    reach: ReachModel,
    ik: IkSolver,
    cfg: CatchConfig,
}

impl Judge {
    /// For `robot`, with the catcher's own catch settings.
    pub fn new(robot: &Robot, cfg: CatchConfig) -> anyhow::Result<Self> {
        let kin = robot.kinematics().clone();
        let reach = ReachModel::build(&kin, &ReachConfig::default())?;
        let ik = IkSolver::new(kin.clone(), IkConfig::default())?;
        Ok(Self {
            worlds: std::sync::Mutex::new(SettledWorlds::new(robot)),
            kin,
            reach,
            ik,
            cfg,
        })
    }

    /// Replays `scenario` with `seed` at rest and judges the true path.
    pub fn truth(&self, scenario: &Scenario, seed: u64) -> anyhow::Result<Truth> {
        let mut sim = {
            let mut worlds = self.worlds.lock().unwrap_or_else(|e| e.into_inner());
            Sim::from_settled(&mut worlds, scenario, seed)?
        };
        let hold = sim.hold_command();
        let periods = (scenario.max_duration_s() / catchds_physics::CONTROL_DT_S).ceil() as usize;
        let ground = scenario.world.ground_z_m + scenario.world.ball.radius_m + 0.005;
        let gravity = nalgebra::Vector3::new(0.0, 0.0, -scenario.world.gravity_m_s2);
        let k = scenario.world.ball.drag_per_mass();
        let mut path = Vec::with_capacity(periods + 1);
        // The simulated path, until the ball first touches the robot at rest (which would
        // not be where it is during a trial); from there on, free flight by the flight law.
        // Scene contacts before that (slope, obstacles, wire) are part of the truth.
        let mut free: Option<catchds_physics::BallState> = None;
        let parts = sim
            .world()
            .parts()
            .into_iter()
            .filter(|p| p.attach == catchds_physics::Attach::Fixed)
            .collect();
        let mut anchor = Vec::new();
        let mut t = 0.0;
        for _ in 0..periods {
            if let Some(a) = sim.anchor_position() {
                anchor.push([a.x, a.y, a.z]);
            }
            let b = free.unwrap_or_else(|| sim.true_ball());
            path.push(PathPoint {
                t_s: t,
                position_m: b.position_m,
                velocity_m_s: b.velocity_m_s,
            });
            if b.position_m.z < ground || (free.is_none() && sim.outcome().is_some()) {
                break;
            }
            let steps = catchds_physics::STEPS_PER_CONTROL;
            match free {
                Some(state) => {
                    free = Some(catchds_physics::ball::rk4_flight(
                        state, &gravity, k, 0.001, steps,
                    ));
                }
                None => {
                    let before = sim.true_ball();
                    sim.step_control(&hold)?;
                    let flight = catchds_physics::ball::rk4_flight(before, &gravity, k, 0.001, steps);
                    let jump = (sim.true_ball().velocity_m_s - flight.velocity_m_s).norm() > 0.05;
                    let near_arm = (before.position_m - SHOULDER_M).norm() < ARM_SPAN_M;
                    if jump && near_arm && !sim.on_wire() {
                        free = Some(flight);
                    }
                }
            }
            t += catchds_physics::CONTROL_DT_S;
        }
        let rest = self.kin.rest();
        let hand = self.kin.fk(&rest).position_m;
        // The whole episode is the horizon: the question is whether the path is catchable
        // at all from rest, not within the catcher's planning window. And the truth is not
        // held to the catcher's real-time budget: every point of the path every 5 ms is a
        // candidate, with as many IK solves as it takes. A throw that crosses a corner of
        // the workspace is in reach for only 20–40 ms, and with the periods' points and the
        // catcher's three solves the judge called 10 of 200 throws (seed 1) uncatchable
        // that the catcher then reached and touched, two of them caught.
        let mut cfg = self.cfg;
        cfg.max_catch_time_s = scenario.max_duration_s() + 1.0;
        cfg.direction_checks = usize::MAX;
        cfg.ik_attempts = JUDGE_IK_ATTEMPTS;
        let mut planner = CatchPlanner::new(cfg)?;
        let catchable = planner
            .plan(
                &refined(&path, JUDGE_PATH_STEP_S),
                0.0,
                &hand,
                &rest,
                &self.reach,
                &self.ik,
            )
            .is_ok();
        Ok(Truth {
            path,
            catchable,
            parts,
            anchor,
        })
    }
}

/// `path` with points every `step_s` in between its own, on the Hermite interpolant of
/// each pair (a contact inside a period shows as a smooth turn instead of a kink).
pub(crate) fn refined(path: &[PathPoint], step_s: f64) -> Vec<PathPoint> {
    let pieces = |a: &PathPoint, b: &PathPoint| ((b.t_s - a.t_s) / step_s).round().max(1.0) as usize;
    let len = path.windows(2).map(|p| pieces(&p[0], &p[1])).sum::<usize>() + 1;
    let mut out = Vec::with_capacity(len);
    for pair in path.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let n = pieces(a, b);
        out.extend((0..n).map(|i| a.hermite(b, a.t_s + (b.t_s - a.t_s) * i as f64 / n as f64)));
    }
    out.extend(path.last().copied());
    out
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn refined_puts_a_point_every_step_on_the_interpolant() {
        // Two 20 ms periods and one of 10 ms, refined to 5 ms: 4 + 4 + 2 pieces, 11 points.
        let at = |t: f64| PathPoint {
            t_s: t,
            position_m: Vector3::new(t, 0.0, -4.905 * t * t),
            velocity_m_s: Vector3::new(1.0, 0.0, -9.81 * t),
        };
        let path = [at(0.0), at(0.02), at(0.04), at(0.05)];
        let out = refined(&path, 0.005);
        assert_eq!(out.len(), 11);
        for (i, p) in out.iter().enumerate() {
            assert!((p.t_s - 0.005 * i as f64).abs() < 1e-12, "point {i} at {}", p.t_s);
            // A parabola is a cubic: the interpolant is exact.
            assert!((p.position_m - at(p.t_s).position_m).norm() < 1e-12, "point {i}");
        }
    }
}
