//! Velocity and acceleration from noisy positions: a local quadratic least-squares fit
//! (Savitzky & Golay 1964) on irregular times, never across a gap.
//!
//! The ball model no longer trains on these estimates but on [`super::smoother`]'s, which use
//! every observation of a throw and bridge its gaps: on 6 physics throws this local fit's
//! acceleration noise (below) left the learned tennis-ball model 2–3× worse at 0.4 s. It
//! stays as the local, model-free estimate (tests, diagnostics).
//!
//! # Method
//! A throw is first cut into **segments** wherever two consecutive observations are more
//! than [`DerivativeConfig::max_gap_s`] apart (the ball left the measuring region); nothing
//! is differentiated across a cut. For sample i of a segment, the samples j of the same
//! segment with |t_j − t_i| ≤ h ([`DerivativeConfig::half_window_s`]) are fitted, per axis,
//! by x(t_i + τ) ≈ c₀ + c₁ τ + c₂ τ² in the least-squares sense (τ scaled by h for
//! conditioning; the 3×3 normal equations are solved by Cholesky). Then the smoothed
//! position is c₀, the velocity c₁ and the acceleration 2 c₂. Irregular spacing and
//! dropped samples inside a segment need nothing special: the fit uses the actual times.
//!
//! Within h of a segment's end the window is shifted inwards so that it still spans 2h, and
//! the estimate is flagged **not centred**: it is then biased by the trajectory's third
//! derivative (a centred fit cancels it in c₂ and reduces it in c₁), so only centred samples
//! are fit to learn from. A segment shorter than [`DerivativeConfig::min_samples`] gives no
//! estimates.
//!
//! # Noise
//! With σ the position noise, n = 2m + 1 samples at spacing Δ and the centred window, the
//! standard deviations are σ_v = σ / (Δ √(Σ k²)) and σ_a = 2σ / (Δ² √(Σ (k² − k̄²)²)),
//! k = −m..m. For the default h = 0.1 s at 100 Hz (21 samples) and σ = 3 mm that is
//! σ_v ≈ 1.1 cm/s and σ_a ≈ 0.4 m/s² per axis: velocities are good inputs, and
//! accelerations are noisy outputs, correlated over the whole window, so that 6 throws hold
//! only a few dozen independent ones: too few to average out next to a tennis ball's drag
//! of 0.2–0.6 m/s² (why training uses [`super::smoother`]). The
//! bias of the wider window stays small: for a centred window the third derivative does not
//! enter c₂ and shifts c₁ by j h²·(3/7)/6 ≈ 2 cm/s for a beach ball's jerk j ≈ 30 m/s³.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::BallError;

/// How derivatives are estimated.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DerivativeConfig {
    /// Half width h of the fitting window \[s\] (default: `0.1`, 21 samples at 100 Hz).
    pub half_window_s: f64,
    /// Consecutive observations further apart than this start a new segment \[s\]
    /// (default: `0.05`).
    pub max_gap_s: f64,
    /// Fewest samples a window (and a segment) must hold (default: `7`).
    pub min_samples: usize,
}

impl Default for DerivativeConfig {
    fn default() -> Self {
        Self {
            half_window_s: 0.1,
            max_gap_s: 0.05,
            min_samples: 7,
        }
    }
}

impl DerivativeConfig {
    pub(crate) fn validate(&self) -> Result<(), BallError> {
        let bad = |name, value, reason| Err(BallError::InvalidParam { name, value, reason });
        if !(self.half_window_s.is_finite() && self.half_window_s > 0.0) {
            return bad(
                "DerivativeConfig.half_window_s",
                self.half_window_s,
                "must be a positive number of seconds",
            );
        }
        if !(self.max_gap_s.is_finite() && self.max_gap_s > 0.0) {
            return bad(
                "DerivativeConfig.max_gap_s",
                self.max_gap_s,
                "must be a positive number of seconds",
            );
        }
        if self.min_samples < 3 {
            return bad(
                "DerivativeConfig.min_samples",
                self.min_samples as f64,
                "a quadratic needs at least 3 samples",
            );
        }
        Ok(())
    }
}

/// The local fit at one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Derivative {
    /// Sample time \[s\].
    pub t_s: f64,
    /// Smoothed position c₀ \[m\].
    pub position_m: Vector3<f64>,
    /// Velocity c₁ \[m/s\].
    pub velocity_m_s: Vector3<f64>,
    /// Acceleration 2 c₂ \[m/s²\].
    pub acceleration_m_s2: Vector3<f64>,
    /// Whether the window extends h on both sides (see the module docs).
    pub centred: bool,
    /// Samples in the window.
    pub samples: usize,
}

/// Derivatives at every sample of (`t_s`, `position_m`); `None` where no estimate can be
/// made (a segment too short, or a singular window). `t_s` must be strictly increasing.
pub fn estimate(
    t_s: &[f64],
    position_m: &[Vector3<f64>],
    cfg: &DerivativeConfig,
) -> Result<Vec<Option<Derivative>>, BallError> {
    cfg.validate()?;
    if t_s.len() != position_m.len() {
        return Err(BallError::NotEnoughData {
            what: format!("{} times for {} positions", t_s.len(), position_m.len()),
        });
    }
    let n = t_s.len();
    let mut out = vec![None; n];
    let h = cfg.half_window_s;
    // Samples within this of h count as covering it (time stamps carry rounding).
    let eps = 1e-6 + 1e-3 * h;
    let mut s = 0;
    while s < n {
        let mut e = s + 1;
        while e < n && t_s[e] - t_s[e - 1] <= cfg.max_gap_s {
            e += 1;
        }
        if e - s >= cfg.min_samples {
            let (ts, te) = (t_s[s], t_s[e - 1]);
            let (mut lo, mut hi) = (s, s);
            for i in s..e {
                let ti = t_s[i];
                // Window [a, b] of width 2h around ti, shifted inside the segment.
                let (mut a, mut b) = (ti - h, ti + h);
                if a < ts {
                    (a, b) = (ts, ts + 2.0 * h);
                } else if b > te {
                    (a, b) = (te - 2.0 * h, te);
                }
                let centred = ti - ts >= h - eps && te - ti >= h - eps;
                while lo < e && t_s[lo] < a - eps {
                    lo += 1;
                }
                while hi < e && t_s[hi] <= b + eps {
                    hi += 1;
                }
                let lo_i = lo.min(i);
                let hi_i = hi.max(i + 1);
                if hi_i - lo_i >= cfg.min_samples {
                    out[i] =
                        fit(&t_s[lo_i..hi_i], &position_m[lo_i..hi_i], ti, h).map(|(p, v, acc)| Derivative {
                            t_s: ti,
                            position_m: p,
                            velocity_m_s: v,
                            acceleration_m_s2: acc,
                            centred,
                            samples: hi_i - lo_i,
                        });
                }
            }
        }
        s = e;
    }
    Ok(out)
}

/// Least-squares quadratic through (`t`, `p`) about `t0`; τ is scaled by `h`.
fn fit(t: &[f64], p: &[Vector3<f64>], t0: f64, h: f64) -> Option<(Vector3<f64>, Vector3<f64>, Vector3<f64>)> {
    let mut m = Matrix3::<f64>::zeros();
    let mut rhs = Matrix3::<f64>::zeros(); // column = axis, row = power
    for (tj, pj) in t.iter().zip(p) {
        let u = (tj - t0) / h;
        let pw = [1.0, u, u * u];
        for a in 0..3 {
            for b in 0..3 {
                m[(a, b)] += pw[a] * pw[b];
            }
            for ax in 0..3 {
                rhs[(a, ax)] += pw[a] * pj[ax];
            }
        }
    }
    let c = m.cholesky()?.solve(&rhs);
    if c.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let pos = Vector3::new(c[(0, 0)], c[(0, 1)], c[(0, 2)]);
    let vel = Vector3::new(c[(1, 0)], c[(1, 1)], c[(1, 2)]) / h;
    let acc = Vector3::new(c[(2, 0)], c[(2, 1)], c[(2, 2)]) * (2.0 / (h * h));
    Some((pos, vel, acc))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::object::synthetic::{SyntheticConfig, throw_pair};
    use catchds_robot::rng::Rng;

    #[test]
    fn exact_on_quadratics_with_irregular_times_and_gaps() {
        let mut t = Vec::new();
        let mut tt = 0.0;
        let mut rng = Rng::new(4);
        while tt < 0.6 {
            t.push(tt);
            tt += rng.range(0.005, 0.015);
            if (0.3..0.32).contains(&tt) {
                tt += 0.1; // a gap
            }
        }
        let a = Vector3::new(1.0, -2.0, -9.81);
        let v0 = Vector3::new(3.0, 0.5, 2.0);
        let p: Vec<_> = t.iter().map(|&s| v0 * s + a * (0.5 * s * s)).collect();
        let cfg = DerivativeConfig {
            half_window_s: 0.04,
            ..Default::default()
        };
        let d = estimate(&t, &p, &cfg).unwrap();
        let mut centred = 0;
        for (i, di) in d.iter().enumerate() {
            let di = di.expect("every sample of a long segment has an estimate");
            assert!((di.velocity_m_s - (v0 + a * t[i])).norm() < 1e-9);
            assert!((di.acceleration_m_s2 - a).norm() < 1e-7);
            assert!((di.position_m - p[i]).norm() < 1e-12);
            centred += usize::from(di.centred);
            // No window reaches across the gap.
            let gap_at = t.windows(2).position(|w| w[1] - w[0] > 0.05).unwrap();
            if i <= gap_at && di.centred {
                assert!(t[i] + 0.04 <= t[gap_at] + 1e-9);
            }
        }
        assert!(centred > d.len() / 2 && centred < d.len());
    }

    #[test]
    fn recovers_the_velocity_of_a_noisy_drag_throw() {
        let cfg = SyntheticConfig::tennis();
        let mut rng = Rng::new(11);
        let (truth, obs) = throw_pair(&cfg, "0", &mut rng);
        let d = estimate(&obs.t_s, &obs.position_m, &DerivativeConfig::default()).unwrap();
        let (mut sv, mut sa, mut n, mut worst) = (0.0, 0.0, 0, 0.0f64);
        for (i, di) in d.iter().enumerate() {
            let Some(di) = di.filter(|d| d.centred) else {
                continue;
            };
            let k = truth.t_s.iter().position(|&t| t == obs.t_s[i]).unwrap();
            let (tv, ta) = truth_derivatives(&cfg, &truth.velocity_m_s[k]);
            let ev = (di.velocity_m_s - tv).norm();
            sv += ev * ev;
            sa += (di.acceleration_m_s2 - ta).norm_squared();
            worst = worst.max(ev);
            n += 1;
        }
        let rms_v = (sv / n as f64).sqrt();
        let rms_a = (sa / n as f64).sqrt();
        // Theory (module docs): 1.1 cm/s and 0.4 m/s² per axis, 1.9 cm/s and 0.7 m/s² as
        // 3-D norms.
        assert!(n > 40, "{n}");
        assert!(rms_v < 0.03 && rms_v > 0.01, "velocity rms {rms_v}");
        assert!(worst < 0.06, "worst velocity error {worst}");
        assert!(rms_a < 1.0 && rms_a > 0.4, "acceleration rms {rms_a}");
    }

    fn truth_derivatives(cfg: &SyntheticConfig, v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
        (*v, cfg.gravity_m_s2 - v * (cfg.drag_per_m * v.norm()))
    }

    #[test]
    fn short_segments_and_bad_settings() {
        let t = [0.0, 0.01, 0.02, 0.2, 0.21];
        let p = [Vector3::zeros(); 5];
        let d = estimate(&t, &p, &DerivativeConfig::default()).unwrap();
        assert!(d.iter().all(Option::is_none));
        let bad = DerivativeConfig {
            half_window_s: 0.0,
            ..Default::default()
        };
        assert!(matches!(
            estimate(&t, &p, &bad),
            Err(BallError::InvalidParam {
                name: "DerivativeConfig.half_window_s",
                ..
            })
        ));
        assert!(estimate(&t, &p[..4], &DerivativeConfig::default()).is_err());
    }
}
