//! Ball throws recorded in a physics scene with the arm at rest: what the sensors saw, and
//! the true path (the data `catchds record throws` writes and `catchds train ball` learns
//! from, and the ground truth `catchds bench ball` scores against).

use anyhow::bail;
use catchds_controller::object::{PathPoint, Throw, Throws};
use catchds_physics::scenario::Scenario;
use catchds_physics::sim::Sim;
use catchds_robot::Robot;
use catchds_schemas::messages::BallObservation;
use nalgebra::Vector3;

/// What one recorded throw gives: what the sensors saw, and the truth every 10 ms.
pub struct Recorded {
    /// Observed positions (noisy, delayed, only inside the measuring region).
    pub observed: Throw,
    /// True ball centre every 10 ms (control periods and their interpolated midpoints).
    pub truth: Throw,
}

/// The right shoulder in the root frame \[m\] (ICUB.md) and a sphere around it that holds
/// the arm at rest: a velocity jump of the ball inside it is a contact with the resting arm.
pub const SHOULDER_M: Vector3<f64> = Vector3::new(-0.011, 0.110, 0.175);
/// The radius of that sphere \[m\].
pub const ARM_SPAN_M: f64 = 0.5;

/// Records one throw of `scenario` with the arm holding its rest posture: observations
/// of the ball's motion, scene contacts included (the slope, its obstacles, the wire: they
/// are the motion a per-scene model learns), until the ball first touches the robot or the
/// ground, or the episode ends. A touch shows as a velocity the flight law cannot explain,
/// near the resting arm (and not while the ball hangs on the wire) or near the ground.
pub fn record_throw(robot: &Robot, scenario: &Scenario, seed: u64, id: &str) -> anyhow::Result<Recorded> {
    let mut sim = Sim::new(robot, scenario, seed)?;
    let hold = sim.hold_command();
    let mut obs: Vec<BallObservation> = Vec::new();
    let mut observed = Throw {
        id: id.to_string(),
        t_s: Vec::new(),
        position_m: Vec::new(),
    };
    let mut truth = Throw {
        id: id.to_string(),
        t_s: Vec::new(),
        position_m: Vec::new(),
    };
    let max_periods = (scenario.max_duration_s() / catchds_physics::CONTROL_DT_S).ceil() as usize;
    let ground = scenario.world.ground_z_m + scenario.world.ball.radius_m + 0.01;
    let mut cut = f64::INFINITY;
    let law = catchds_physics::ball::rk4_flight;
    let gravity = Vector3::new(0.0, 0.0, -scenario.world.gravity_m_s2);
    let k = scenario.world.ball.drag_per_mass();
    for _ in 0..max_periods {
        // The truth at every period boundary, and halfway (10 ms, the observations' grid,
        // where the evaluation's t₀ + H fall): the cubic Hermite interpolant of the true
        // states at the two boundaries, exact to ~h⁴/384·x⁗ (≪ 1 µm). The evaluation
        // interpolates linearly in between; over 20 ms that alone was off by |ẍ| h²/8, 0.5 mm
        // (gravity) to 0.8 mm (a beach ball's gravity and drag), at every scored time.
        let t_before = sim.time_s();
        let before = sim.true_ball();
        truth.t_s.push(t_before);
        truth.position_m.push(before.position_m);
        sim.step_control(&hold)?;
        sim.drain_ball_observations(&mut obs);
        // A contact (robot, ground, scene) shows as a velocity the flight law cannot
        // explain; contacts last a millisecond, so the contact list after the period would
        // miss most of them.
        let after = sim.true_ball();
        let free = law(before, &gravity, k, 0.001, catchds_physics::STEPS_PER_CONTROL);
        let jump = (after.velocity_m_s - free.velocity_m_s).norm() > 0.05;
        let near_arm = (before.position_m - SHOULDER_M).norm() < ARM_SPAN_M && !sim.on_wire();
        let near_ground = before.position_m.z.min(after.position_m.z) < ground + 0.05;
        if jump && (near_arm || near_ground) {
            cut = cut.min(t_before);
            break;
        }
        let at = |t_s: f64, b: &catchds_physics::BallState| PathPoint {
            t_s,
            position_m: b.position_m,
            velocity_m_s: b.velocity_m_s,
        };
        let (a, b) = (at(t_before, &before), at(sim.time_s(), &after));
        let mid = a.hermite(&b, 0.5 * (a.t_s + b.t_s));
        truth.t_s.push(mid.t_s);
        truth.position_m.push(mid.position_m);
        if sim.outcome().is_some() || sim.true_ball().position_m.z < ground {
            break;
        }
    }
    sim.drain_ball_observations(&mut obs);
    let cut = sim
        .outcome()
        .and_then(|e| e.contact_time_s)
        .unwrap_or(f64::INFINITY)
        .min(sim.outcome().map_or(f64::INFINITY, |e| e.time_s))
        .min(cut);
    for o in obs.iter().filter(|o| o.stamp_s < cut) {
        observed.t_s.push(o.stamp_s);
        observed.position_m.push(Vector3::from(o.position_m));
    }
    truth.t_s.retain(|t| *t < cut);
    truth.position_m.truncate(truth.t_s.len());
    Ok(Recorded { observed, truth })
}

/// Records `count` throws that were observed at least 0.3 s (out-of-reach throws included).
pub fn record_many(
    robot: &Robot,
    scenario: &Scenario,
    count: usize,
    seed: u64,
) -> anyhow::Result<(Throws, Throws)> {
    let mut observed = Vec::new();
    let mut truth = Vec::new();
    let mut s = seed;
    let mut tries = 0;
    while observed.len() < count {
        tries += 1;
        if tries > count * 10 + 20 {
            bail!(
                "only {} of {count} throws of `{}` were observed for 0.3 s or more; check the scenario's measuring region",
                observed.len(),
                scenario.name
            );
        }
        let r = record_throw(robot, scenario, s, &format!("{}", observed.len() + 1))?;
        s += 1;
        let span = match (r.observed.t_s.first(), r.observed.t_s.last()) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        };
        if span >= 0.3 {
            observed.push(r.observed);
            truth.push(r.truth);
        }
    }
    Ok((Throws { throws: observed }, Throws { throws: truth }))
}
