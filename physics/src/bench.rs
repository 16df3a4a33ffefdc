//! A micro-benchmark of the world's 1 ms step (for `catchds bench physics`): the arm tracks a
//! moving command (a slow sinusoid in every joint, inside the limits, hand opening and
//! closing) while a ball is thrown at the palm every second. This module is the only one
//! that reads the wall clock, and it asserts nothing about it.

use std::time::Instant;

use catchds_schemas::robot::{ARM_DOF, BOARD_DOF};
use nalgebra::Vector3;

use crate::WorldConfig;
use crate::world::{PhysicsError, STEPS_PER_CONTROL, World};

/// What [`bench_steps`] measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchReport {
    /// Control periods simulated.
    pub periods: usize,
    /// Median wall time per 1 ms physics step \[µs\] (per period, divided by 20).
    pub step_us_median: f64,
    /// 99th percentile of the same \[µs\].
    pub step_us_p99: f64,
    /// Simulated time / wall time.
    pub realtime_factor: f64,
    /// Rigid bodies in the world.
    pub bodies: usize,
    /// Most active contact pairs seen after a period.
    pub contacts_max: usize,
}

/// Simulates `seconds` of the moving-arm-plus-throws workload and times each 20 ms period.
pub fn bench_steps(config: WorldConfig, seconds: f64) -> Result<BenchReport, PhysicsError> {
    let mut world = World::new(config)?;
    let periods = ((seconds / crate::CONTROL_DT_S).round() as usize).max(1);
    let start_q = world.joint_state().q_rad;
    let mut per_step_us = Vec::with_capacity(periods);
    let mut contacts_max = 0;
    let total = Instant::now();
    for p in 0..periods {
        let t = p as f64 * crate::CONTROL_DT_S;
        if p % 50 == 0 {
            // A throw from 1.5 m in front, aimed to arrive at the palm in 0.3 s.
            let palm = world.palm_pose().position_m;
            let from = palm + Vector3::new(-1.5, 0.1, 0.0);
            let flight = 0.3;
            let g = Vector3::new(0.0, 0.0, -config.gravity_m_s2);
            let v = (palm - from) / flight - g * (0.5 * flight);
            world.set_ball(from, v)?;
        }
        let mut cmd = [0.0; BOARD_DOF];
        for i in 0..BOARD_DOF {
            let amp = if i < ARM_DOF { 0.3 } else { 0.5 };
            cmd[i] = start_q[i] + amp * (std::f64::consts::TAU * 0.5 * t + i as f64).sin();
        }
        let t0 = Instant::now();
        world.step_control(&cmd)?;
        per_step_us.push(t0.elapsed().as_secs_f64() * 1e6 / STEPS_PER_CONTROL as f64);
        contacts_max = contacts_max.max(world.active_contacts());
    }
    let wall = total.elapsed().as_secs_f64();
    per_step_us.sort_by(f64::total_cmp);
    let pick = |q: f64| per_step_us[((per_step_us.len() - 1) as f64 * q).round() as usize];
    Ok(BenchReport {
        periods,
        step_us_median: pick(0.5),
        step_us_p99: pick(0.99),
        realtime_factor: world.time_s() / wall,
        bodies: world.body_count(),
        contacts_max,
    })
}
