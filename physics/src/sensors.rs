//! Simulated sensors: the ball tracker and the joint encoders.
//!
//! - Ball: sampled every `1000 / rate_hz` physics steps (100 Hz by default) from the true
//!   ball centre, only while it is inside the measuring region (the paper tracks the ball
//!   only inside a predefined 3-D region), dropped at random with
//!   [`SensorConfig::dropout_probability`], blurred by Gaussian noise of σ =
//!   [`SensorConfig::noise_std_m`] per axis (Box–Muller from the sensors' own seeded
//!   stream), stamped with the time of measurement and delivered once
//!   [`SensorConfig::latency_s`] has elapsed.
//! - Joints: [`crate::World::joint_state`] at `joint_rate_hz`, stamped, no latency.
//!
//! Every sample consumes the same five uniforms whatever the settings (four for two
//! Box–Muller pairs, of which three normals are used, one for the drop-out), so changing
//! σ, the drop-out probability or the region never shifts the noise of the other samples.

use std::collections::VecDeque;

use catchds_robot::rng::Rng;
use catchds_schemas::messages::{BallObservation, JointState};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::world::{PHYSICS_DT_S, World};

/// Steps per second of the physics clock.
const STEPS_PER_S: f64 = 1.0 / PHYSICS_DT_S;

/// Sensor settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorConfig {
    /// Ball observation rate \[Hz\]; must divide 1000 (default: `100.0`).
    pub rate_hz: f64,
    /// Gaussian noise per axis \[m\] (default: `0.003`).
    pub noise_std_m: f64,
    /// Delay from measurement to delivery \[s\], rounded to whole 1 ms steps (default: `0.02`).
    pub latency_s: f64,
    /// Probability that a sample inside the region is lost (default: `0.0`).
    pub dropout_probability: f64,
    /// Lower corner of the measuring region, root frame \[m\] (default: `[-3.5, -1.5, -0.6]`:
    /// 3.5 m in front of the robot, the ground).
    pub region_min_m: [f64; 3],
    /// Upper corner of the measuring region \[m\] (default: `[0.3, 1.5, 1.4]`: just behind
    /// the robot, 2 m above the ground).
    pub region_max_m: [f64; 3],
    /// Joint state rate \[Hz\]; must divide 1000 (default: `100.0`).
    pub joint_rate_hz: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            rate_hz: 100.0,
            noise_std_m: 0.003,
            latency_s: 0.02,
            dropout_probability: 0.0,
            region_min_m: [-3.5, -1.5, -0.6],
            region_max_m: [0.3, 1.5, 1.4],
            joint_rate_hz: 100.0,
        }
    }
}

/// Steps between samples for a rate that must divide 1000 Hz.
fn period_steps(rate_hz: f64) -> Option<u64> {
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= STEPS_PER_S) {
        return None;
    }
    let p = (STEPS_PER_S / rate_hz).round();
    ((p * rate_hz - STEPS_PER_S).abs() < 1e-9).then_some(p as u64)
}

impl SensorConfig {
    /// Checks the settings; on error returns the field and what is wrong.
    pub fn validate(&self) -> Result<(), (String, String)> {
        for (field, r) in [("rate_hz", self.rate_hz), ("joint_rate_hz", self.joint_rate_hz)] {
            if period_steps(r).is_none() {
                return Err((
                    field.into(),
                    format!("is {r}: give a rate that divides 1000 Hz (e.g. 100, 200, 500)"),
                ));
            }
        }
        for (field, x) in [("noise_std_m", self.noise_std_m), ("latency_s", self.latency_s)] {
            if !(x.is_finite() && x >= 0.0) {
                return Err((field.into(), format!("is {x}: it must be a finite number ≥ 0")));
            }
        }
        let p = self.dropout_probability;
        if !(p.is_finite() && (0.0..=1.0).contains(&p)) {
            return Err((
                "dropout_probability".into(),
                format!("is {p}: it must lie within [0, 1]"),
            ));
        }
        for i in 0..3 {
            let (lo, hi) = (self.region_min_m[i], self.region_max_m[i]);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err((
                    format!("region_min_m/region_max_m[{i}]"),
                    format!("is [{lo}, {hi}]: give finite corners with min < max"),
                ));
            }
        }
        Ok(())
    }

    /// Whether `p` (root frame) is inside the measuring region.
    pub fn in_region(&self, p: &Vector3<f64>) -> bool {
        (0..3).all(|i| p[i] >= self.region_min_m[i] && p[i] <= self.region_max_m[i])
    }
}

/// Two independent standard normals from two uniforms (Box–Muller).
fn box_muller(rng: &mut Rng) -> (f64, f64) {
    let u1 = 1.0 - rng.uniform(); // (0, 1]: ln is finite
    let u2 = rng.uniform();
    let r = (-2.0 * u1.ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
    (r * c, r * s)
}

/// The sensors' state during one episode.
#[derive(Debug, Clone)]
pub(crate) struct Sensors {
    config: SensorConfig,
    rng: Rng,
    ball_period: u64,
    joint_period: u64,
    latency_steps: u64,
    /// Measured but not yet delivered: (step at which it is delivered, observation).
    pending: VecDeque<(u64, BallObservation)>,
    joints: Vec<JointState>,
}

impl Sensors {
    /// Sensors for a validated `config`, drawing noise from `rng`.
    pub(crate) fn new(config: SensorConfig, rng: Rng) -> Self {
        Self {
            ball_period: period_steps(config.rate_hz).unwrap_or(10),
            joint_period: period_steps(config.joint_rate_hz).unwrap_or(10),
            latency_steps: (config.latency_s * STEPS_PER_S).round() as u64,
            config,
            rng,
            pending: VecDeque::new(),
            joints: Vec::new(),
        }
    }

    /// Samples at physics step `step` (the world's state at time `step` ms).
    pub(crate) fn sample(&mut self, step: u64, world: &World) {
        let t = step as f64 * PHYSICS_DT_S;
        if step.is_multiple_of(self.ball_period) {
            let (n0, n1) = box_muller(&mut self.rng);
            let (n2, _) = box_muller(&mut self.rng);
            let drop = self.rng.uniform() < self.config.dropout_probability;
            let p = world.ball_state().position_m;
            if self.config.in_region(&p) && !drop {
                let s = self.config.noise_std_m;
                let noisy = [p.x + s * n0, p.y + s * n1, p.z + s * n2];
                self.pending
                    .push_back((step + self.latency_steps, BallObservation::new(t, noisy)));
            }
        }
        if step.is_multiple_of(self.joint_period) {
            let js = world.joint_state();
            self.joints.push(JointState::new(t, js.q_rad, js.qd_rad_s));
        }
    }

    /// Moves the ball observations delivered by step `now` (inclusive) into `out`.
    pub(crate) fn drain_ball(&mut self, now: u64, out: &mut Vec<BallObservation>) {
        while let Some((due, _)) = self.pending.front() {
            if *due > now {
                break;
            }
            if let Some((_, obs)) = self.pending.pop_front() {
                out.push(obs);
            }
        }
    }

    /// Moves the joint states sampled so far into `out`.
    pub(crate) fn drain_joints(&mut self, out: &mut Vec<JointState>) {
        out.append(&mut self.joints);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rates_must_divide_the_physics_clock() {
        assert_eq!(period_steps(100.0), Some(10));
        assert_eq!(period_steps(1000.0), Some(1));
        assert_eq!(period_steps(300.0), None);
        assert_eq!(period_steps(0.0), None);
        assert_eq!(period_steps(f64::NAN), None);
        let c = SensorConfig {
            rate_hz: 30.0,
            ..SensorConfig::default()
        };
        assert_eq!(c.validate().unwrap_err().0, "rate_hz");
        SensorConfig::default().validate().unwrap();
    }

    #[test]
    fn box_muller_gives_standard_normals() {
        let mut rng = Rng::new(3);
        let n = 100_000;
        let (mut s1, mut s2, mut cross) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let (a, b) = box_muller(&mut rng);
            s1 += a * a;
            s2 += b * b;
            cross += a * b;
        }
        let n = n as f64;
        assert!((s1 / n - 1.0).abs() < 0.02 && (s2 / n - 1.0).abs() < 0.02);
        assert!((cross / n).abs() < 0.02);
    }
}
