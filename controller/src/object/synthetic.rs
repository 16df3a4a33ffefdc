//! Synthetic throws for tests and benchmarks: the drag law ẍ = g − k |ẋ| ẋ integrated by RK4
//! at 1 ms, sampled at [`SyntheticConfig::rate_hz`] with Gaussian position noise and,
//! optionally, a dropout. The default object is a tennis ball (k ≈ 0.0195 1/m:
//! ½ · 1.2 · 0.55 · π · 0.033² / 0.058); [`SyntheticConfig::beach_ball`] is a light,
//! high-drag one. Deterministic in the seed.

use nalgebra::Vector3;

use super::{BallDynamics, DragLaw, GRAVITY_M_S2, PathPoint, Throw, Throws};
use catchds_robot::rng::Rng;

/// How synthetic throws are drawn. Positions in the root frame (x backward, y right, z up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticConfig {
    /// Drag constant k \[1/m\] (default: tennis ball, `0.01945`).
    pub drag_per_m: f64,
    /// Gravity \[m/s²\] (default: `(0, 0, −9.81)`).
    pub gravity_m_s2: Vector3<f64>,
    /// Observation rate \[Hz\] (default: `100`).
    pub rate_hz: f64,
    /// Standard deviation of the position noise per axis \[m\] (default: `0.003`).
    pub noise_m: f64,
    /// Length of each throw from release \[s\] (default: `0.9`).
    pub duration_s: f64,
    /// Release point, drawn uniformly in this box \[m\] (default: 2.2–2.8 m in front,
    /// −0.2…0.4 m to the side, 0.1–0.5 m up).
    pub release_box_m: [Vector3<f64>; 2],
    /// Aim point, drawn uniformly in this box \[m\] (default: around the right hand).
    pub aim_box_m: [Vector3<f64>; 2],
    /// Flight time to the aim point, uniform in this range \[s\] (default: 0.55–0.75 s).
    pub flight_s: [f64; 2],
    /// Probability that a throw has one dropout (default: `0.3`).
    pub dropout_probability: f64,
    /// Length of a dropout, uniform in this range \[s\] (default: 0.03–0.1 s).
    pub dropout_s: [f64; 2],
}

impl SyntheticConfig {
    /// A tennis ball: k = ½ · 1.2 · 0.55 · π · 0.033² / 0.058 ≈ 0.01945 1/m.
    pub fn tennis() -> Self {
        Self {
            drag_per_m: 0.5 * 1.2 * 0.55 * std::f64::consts::PI * 0.033f64.powi(2) / 0.058,
            gravity_m_s2: GRAVITY_M_S2,
            rate_hz: 100.0,
            noise_m: 0.003,
            duration_s: 0.9,
            release_box_m: [Vector3::new(-2.8, -0.2, 0.1), Vector3::new(-2.2, 0.4, 0.5)],
            aim_box_m: [Vector3::new(-0.4, 0.05, -0.1), Vector3::new(-0.1, 0.35, 0.2)],
            flight_s: [0.55, 0.75],
            dropout_probability: 0.3,
            dropout_s: [0.03, 0.1],
        }
    }

    /// A beach-ball-like object: k = 0.35 1/m, 18× the tennis ball's.
    pub fn beach_ball() -> Self {
        Self {
            drag_per_m: 0.35,
            ..Self::tennis()
        }
    }

    /// The flight law.
    pub fn law(&self) -> DragLaw {
        DragLaw {
            gravity_m_s2: self.gravity_m_s2,
            drag_per_m: self.drag_per_m,
        }
    }
}

impl Default for SyntheticConfig {
    fn default() -> Self {
        Self::tennis()
    }
}

/// A noiseless throw with its true velocities.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueThrow {
    /// Sample times \[s\].
    pub t_s: Vec<f64>,
    /// True positions \[m\].
    pub position_m: Vec<Vector3<f64>>,
    /// True velocities \[m/s\].
    pub velocity_m_s: Vec<Vector3<f64>>,
}

impl TrueThrow {
    /// As a [`Throw`] (positions only).
    pub fn to_throw(&self, id: &str) -> Throw {
        Throw {
            id: id.to_string(),
            t_s: self.t_s.clone(),
            position_m: self.position_m.clone(),
        }
    }
}

fn uniform_in(rng: &mut Rng, b: &[Vector3<f64>; 2]) -> Vector3<f64> {
    Vector3::from_fn(|i, _| rng.range(b[0][i], b[1][i]))
}

/// Draws one throw: the truth at every sample time, and what was observed (noise, maybe a
/// dropout).
pub fn throw_pair(cfg: &SyntheticConfig, id: &str, rng: &mut Rng) -> (TrueThrow, Throw) {
    let law = cfg.law();
    let from = uniform_in(rng, &cfg.release_box_m);
    let aim = uniform_in(rng, &cfg.aim_box_m);
    let flight = rng.range(cfg.flight_s[0], cfg.flight_s[1]);
    // Aim through the drag: shoot, correct by the miss / flight time, repeat.
    let mut v0 = (aim - from) / flight - cfg.gravity_m_s2 * (0.5 * flight);
    for _ in 0..12 {
        let s = PathPoint {
            t_s: 0.0,
            position_m: from,
            velocity_m_s: v0,
        };
        let end = fine(&law, &s, flight);
        v0 += (aim - end.position_m) / flight;
    }
    let n = (cfg.duration_s * cfg.rate_hz).floor() as usize + 1;
    let mut truth = TrueThrow {
        t_s: Vec::with_capacity(n),
        position_m: Vec::with_capacity(n),
        velocity_m_s: Vec::with_capacity(n),
    };
    let mut s = PathPoint {
        t_s: 0.0,
        position_m: from,
        velocity_m_s: v0,
    };
    for i in 0..n {
        let t = i as f64 / cfg.rate_hz;
        if i > 0 {
            s = fine(&law, &s, t);
        }
        truth.t_s.push(t);
        truth.position_m.push(s.position_m);
        truth.velocity_m_s.push(s.velocity_m_s);
    }
    let dropout = if rng.uniform() < cfg.dropout_probability {
        let len = rng.range(cfg.dropout_s[0], cfg.dropout_s[1]);
        let start = rng.range(0.2, (cfg.duration_s - len - 0.1).max(0.2));
        Some((start, start + len))
    } else {
        None
    };
    let mut obs = Throw {
        id: id.to_string(),
        t_s: Vec::with_capacity(n),
        position_m: Vec::with_capacity(n),
    };
    for (&t, p) in truth.t_s.iter().zip(&truth.position_m) {
        let noise = Vector3::from_fn(|_, _| cfg.noise_m * rng.normal());
        if dropout.is_some_and(|(a, b)| t >= a && t < b) {
            continue;
        }
        obs.t_s.push(t);
        obs.position_m.push(p + noise);
    }
    (truth, obs)
}

/// Integrates at 1 ms steps (and one shorter last step) to `t_s`.
fn fine(law: &DragLaw, s: &PathPoint, t_s: f64) -> PathPoint {
    let mut p = *s;
    while t_s - p.t_s > 1e-12 {
        let next = (p.t_s + 1e-3).min(t_s);
        p = law.propagate(&p, next);
    }
    p
}

/// `n` throws from `seed`: (truth, observed), labelled `0..n`.
pub fn throws(cfg: &SyntheticConfig, n: usize, seed: u64) -> (Throws, Throws) {
    let rng = Rng::new(seed);
    let mut truth = Throws::default();
    let mut obs = Throws::default();
    for i in 0..n {
        let id = i.to_string();
        let (t, o) = throw_pair(cfg, &id, &mut rng.fork(i as u64));
        truth.throws.push(t.to_throw(&id));
        obs.throws.push(o);
    }
    (truth, obs)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn throws_reach_their_aim_and_repeat_for_a_seed() {
        for cfg in [SyntheticConfig::tennis(), SyntheticConfig::beach_ball()] {
            let (a, oa) = throws(&cfg, 4, 9);
            let (b, ob) = throws(&cfg, 4, 9);
            assert_eq!((&a, &oa), (&b, &ob));
            for (t, o) in a.throws.iter().zip(&oa.throws) {
                assert_eq!(t.len(), 91);
                // The ball flies towards the robot (x increasing) and passes near the hand.
                assert!(t.position_m[60].x > t.position_m[0].x + 1.5);
                let closest = t
                    .position_m
                    .iter()
                    .map(|p| (p - Vector3::new(-0.25, 0.2, 0.05)).norm())
                    .fold(f64::INFINITY, f64::min);
                assert!(closest < 0.35, "{closest}");
                // Noise of about 3 mm.
                let mut s2 = 0.0;
                for (k, &ti) in o.t_s.iter().enumerate() {
                    let j = t.t_s.iter().position(|&x| x == ti).unwrap();
                    s2 += (o.position_m[k] - t.position_m[j]).norm_squared();
                }
                let rms = (s2 / (3 * o.len()) as f64).sqrt();
                assert!((rms - 0.003).abs() < 0.001, "{rms}");
            }
        }
    }
}
