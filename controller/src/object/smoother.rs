//! Velocity and acceleration of recorded throws for training: a fixed-interval
//! Rauch–Tung–Striebel smoother with a white-jerk motion model, its smoothing level and the
//! noise chosen by maximum likelihood, bridging the gaps where the ball left the measuring
//! region.
//!
//! # Method
//! Each axis of a throw is modelled as x⃛ = w(t), white jerk of spectral density q, observed
//! with white noise of variance σ² (a Wiener-process-acceleration model; its smoothed path is
//! a quintic smoothing spline). A Kalman filter runs forward over the throw's observations
//! (their actual, irregular times) from a diffuse start (a prior of 10³σ on the position about
//! the first observation, 10⁴σ/s and 10⁵σ/s² on velocity and acceleration; the first three
//! innovations, which only pin it down, are left out of the likelihood), and the RTS
//! recursion back gives the position, velocity and acceleration at every observation from
//! **all** observations of the throw, with their variances. The three axes share the times and the model, so they share
//! the gains; the recursion is run once with the axes as three columns.
//!
//! The only setting that matters is the ratio λ = q/σ² \[1/s⁵\]: small λ holds the
//! acceleration nearly constant over the throw (a parabola per throw), large λ follows every
//! wiggle (a narrow local fit). σ² concentrates out of the likelihood in closed form, so λ is
//! chosen by a 1-D search of the exact (prediction-error) log-likelihood of all training
//! throws on a grid of 0.1 decade ([`SmootherConfig::jerk_to_noise_per_s5`] fixes it
//! instead). On 6 physics throws this picks λ ≈ 0.6–2·10⁴ s⁻⁵ for a tennis ball and
//! 4–5·10⁶ s⁻⁵ for a beach ball, whose drag changes quickly, and σ within 0.2 mm of the
//! sensor's 3 mm.
//!
//! # Why not a local polynomial (Savitzky–Golay, [`super::derivative`])
//! A local fit sees ±0.1 s, so its acceleration noise (≈ 0.4 m/s² per axis at 3 mm, 100 Hz)
//! is as large as a tennis ball's whole drag, and it is correlated over 20 samples: six
//! throws hold only a few dozen independent acceleration measurements. Worse, it must stop
//! at every gap, so a lob that leaves the top of the measuring region becomes two short arcs
//! whose accelerations are nearly undetermined, yet they carry the throws' most extreme
//! velocities and steer the regression's slopes. Measured on 6 physics throws (seed 2010,
//! 20 held-out ones, 20 ms latency): 27 mm at 0.4 s with the local fit, 13 mm with this
//! smoother, 10 mm for the true drag law in the same filter.
//!
//! # Gaps, edges, what is used
//! The smoother bridges gaps up to [`SmootherConfig::max_gap_s`]: through a gap the ball
//! flies on under the same law and the two arcs pin its curvature between them. A longer
//! gap starts a new segment; segments with fewer than [`SmootherConfig::min_samples`]
//! observations are not used. The throws must be free flight (`catchds record throws` cuts
//! each at its first contact). Estimates within [`SmootherConfig::edge_s`] of a segment's
//! ends, where only one side constrains them, are returned but flagged (`interior: false`)
//! and left out of training.
//!
//! # Effective samples
//! Smoothed estimates at neighbouring observations are strongly correlated. The smoother is
//! linear in the observations; its leverage at observation i (the weight of z_i in its own
//! estimate) is P_xx(i)/σ², and the sum of the leverages is the number of parameters the
//! data effectively determine ([`Smoothing::effective_samples`]), which the BIC of the ball
//! model uses as its sample count.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::{BallError, Throws};

/// How training throws are smoothed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SmootherConfig {
    /// Ratio λ = q/σ² of the jerk spectral density to the noise variance \[1/s⁵\]; `None`
    /// chooses it by maximum likelihood (default: `None`).
    pub jerk_to_noise_per_s5: Option<f64>,
    /// Gaps between consecutive observations up to this are bridged; a longer one starts a
    /// new segment \[s\] (default: `1.0`).
    pub max_gap_s: f64,
    /// Fewest observations a segment must hold to be used (default: `10`).
    pub min_samples: usize,
    /// Estimates this close to a segment's ends are not interior \[s\] (default: `0.05`).
    pub edge_s: f64,
}

impl Default for SmootherConfig {
    fn default() -> Self {
        Self {
            jerk_to_noise_per_s5: None,
            max_gap_s: 1.0,
            min_samples: 10,
            edge_s: 0.05,
        }
    }
}

impl SmootherConfig {
    pub(crate) fn validate(&self) -> Result<(), BallError> {
        let bad = |name, value, reason| Err(BallError::InvalidParam { name, value, reason });
        if let Some(l) = self.jerk_to_noise_per_s5
            && !(l.is_finite() && l > 0.0)
        {
            return bad(
                "SmootherConfig.jerk_to_noise_per_s5",
                l,
                "must be a positive finite number (1/s⁵)",
            );
        }
        if !(self.max_gap_s.is_finite() && self.max_gap_s > 0.0) {
            return bad(
                "SmootherConfig.max_gap_s",
                self.max_gap_s,
                "must be a positive number of seconds",
            );
        }
        if !(self.edge_s.is_finite() && self.edge_s >= 0.0) {
            return bad(
                "SmootherConfig.edge_s",
                self.edge_s,
                "must be a finite number ≥ 0",
            );
        }
        if self.min_samples < 4 {
            return bad(
                "SmootherConfig.min_samples",
                self.min_samples as f64,
                "a segment needs at least 4 observations",
            );
        }
        Ok(())
    }
}

/// The smoothed state at one observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoothed {
    /// Observation time \[s\].
    pub t_s: f64,
    /// Smoothed position \[m\].
    pub position_m: Vector3<f64>,
    /// Velocity \[m/s\].
    pub velocity_m_s: Vector3<f64>,
    /// Acceleration \[m/s²\].
    pub acceleration_m_s2: Vector3<f64>,
    /// Standard deviation of each acceleration component \[m/s²\].
    pub acceleration_std_m_s2: f64,
    /// Whether it is at least [`SmootherConfig::edge_s`] from both ends of its segment.
    pub interior: bool,
    /// Its leverage, the weight of its own observation in its position (0–1).
    pub leverage: f64,
}

/// The smoothed throws.
#[derive(Debug, Clone, PartialEq)]
pub struct Smoothing {
    /// Per throw, in order, one entry per observation of its used segments.
    pub throws: Vec<Vec<Smoothed>>,
    /// λ = q/σ² used \[1/s⁵\].
    pub jerk_to_noise_per_s5: f64,
    /// Maximum-likelihood measurement noise per axis \[m\].
    pub noise_m: f64,
    /// Sum of the leverages of the interior estimates: how many independent samples per
    /// axis they are worth.
    pub effective_samples: f64,
}

impl Smoothing {
    /// The interior estimates of all throws.
    pub fn interior(&self) -> impl Iterator<Item = &Smoothed> {
        self.throws.iter().flatten().filter(|s| s.interior)
    }
}

/// Smooths `throws` (see the module docs).
pub fn smooth(throws: &Throws, cfg: &SmootherConfig) -> Result<Smoothing, BallError> {
    cfg.validate()?;
    let segments: Vec<Vec<(usize, usize)>> = throws.throws.iter().map(|th| segments(&th.t_s, cfg)).collect();
    let mut any = false;
    for (th, segs) in throws.throws.iter().zip(&segments) {
        if th.t_s.len() != th.position_m.len() {
            return Err(BallError::NotEnoughData {
                what: format!(
                    "throw {:?}: {} times for {} positions",
                    th.id,
                    th.t_s.len(),
                    th.position_m.len()
                ),
            });
        }
        if let Some(i) = (0..th.t_s.len())
            .find(|&i| !(th.t_s[i].is_finite() && th.position_m[i].iter().all(|v| v.is_finite())))
        {
            return Err(BallError::InvalidParam {
                name: "Throw.position_m",
                value: th.position_m[i].x,
                reason: "throws must hold finite times and positions",
            });
        }
        any |= !segs.is_empty();
    }
    if !any {
        return Err(BallError::NotEnoughData {
            what: format!(
                "no throw has {} observations without a gap of more than {} s",
                cfg.min_samples, cfg.max_gap_s
            ),
        });
    }
    let likelihood = |lambda: f64| {
        let mut acc = Likelihood::default();
        for (th, segs) in throws.throws.iter().zip(&segments) {
            for &(s, e) in segs {
                acc.add(&forward(&th.t_s[s..e], &th.position_m[s..e], lambda));
            }
        }
        acc
    };
    let lambda = match cfg.jerk_to_noise_per_s5 {
        Some(l) => l,
        None => {
            let mut best = (f64::NEG_INFINITY, 1.0);
            for i in 0..=110 {
                let l = 10f64.powf(i as f64 * 0.1 - 1.0);
                let ll = likelihood(l).concentrated();
                if ll > best.0 {
                    best = (ll, l);
                }
            }
            best.1
        }
    };
    let noise_var = likelihood(lambda).noise_var();
    let sd = noise_var.sqrt();
    let mut out = Vec::with_capacity(throws.len());
    let mut effective = 0.0;
    for (th, segs) in throws.throws.iter().zip(&segments) {
        let mut rows = Vec::new();
        for &(s, e) in segs {
            let (t, z) = (&th.t_s[s..e], &th.position_m[s..e]);
            let f = forward(t, z, lambda);
            let (t_a, t_b) = (t[0], t[t.len() - 1]);
            for (i, (x, p)) in backward(&f).into_iter().enumerate() {
                let interior = t[i] - t_a >= cfg.edge_s - 1e-9 && t_b - t[i] >= cfg.edge_s - 1e-9;
                let leverage = p[(0, 0)];
                if interior {
                    effective += leverage;
                }
                rows.push(Smoothed {
                    t_s: t[i],
                    position_m: x.row(0).transpose(),
                    velocity_m_s: x.row(1).transpose(),
                    acceleration_m_s2: x.row(2).transpose(),
                    acceleration_std_m_s2: p[(2, 2)].max(0.0).sqrt() * sd,
                    interior,
                    leverage,
                });
            }
        }
        out.push(rows);
    }
    Ok(Smoothing {
        throws: out,
        jerk_to_noise_per_s5: lambda,
        noise_m: sd,
        effective_samples: effective,
    })
}

/// Index ranges of the usable segments of one throw.
fn segments(t: &[f64], cfg: &SmootherConfig) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut s = 0;
    while s < t.len() {
        let mut e = s + 1;
        while e < t.len() && t[e] - t[e - 1] <= cfg.max_gap_s && t[e] > t[e - 1] {
            e += 1;
        }
        if e - s >= cfg.min_samples {
            out.push((s, e));
        }
        s = e;
    }
    out
}

/// Prior variances of the diffuse start, in units of σ² (position, velocity, acceleration):
/// 10⁶ σ² is 3 m at σ = 3 mm, far wider than anything the data leave.
const DIFFUSE: [f64; 3] = [1e6, 1e8, 1e10];
/// Innovations of each segment not counted in the likelihood (they only fix the diffuse
/// start: position, velocity, acceleration).
const DIFFUSE_STEPS: usize = 3;

/// One forward step's results; the state is 3×3: rows position, velocity, acceleration,
/// columns x, y, z. Covariances are in units of σ² (the noise variance is 1).
struct Step {
    predicted: Matrix3<f64>,
    predicted_cov: Matrix3<f64>,
    filtered: Matrix3<f64>,
    filtered_cov: Matrix3<f64>,
    transition: Matrix3<f64>,
}

struct Forward {
    steps: Vec<Step>,
    /// Σ |e|²/S over the counted innovations (3 axes each).
    weighted_sq: f64,
    /// Σ ln S, once per axis.
    log_s: f64,
    /// Counted scalar innovations.
    n: usize,
}

#[derive(Default)]
struct Likelihood {
    weighted_sq: f64,
    log_s: f64,
    n: usize,
}

impl Likelihood {
    fn add(&mut self, f: &Forward) {
        self.weighted_sq += f.weighted_sq;
        self.log_s += f.log_s;
        self.n += f.n;
    }
    fn noise_var(&self) -> f64 {
        self.weighted_sq / self.n.max(1) as f64
    }
    /// The log-likelihood with σ² at its maximum, up to a constant.
    fn concentrated(&self) -> f64 {
        if self.n == 0 {
            return f64::NEG_INFINITY;
        }
        let v = self.noise_var();
        if !(v > 0.0) {
            return f64::NEG_INFINITY;
        }
        -0.5 * (self.n as f64 * v.ln() + self.log_s)
    }
}

/// (M + Mᵀ)/2, written out element by element. With `(p + p.transpose()) * 0.5` on a
/// `Matrix3` here the release profile (rustc 1.95, thin LTO, opt-level 3) computed wrong
/// values where the debug profile was right (a miscompile, or undefined behaviour below our
/// safe code; not isolated): filtered covariance terms 5 × 10⁵ times too large, the smoother
/// then interpolated the observations and the ball model learned gravity pointing up.
/// `make test` now trains and checks the ball model with the release binary as well.
fn symmetrised(m: &Matrix3<f64>) -> Matrix3<f64> {
    let mut out = *m;
    for r in 0..3 {
        for c in r + 1..3 {
            let mean = 0.5 * (m[(r, c)] + m[(c, r)]);
            out[(r, c)] = mean;
            out[(c, r)] = mean;
        }
    }
    out
}

/// The Kalman filter of the white-jerk model with ratio `lambda` over one segment.
fn forward(t: &[f64], z: &[Vector3<f64>], lambda: f64) -> Forward {
    let mut x = Matrix3::zeros();
    x.set_row(0, &z[0].transpose());
    let mut p = Matrix3::from_diagonal(&Vector3::from(DIFFUSE));
    let mut out = Forward {
        steps: Vec::with_capacity(t.len()),
        weighted_sq: 0.0,
        log_s: 0.0,
        n: 0,
    };
    for i in 0..t.len() {
        let (f, xp, pp) = if i == 0 {
            (Matrix3::identity(), x, p)
        } else {
            let d = t[i] - t[i - 1];
            let f = Matrix3::new(1.0, d, 0.5 * d * d, 0.0, 1.0, d, 0.0, 0.0, 1.0);
            let (d2, d3) = (d * d, d * d * d);
            let q = Matrix3::new(
                d3 * d2 / 20.0,
                d2 * d2 / 8.0,
                d3 / 6.0,
                d2 * d2 / 8.0,
                d3 / 3.0,
                d2 / 2.0,
                d3 / 6.0,
                d2 / 2.0,
                d,
            ) * lambda;
            (f, f * x, f * p * f.transpose() + q)
        };
        let s = pp[(0, 0)] + 1.0;
        let gain = pp.column(0) / s;
        let e = z[i].transpose() - xp.row(0);
        x = xp + gain * e;
        p = symmetrised(&(pp - gain * pp.row(0)));
        if i >= DIFFUSE_STEPS {
            out.weighted_sq += e.norm_squared() / s;
            out.log_s += 3.0 * s.ln();
            out.n += 3;
        }
        out.steps.push(Step {
            predicted: xp,
            predicted_cov: pp,
            filtered: x,
            filtered_cov: p,
            transition: f,
        });
    }
    out
}

/// The RTS recursion: smoothed state and covariance (units of σ²) at every step.
fn backward(f: &Forward) -> Vec<(Matrix3<f64>, Matrix3<f64>)> {
    let n = f.steps.len();
    let mut out: Vec<(Matrix3<f64>, Matrix3<f64>)> =
        f.steps.iter().map(|s| (s.filtered, s.filtered_cov)).collect();
    for i in (0..n.saturating_sub(1)).rev() {
        let (cur, next) = (&f.steps[i], &f.steps[i + 1]);
        // C = P_f Fᵀ P_p⁻¹, from P_p Cᵀ = F P_f (P_p symmetric positive definite).
        let rhs = next.transition * cur.filtered_cov;
        let c = match next.predicted_cov.cholesky() {
            Some(ch) => ch.solve(&rhs).transpose(),
            None => continue,
        };
        let (xs, ps) = out[i + 1];
        let x = cur.filtered + c * (xs - next.predicted);
        let p = cur.filtered_cov + c * (ps - next.predicted_cov) * c.transpose();
        out[i] = (x, symmetrised(&p));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::object::synthetic::{SyntheticConfig, throws};
    use crate::object::{BallDynamics, Throw};

    #[test]
    fn exact_on_a_noise_free_quadratic_with_gaps() {
        let a = Vector3::new(1.0, -2.0, -9.81);
        let v0 = Vector3::new(3.0, 0.5, 2.0);
        let mut t: Vec<f64> = (0..40).map(|i| i as f64 * 0.01).collect();
        t.extend((0..40).map(|i| 0.7 + i as f64 * 0.01)); // a 0.31 s gap: bridged
        let th = s_throw(&t, &v0, &a);
        let cfg = SmootherConfig {
            jerk_to_noise_per_s5: Some(1e4),
            ..Default::default()
        };
        let s = smooth(
            &Throws {
                throws: vec![th.clone()],
            },
            &cfg,
        )
        .unwrap();
        assert_eq!(s.throws[0].len(), 80);
        for r in &s.throws[0] {
            assert!((r.velocity_m_s - (v0 + a * r.t_s)).norm() < 1e-5, "{r:?}");
            assert!((r.acceleration_m_s2 - a).norm() < 1e-4, "{r:?}");
        }
        // Interior: 0.05 s from both ends of the one segment.
        let interior: Vec<_> = s.interior().map(|r| r.t_s).collect();
        assert!((interior[0] - 0.05).abs() < 1e-9);
        assert!((interior[interior.len() - 1] - 1.04).abs() < 1e-9);
        // A gap longer than max_gap_s splits; a short piece is dropped.
        let cfg = SmootherConfig {
            max_gap_s: 0.2,
            min_samples: 41,
            ..cfg
        };
        assert!(matches!(
            smooth(&Throws { throws: vec![th] }, &cfg),
            Err(BallError::NotEnoughData { .. })
        ));
    }

    fn s_throw(t: &[f64], v0: &Vector3<f64>, a: &Vector3<f64>) -> Throw {
        Throw {
            id: "q".into(),
            position_m: t.iter().map(|&s| v0 * s + a * (0.5 * s * s)).collect(),
            t_s: t.to_vec(),
        }
    }

    #[test]
    fn recovers_noise_and_drag_of_noisy_throws() {
        // Bounds on the 3-D rms errors; the local quadratic fit of `derivative` has ≈ 1.9 cm/s
        // and 0.7 m/s² for both. Measured: 0.9 cm/s, 0.10 m/s² (tennis); 2.3 cm/s, 0.58 m/s²
        // (beach ball, whose drag changes quickly: a larger λ is chosen).
        for (cfg, max_v, max_a) in [
            (SyntheticConfig::tennis(), 0.015, 0.2),
            (SyntheticConfig::beach_ball(), 0.03, 0.8),
        ] {
            let (truth, obs) = throws(&cfg, 6, 21);
            let s = smooth(&obs, &SmootherConfig::default()).unwrap();
            assert!((s.noise_m - 0.003).abs() < 0.0003, "σ = {}", s.noise_m);
            let law = cfg.law();
            let (mut sa, mut sv, mut n) = (0.0, 0.0, 0);
            for (k, rows) in s.throws.iter().enumerate() {
                for r in rows.iter().filter(|r| r.interior) {
                    let i = truth.throws[k].t_s.iter().position(|&t| t == r.t_s).unwrap();
                    let p = &truth.throws[k].position_m;
                    // The true velocity by central differences of the noise-free positions.
                    let v = (p[i + 1] - p[i - 1]) / 0.02;
                    sv += (r.velocity_m_s - v).norm_squared();
                    sa += (r.acceleration_m_s2 - law.acceleration(&v)).norm_squared();
                    n += 1;
                }
            }
            let (rv, ra) = ((sv / n as f64).sqrt(), (sa / n as f64).sqrt());
            assert!(rv < max_v, "k = {}: velocity rms {rv}", cfg.drag_per_m);
            assert!(ra < max_a, "k = {}: acceleration rms {ra}", cfg.drag_per_m);
            assert!(s.effective_samples > 10.0 && s.effective_samples < n as f64 / 4.0);
        }
    }

    #[test]
    fn bad_settings_are_refused() {
        let (_, obs) = throws(&SyntheticConfig::tennis(), 1, 1);
        for cfg in [
            SmootherConfig {
                jerk_to_noise_per_s5: Some(0.0),
                ..Default::default()
            },
            SmootherConfig {
                max_gap_s: f64::NAN,
                ..Default::default()
            },
            SmootherConfig {
                min_samples: 2,
                ..Default::default()
            },
        ] {
            assert!(matches!(smooth(&obs, &cfg), Err(BallError::InvalidParam { .. })));
        }
    }
}
