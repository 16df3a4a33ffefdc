//! Micro-benchmarks of the 1 ms physics step (for `catchds bench physics`). This module is
//! the only one that reads the wall clock, and it asserts nothing about it.
//!
//! - [`bench_steps`]: the bare world; the arm tracks a moving command (a slow sinusoid in
//!   every joint, inside the limits, hand opening and closing) while a ball is thrown at the
//!   palm every second.
//! - [`bench_scenario`]: a full scenario through [`Sim`] (scene, sensors, catch detector),
//!   the arm and hand tracking the same kind of moving command, a new episode (next seed)
//!   started whenever one ends.
//! - [`bench_breakdown`]: what the parts cost: the arm multibody alone, plus the finger
//!   segments, plus the ball and its contacts (the full throw scene).
//!
//! Times are per 20 ms control period divided by 20; the real-time factor is simulated
//! time over the wall time spent stepping (building a world, which settles the arm for
//! 0.5 s, is not counted).

use std::time::Instant;

use catchds_robot::hand::Hand;
use catchds_robot::{ARM_DOF, BOARD_DOF, Robot};
use nalgebra::Vector3;

use crate::WorldConfig;
use crate::scenario::Scenario;
use crate::sim::Sim;
use crate::world::{CONTROL_DT_S, PhysicsError, STEPS_PER_CONTROL, World};

/// What a benchmark measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchReport {
    /// Control periods simulated.
    pub periods: usize,
    /// Median wall time per 1 ms physics step \[µs\] (per period, divided by 20).
    pub step_us_median: f64,
    /// 99th percentile of the same \[µs\].
    pub step_us_p99: f64,
    /// Simulated time / wall time spent stepping.
    pub realtime_factor: f64,
    /// Rigid bodies in the world (at the end).
    pub bodies: usize,
    /// Most active contact pairs seen after a period.
    pub contacts_max: usize,
}

/// The moving command of the benchmarks at time `t_s`: every arm joint ±0.3 rad around
/// `start`, 0.5 Hz, phase-shifted per joint; the hand between open and closed (Eq. 11).
fn moving_command(start: &[f64; BOARD_DOF], hand: &Hand, t_s: f64) -> [f64; BOARD_DOF] {
    let mut cmd = *start;
    for (i, c) in cmd.iter_mut().enumerate().take(ARM_DOF) {
        *c = start[i] + 0.3 * (std::f64::consts::TAU * 0.5 * t_s + i as f64).sin();
    }
    let rho = 0.5 + 0.5 * (std::f64::consts::TAU * 0.4 * t_s).sin();
    if let Ok(q) = hand.joints(rho) {
        cmd[ARM_DOF..].copy_from_slice(&q);
    }
    cmd
}

/// Times `periods` calls of `period` (each simulating one control period and returning
/// the contact pairs active after it) and summarises them.
fn time_periods(
    periods: usize,
    mut period: impl FnMut(usize) -> Result<usize, PhysicsError>,
) -> Result<(Vec<f64>, f64, usize), PhysicsError> {
    let mut per_step_us = Vec::with_capacity(periods);
    let mut contacts_max = 0;
    let mut busy = 0.0;
    for p in 0..periods {
        let t0 = Instant::now();
        let contacts = period(p)?;
        let dt = t0.elapsed().as_secs_f64();
        busy += dt;
        per_step_us.push(dt * 1e6 / STEPS_PER_CONTROL as f64);
        contacts_max = contacts_max.max(contacts);
    }
    per_step_us.sort_by(f64::total_cmp);
    Ok((per_step_us, busy, contacts_max))
}

fn report(per_step_us: &[f64], busy_s: f64, bodies: usize, contacts_max: usize) -> BenchReport {
    let pick = |q: f64| catchds_robot::stats::quantile(per_step_us, q);
    BenchReport {
        periods: per_step_us.len(),
        step_us_median: pick(0.5),
        step_us_p99: pick(0.99),
        realtime_factor: per_step_us.len() as f64 * CONTROL_DT_S / busy_s.max(1e-12),
        bodies,
        contacts_max,
    }
}

fn periods_of(seconds: f64) -> usize {
    ((seconds / CONTROL_DT_S).round() as usize).max(1)
}

/// Simulates `seconds` of the moving-arm-plus-throws workload on a bare [`World`] and times
/// each 20 ms period.
pub fn bench_steps(robot: &Robot, config: WorldConfig, seconds: f64) -> Result<BenchReport, PhysicsError> {
    let mut world = World::new(robot, config)?;
    let start_q = world.joint_state().q_rad;
    let hand = robot.hand();
    let (us, busy, contacts_max) = time_periods(periods_of(seconds), |p| {
        let t = p as f64 * CONTROL_DT_S;
        if p % 50 == 0 {
            // A throw from 1.5 m in front, aimed to arrive at the palm in 0.3 s.
            let palm = world.palm_pose().position_m;
            let from = palm + Vector3::new(-1.5, 0.1, 0.0);
            let flight = 0.3;
            let g = Vector3::new(0.0, 0.0, -config.gravity_m_s2);
            let v = (palm - from) / flight - g * (0.5 * flight);
            world.set_ball(from, v)?;
        }
        world.step_control(&moving_command(&start_q, hand, t))?;
        Ok(world.active_contacts())
    })?;
    Ok(report(&us, busy, world.body_count(), contacts_max))
}

/// Simulates `seconds` of `scenario` from `seed` with the arm and hand tracking a moving
/// command, starting the next episode (seed + 1, …) whenever one ends, and times each
/// period of stepping.
pub fn bench_scenario(
    robot: &Robot,
    scenario: &Scenario,
    seed: u64,
    seconds: f64,
) -> Result<BenchReport, PhysicsError> {
    let mut sim = Sim::new(robot, scenario, seed)?;
    let start_q = sim.hold_command();
    let hand = robot.hand();
    let mut episode = 0u64;
    let mut restart: Option<Sim> = None;
    let periods = periods_of(seconds);
    let mut per_step_us = Vec::with_capacity(periods);
    let mut busy = 0.0;
    let mut contacts_max = 0;
    for _ in 0..periods {
        if let Some(next) = restart.take() {
            sim = next;
        }
        let cmd = moving_command(&start_q, hand, sim.time_s());
        let t0 = Instant::now();
        sim.step_control(&cmd)?;
        let dt = t0.elapsed().as_secs_f64();
        busy += dt;
        per_step_us.push(dt * 1e6 / STEPS_PER_CONTROL as f64);
        contacts_max = contacts_max.max(sim.world().active_contacts());
        if sim.outcome().is_some() {
            // Built outside the timed region.
            episode += 1;
            restart = Some(Sim::new(robot, scenario, seed.wrapping_add(episode))?);
        }
    }
    per_step_us.sort_by(f64::total_cmp);
    Ok(report(&per_step_us, busy, sim.world().body_count(), contacts_max))
}

/// What the parts of the full throw scene cost, each run for `seconds`, in order:
/// - `"arm multibody"`: the 7-link arm tracking the moving command, no finger bodies, the
///   ball disabled;
/// - `"arm + fingers (awake)"`: the same with the ten kinematic finger segments following
///   the hand, kept awake ([`crate::HandConfig::finger_wake_distance_m`] = 0);
/// - `"arm + fingers (asleep: ball away)"`: the same with the default wake distance (the
///   disabled ball lies 1 m away, so the fingers sleep);
/// - `"arm + fingers + ball (throw scene)"`: [`bench_scenario`] on the built-in `throw`
///   scenario (ball flight with drag, contacts, sensors, catch detector).
pub fn bench_breakdown(robot: &Robot, seconds: f64) -> Result<Vec<(String, BenchReport)>, PhysicsError> {
    let mut out = Vec::with_capacity(4);
    for (name, fingers, wake) in [
        ("arm multibody", false, 0.4),
        ("arm + fingers (awake)", true, 0.0),
        ("arm + fingers (asleep: ball away)", true, 0.4),
    ] {
        let mut config = WorldConfig::default();
        config.hand.fingers = fingers;
        config.hand.finger_wake_distance_m = wake;
        let mut world = World::new(robot, config)?;
        world.set_ball_enabled(false);
        let start_q = world.joint_state().q_rad;
        let hand = robot.hand();
        let (us, busy, contacts_max) = time_periods(periods_of(seconds), |p| {
            world.step_control(&moving_command(&start_q, hand, p as f64 * CONTROL_DT_S))?;
            Ok(world.active_contacts())
        })?;
        out.push((
            name.to_string(),
            report(&us, busy, world.body_count(), contacts_max),
        ));
    }
    let throw = Scenario::builtin("throw")?;
    out.push((
        "arm + fingers + ball (throw scene)".to_string(),
        bench_scenario(robot, &throw, 1, seconds)?,
    ));
    Ok(out)
}
