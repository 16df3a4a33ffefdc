//! The ball state estimate from noisy, delayed, intermittent observations.
//!
//! # Choice: a fixed-lag, dynamics-aware least-squares fit
//! [`BallFilter`] keeps the observations of the last [`FilterConfig::window_s`] (at most
//! [`MAX_WINDOW`]) and, when asked, fits the position p and velocity v at the newest
//! observation time t_r to all of them, under the dynamics the prediction will use:
//!
//! x(t_j) ≈ p + v τ_j + d_j(v),  τ_j = t_j − t_r,
//!
//! where d_j is the displacement the dynamics add to straight-line motion between t_j and
//! t_r (½ g τ_j² for the ballistic baseline; for the learned model, the model integrated
//! backwards from (p, v) by RK4). The dynamics depend on the velocity only, so d_j depends
//! on v alone. With a constant acceleration (the parabola) the problem is linear in (p, v)
//! and solved exactly in one step: the gravity-fixed parabola of the literature is the
//! special case `dynamics = Parabola`. Otherwise it starts from that solution with the
//! acceleration f(v₀) of a straight-line fit's velocity v₀, and takes Gauss–Newton steps
//! ([`FilterConfig::iterations`]) on the residuals of the integrated model, with the
//! sensitivity ∂x(t_j)/∂v approximated to second order in τ as τ_j I + ½ τ_j² ∂f/∂v
//! (∂f/∂v by finite differences at the current v). Each step shrinks the velocity error
//! about 12× even for a beach ball (a plain fixed-point iteration on d_j: only ~3×), so the
//! default three steps end within 10⁻⁴ m/s of the exact least-squares fit.
//!
//! Why not a free quadratic in time: fitting the acceleration as well costs a lot of
//! velocity precision at the end of a short window (the end-point slope of a quadratic fit
//! has about 4× the standard deviation of a line's slope); the dynamics already know the
//! acceleration. Why not a Kalman filter: the fixed-lag fit has no tuning of process noise,
//! no initialisation transient and no state that a bad observation can corrupt; it is
//! recomputed from the window each time (measured for 21 observations: 16 µs with a K = 1
//! learned model, 26 µs with K = 3, 0.1 µs for the parabola), and it degrades gracefully:
//! the estimate exists from [`FilterConfig::min_observations`] observations on, with
//! [`BallEstimate::velocity_std_m_s`] saying how good it is. With 3 mm noise at 100 Hz and the 0.2 s window the velocity
//! standard deviation is ≈ 1.1 cm/s per axis.
//!
//! # Latency, dropouts, bad input
//! Observations carry their measurement time; [`BallFilter::estimate`] integrates the fitted
//! state from the newest observation to the time asked for (the current time), which
//! compensates the latency and bridges dropouts up to [`FilterConfig::max_extrapolation_s`].
//! [`BallFilter::push`] refuses, with a typed [`ObservationError`] and without touching the
//! window, a non-finite observation, one not newer than the last accepted one
//! (out of order or duplicate), one older than [`FilterConfig::max_age_s`] at arrival
//! (stale) and one from the future. Observations older than the window are dropped on push,
//! so after a dropout longer than the window the fit starts afresh (a new throw).
//!
//! Allocation-free: the window is a fixed array.

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use super::{BallDynamics, BallError, BallEstimate, Observation, Parabola, PathPoint};

/// Largest number of observations in the window.
pub const MAX_WINDOW: usize = 64;

/// Filter settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// Observations older than this before the newest one are dropped \[s\] (default:
    /// `0.2`).
    pub window_s: f64,
    /// Fewest observations for an estimate (default: `5`).
    pub min_observations: usize,
    /// Shortest time spanned by them \[s\] (default: `0.03`).
    pub min_span_s: f64,
    /// An observation arriving more than this after its measurement is stale \[s\]
    /// (default: `0.15`).
    pub max_age_s: f64,
    /// An observation stamped more than this after the current time is refused \[s\]
    /// (default: `0.002`).
    pub future_tolerance_s: f64,
    /// No estimate more than this after the newest observation \[s\] (default: `0.3`).
    pub max_extrapolation_s: f64,
    /// Gauss–Newton steps of the dynamics-aware fit (default: `3`).
    pub iterations: usize,
    /// Measurement noise per axis assumed for [`BallEstimate::velocity_std_m_s`] \[m\]
    /// (default: `0.003`).
    pub noise_m: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            window_s: 0.2,
            min_observations: 5,
            min_span_s: 0.03,
            max_age_s: 0.15,
            future_tolerance_s: 0.002,
            max_extrapolation_s: 0.3,
            iterations: 3,
            noise_m: 0.003,
        }
    }
}

impl FilterConfig {
    fn validate(&self) -> Result<(), BallError> {
        let bad = |name, value, reason| Err(BallError::InvalidParam { name, value, reason });
        for (name, v) in [
            ("FilterConfig.window_s", self.window_s),
            ("FilterConfig.max_age_s", self.max_age_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, v, "must be a positive number of seconds");
            }
        }
        for (name, v) in [
            ("FilterConfig.min_span_s", self.min_span_s),
            ("FilterConfig.future_tolerance_s", self.future_tolerance_s),
            ("FilterConfig.max_extrapolation_s", self.max_extrapolation_s),
            ("FilterConfig.noise_m", self.noise_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, v, "must be a finite number ≥ 0");
            }
        }
        if !(2..=MAX_WINDOW).contains(&self.min_observations) {
            return bad(
                "FilterConfig.min_observations",
                self.min_observations as f64,
                "must be within 2..=64 (MAX_WINDOW)",
            );
        }
        Ok(())
    }
}

/// Why an observation was refused (the filter is unchanged).
#[derive(Debug, thiserror::Error, Clone, Copy, PartialEq)]
pub enum ObservationError {
    /// NaN or infinite.
    #[error("observation {field} is {value}: positions and stamps must be finite")]
    NonFinite {
        /// `t_s`, `position_m.x|y|z` or `now_s`.
        field: &'static str,
        /// Value found.
        value: f64,
    },
    /// Not newer than the last accepted observation.
    #[error(
        "observation stamped {t_s} s is not newer than the last one ({last_s} s): out of order or duplicate"
    )]
    OutOfOrder {
        /// Its stamp \[s\].
        t_s: f64,
        /// The last accepted stamp \[s\].
        last_s: f64,
    },
    /// Measured too long ago.
    #[error("observation stamped {t_s} s arrived at {now_s} s, more than {max_age_s} s late: stale")]
    Stale {
        /// Its stamp \[s\].
        t_s: f64,
        /// The current time \[s\].
        now_s: f64,
        /// [`FilterConfig::max_age_s`].
        max_age_s: f64,
    },
    /// Stamped after the current time.
    #[error("observation stamped {t_s} s is in the future (now {now_s} s): check the clocks")]
    Future {
        /// Its stamp \[s\].
        t_s: f64,
        /// The current time \[s\].
        now_s: f64,
    },
}

/// The fixed-lag filter (see the module docs).
#[derive(Debug, Clone)]
pub struct BallFilter {
    cfg: FilterConfig,
    buf: [Observation; MAX_WINDOW],
    start: usize,
    len: usize,
    last_s: Option<f64>,
}

impl BallFilter {
    /// An empty filter.
    pub fn new(cfg: FilterConfig) -> Result<Self, BallError> {
        cfg.validate()?;
        Ok(Self {
            cfg,
            buf: [Observation {
                t_s: 0.0,
                position_m: Vector3::zeros(),
            }; MAX_WINDOW],
            start: 0,
            len: 0,
            last_s: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &FilterConfig {
        &self.cfg
    }

    /// The observations in the window, oldest first.
    pub fn window(&self) -> &[Observation] {
        &self.buf[self.start..self.start + self.len]
    }

    /// Observations in the window.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the window is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Stamp of the last accepted observation \[s\].
    pub fn last_observation_s(&self) -> Option<f64> {
        self.last_s
    }

    /// Forgets everything (a new throw).
    pub fn clear(&mut self) {
        self.start = 0;
        self.len = 0;
        self.last_s = None;
    }

    /// Adds an observation received at `now_s`, or refuses it (see the module docs).
    pub fn push(&mut self, obs: Observation, now_s: f64) -> Result<(), ObservationError> {
        let fields = [
            ("now_s", now_s),
            ("t_s", obs.t_s),
            ("position_m.x", obs.position_m.x),
            ("position_m.y", obs.position_m.y),
            ("position_m.z", obs.position_m.z),
        ];
        if let Some(&(field, value)) = fields.iter().find(|(_, v)| !v.is_finite()) {
            return Err(ObservationError::NonFinite { field, value });
        }
        if obs.t_s > now_s + self.cfg.future_tolerance_s {
            return Err(ObservationError::Future { t_s: obs.t_s, now_s });
        }
        if let Some(last_s) = self.last_s
            && obs.t_s <= last_s
        {
            return Err(ObservationError::OutOfOrder { t_s: obs.t_s, last_s });
        }
        if now_s - obs.t_s > self.cfg.max_age_s {
            return Err(ObservationError::Stale {
                t_s: obs.t_s,
                now_s,
                max_age_s: self.cfg.max_age_s,
            });
        }
        let oldest = obs.t_s - self.cfg.window_s;
        while self.len > 0 && (self.buf[self.start].t_s < oldest || self.len == MAX_WINDOW) {
            self.start += 1;
            self.len -= 1;
        }
        if self.start + self.len == MAX_WINDOW {
            self.buf.copy_within(self.start..MAX_WINDOW, 0);
            self.start = 0;
        }
        self.buf[self.start + self.len] = obs;
        self.len += 1;
        self.last_s = Some(obs.t_s);
        Ok(())
    }

    /// The state at `now_s` under `dynamics`: fitted to the window and integrated from the
    /// newest observation to `now_s`. `None` with too few observations, too short a span,
    /// or more than [`FilterConfig::max_extrapolation_s`] since the newest one.
    pub fn estimate<D: BallDynamics + ?Sized>(&self, now_s: f64, dynamics: &D) -> Option<BallEstimate> {
        let w = self.window();
        let (first, last) = (w.first()?, w.last()?);
        if w.len() < self.cfg.min_observations
            || last.t_s - first.t_s < self.cfg.min_span_s
            || !now_s.is_finite()
            || (now_s - last.t_s).abs() > self.cfg.max_extrapolation_s
        {
            return None;
        }
        let fit = fit_state(w, dynamics, self.cfg.iterations)?;
        Some(BallEstimate {
            state: dynamics.propagate(&fit.state, now_s),
            observations: w.len(),
            last_observation_s: last.t_s,
            residual_rms_m: fit.residual_rms_m,
            velocity_std_m_s: self.cfg.noise_m * fit.velocity_gain,
        })
    }
}

impl BallFilter {
    /// The state at `now_s` from a free quadratic in time (position, velocity and
    /// acceleration all fitted, [`Parabola::fit_free`]) over the newest `span_s` of the
    /// window, extrapolated with that acceleration: for a ball the dynamics do not explain
    /// (pulled by a wire, just deflected). `None` as [`BallFilter::estimate`], or with
    /// fewer than 4 observations.
    pub fn estimate_free(&self, now_s: f64, span_s: f64) -> Option<BallEstimate> {
        let w = self.window();
        let last = w.last()?;
        let from = w.iter().position(|o| last.t_s - o.t_s <= span_s)?;
        let obs = &w[from..];
        let n = obs.len();
        if n < 4.max(self.cfg.min_observations.min(6))
            || last.t_s - obs[0].t_s < self.cfg.min_span_s
            || !now_s.is_finite()
            || (now_s - last.t_s).abs() > self.cfg.max_extrapolation_s
        {
            return None;
        }
        let (free, at, velocity_gain) = Parabola::fit_free_with_gain(obs)?;
        let r2: f64 = obs
            .iter()
            .map(|o| (o.position_m - free.propagate(&at, o.t_s).position_m).norm_squared())
            .sum();
        let state = free.propagate(&at, now_s);
        if !(state
            .position_m
            .iter()
            .chain(state.velocity_m_s.iter())
            .all(|x| x.is_finite()))
        {
            return None;
        }
        Some(BallEstimate {
            state,
            observations: n,
            last_observation_s: at.t_s,
            residual_rms_m: (r2 / (3 * (n - 3).max(1)) as f64).sqrt(),
            velocity_std_m_s: self.cfg.noise_m * velocity_gain,
        })
    }
}

/// A fitted state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fit {
    /// Position and velocity at the newest observation.
    pub state: PathPoint,
    /// Root-mean-square residual \[m\].
    pub residual_rms_m: f64,
    /// Standard deviation of a velocity component per metre of measurement noise \[1/s\].
    pub velocity_gain: f64,
}

/// Fits position and velocity at the newest of `obs` (time-ordered) under `dynamics`
/// (see the module docs); only the newest [`MAX_WINDOW`] are used. `None` with fewer than
/// 2 observations or a zero time span. Allocation-free.
pub fn fit_state<D: BallDynamics + ?Sized>(
    obs: &[Observation],
    dynamics: &D,
    iterations: usize,
) -> Option<Fit> {
    let obs = &obs[obs.len().saturating_sub(MAX_WINDOW)..];
    let last = obs.last()?;
    let t_r = last.t_s;
    let n = obs.len();
    let (mut s1, mut s2) = (0.0, 0.0);
    for o in obs {
        let tau = o.t_s - t_r;
        s1 += tau;
        s2 += tau * tau;
    }
    let s0 = n as f64;
    let det = s0 * s2 - s1 * s1;
    if n < 2 || !(det > 1e-12 * s0 * s0) {
        return None;
    }
    // Solves x_j − d_j = p + v τ_j for each axis; `d(j)` is the dynamics' displacement.
    let solve = |d: &dyn Fn(usize) -> Vector3<f64>| {
        let (mut b0, mut b1) = (Vector3::zeros(), Vector3::zeros());
        for (j, o) in obs.iter().enumerate() {
            let tau = o.t_s - t_r;
            let y = o.position_m - d(j);
            b0 += y;
            b1 += y * tau;
        }
        let p = (b0 * s2 - b1 * s1) / det;
        let v = (b1 * s0 - b0 * s1) / det;
        (p, v)
    };
    let mut r2 = 0.0;
    let (mut p, mut v);
    if let Some(a) = dynamics.constant_acceleration() {
        // Exact in one solve.
        (p, v) = solve(&|j| a * (0.5 * (obs[j].t_s - t_r).powi(2)));
        for o in obs {
            let tau = o.t_s - t_r;
            r2 += (o.position_m - p - v * tau - a * (0.5 * tau * tau)).norm_squared();
        }
    } else {
        let (_, v_line) = solve(&|_| Vector3::zeros());
        let a0 = dynamics.acceleration_at(&last.position_m, &v_line);
        (p, v) = solve(&|j| a0 * (0.5 * (obs[j].t_s - t_r).powi(2)));
        let mut pos = [Vector3::zeros(); MAX_WINDOW];
        for _ in 0..iterations {
            // Model positions from the current (p, v), integrated backwards.
            let mut s = PathPoint {
                t_s: t_r,
                position_m: p,
                velocity_m_s: v,
            };
            for j in (0..n).rev() {
                s = dynamics.propagate(&s, obs[j].t_s);
                pos[j] = s.position_m;
            }
            // Gauss–Newton on r_j ≈ δp + G_j δv with G_j = τ_j I + ½ τ_j² ∂f/∂v: the
            // sensitivity of x(t_j) to v, to second order in τ.
            let jac = jacobian(dynamics, &p, &v);
            let mut m = Matrix6::<f64>::zeros();
            let mut rhs = Vector6::<f64>::zeros();
            for (j, o) in obs.iter().enumerate() {
                let tau = o.t_s - t_r;
                let g = Matrix3::identity() * tau + jac * (0.5 * tau * tau);
                let r = o.position_m - pos[j];
                let mut blk = SMatrix::<f64, 3, 6>::zeros();
                blk.fixed_view_mut::<3, 3>(0, 0).copy_from(&Matrix3::identity());
                blk.fixed_view_mut::<3, 3>(0, 3).copy_from(&g);
                m += blk.transpose() * blk;
                rhs += blk.transpose() * r;
            }
            let delta = m.cholesky()?.solve(&rhs);
            p += delta.fixed_rows::<3>(0);
            v += delta.fixed_rows::<3>(3);
            if delta.norm() < 1e-9 {
                break;
            }
        }
        let mut s = PathPoint {
            t_s: t_r,
            position_m: p,
            velocity_m_s: v,
        };
        for o in obs.iter().rev() {
            s = dynamics.propagate(&s, o.t_s);
            r2 += (o.position_m - s.position_m).norm_squared();
        }
    }
    if !(p.iter().chain(v.iter()).all(|x| x.is_finite())) {
        return None;
    }
    Some(Fit {
        state: PathPoint {
            t_s: t_r,
            position_m: p,
            velocity_m_s: v,
        },
        residual_rms_m: (r2 / (3 * (n.saturating_sub(2)).max(1)) as f64).sqrt(),
        velocity_gain: (s0 / det).sqrt(),
    })
}

/// ∂f/∂v at position `x` by forward differences.
fn jacobian<D: BallDynamics + ?Sized>(d: &D, x: &Vector3<f64>, v: &Vector3<f64>) -> Matrix3<f64> {
    let f0 = d.acceleration_at(x, v);
    let h = 1e-4 * (1.0 + v.norm());
    let mut jac = Matrix3::zeros();
    for c in 0..3 {
        let mut vc = *v;
        vc[c] += h;
        jac.set_column(c, &((d.acceleration_at(x, &vc) - f0) / h));
    }
    jac
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::object::synthetic::{SyntheticConfig, throw_pair};
    use crate::object::{DragLaw, Parabola};
    use catchds_robot::rng::Rng;

    fn feed(f: &mut BallFilter, th: &crate::object::Throw, until_s: f64) {
        for o in th.observations().take_while(|o| o.t_s <= until_s) {
            f.push(o, o.t_s).unwrap();
        }
    }

    #[test]
    fn the_true_dynamics_recover_the_state_of_a_drag_throw() {
        for cfg in [SyntheticConfig::tennis(), SyntheticConfig::beach_ball()] {
            let law = cfg.law();
            let mut rng = Rng::new(5);
            let mut errs = Vec::new();
            for k in 0..10 {
                let (truth, obs) = throw_pair(
                    &SyntheticConfig {
                        dropout_probability: 0.0,
                        ..cfg
                    },
                    &k.to_string(),
                    &mut rng,
                );
                let mut f = BallFilter::new(FilterConfig::default()).unwrap();
                feed(&mut f, &obs, 0.4);
                // 30 ms of latency compensated: the estimate is for t = 0.43 s.
                let e = f.estimate(0.43, &law).unwrap();
                assert_eq!(e.observations, 21);
                assert_eq!(e.last_observation_s, 0.4);
                assert!((e.residual_rms_m - 0.003).abs() < 0.0015, "{}", e.residual_rms_m);
                let i = truth.t_s.iter().position(|&t| t == 0.43).unwrap();
                errs.push((e.state.velocity_m_s - truth.velocity_m_s[i]).norm());
                assert!((e.state.position_m - truth.position_m[i]).norm() < 0.01);
                assert!(
                    (e.velocity_std_m_s - 0.0108).abs() < 0.001,
                    "{}",
                    e.velocity_std_m_s
                );
            }
            let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
            // 1.1 cm/s per axis predicted: about 1.9 cm/s as a 3-D norm.
            assert!(rms < 0.035, "k = {}: {errs:?}", cfg.drag_per_m);
        }
    }

    #[test]
    fn the_free_fit_follows_a_ball_the_dynamics_do_not_explain() {
        // A falling ball braked by a pull the flight model does not know (a wire going
        // taut): a = (0.5, 0, +6) m/s² instead of gravity. The gravity fit bends the window
        // into free fall and is centimetres off; the free quadratic is exact without noise
        // and within the noise with 3 mm of it.
        let (p0, v0, a) = (
            Vector3::new(-0.3, 0.2, 0.3),
            Vector3::new(0.1, 0.0, -1.2),
            Vector3::new(0.5, 0.0, 6.0),
        );
        let at = |t: f64| (p0 + v0 * t + a * (0.5 * t * t), v0 + a * t);
        let mut rng = Rng::new(9);
        for noise in [0.0, 0.003] {
            let mut f = BallFilter::new(FilterConfig::default()).unwrap();
            for k in 0..=20 {
                let t = 0.01 * k as f64;
                let n = Vector3::from_fn(|_, _| rng.normal() * noise);
                f.push(
                    Observation {
                        t_s: t,
                        position_m: at(t).0 + n,
                    },
                    t,
                )
                .unwrap();
            }
            let (p, v) = at(0.22);
            let free = f.estimate_free(0.22, 0.2).unwrap();
            let model = f.estimate(0.22, &Parabola::gravity()).unwrap();
            assert_eq!(free.observations, 21);
            let tol = if noise == 0.0 { 1e-9 } else { 0.006 };
            assert!(
                (free.state.position_m - p).norm() < tol,
                "{:?}",
                free.state.position_m - p
            );
            let vtol = if noise == 0.0 { 1e-8 } else { 0.15 };
            assert!(
                (free.state.velocity_m_s - v).norm() < vtol,
                "{:?}",
                free.state.velocity_m_s - v
            );
            assert!((model.state.position_m - p).norm() > 0.02);
            assert!(model.residual_rms_m > 2.0 * free.residual_rms_m.max(0.003));
        }
        // Too few observations in the span: none.
        let mut f = BallFilter::new(FilterConfig::default()).unwrap();
        for k in 0..3 {
            let t = 0.01 * k as f64;
            f.push(
                Observation {
                    t_s: t,
                    position_m: at(t).0,
                },
                t,
            )
            .unwrap();
        }
        assert!(f.estimate_free(0.03, 0.2).is_none());
    }

    #[test]
    fn gravity_fixed_fit_is_biased_for_a_high_drag_object() {
        // The reason to learn the dynamics: under the wrong (drag-free) dynamics the fitted
        // velocity of a beach ball is off by decimetres per second.
        let cfg = SyntheticConfig {
            noise_m: 0.0,
            dropout_probability: 0.0,
            ..SyntheticConfig::beach_ball()
        };
        let (truth, obs) = throw_pair(&cfg, "0", &mut Rng::new(2));
        let mut f = BallFilter::new(FilterConfig::default()).unwrap();
        feed(&mut f, &obs, 0.3);
        let i = truth.t_s.iter().position(|&t| t == 0.3).unwrap();
        let good = f.estimate(0.3, &cfg.law()).unwrap();
        let bad = f.estimate(0.3, &Parabola::gravity()).unwrap();
        assert!((good.state.velocity_m_s - truth.velocity_m_s[i]).norm() < 1e-3);
        assert!((bad.state.velocity_m_s - truth.velocity_m_s[i]).norm() > 0.1);
        assert!(bad.residual_rms_m > 10.0 * good.residual_rms_m);
    }

    #[test]
    fn bad_observations_are_refused_without_changing_the_estimate() {
        let cfg = SyntheticConfig::tennis();
        let (_, obs) = throw_pair(&cfg, "0", &mut Rng::new(3));
        let law = cfg.law();
        let mut f = BallFilter::new(FilterConfig::default()).unwrap();
        feed(&mut f, &obs, 0.3);
        let now = 0.31;
        let before = f.estimate(now, &law).unwrap();
        let window: Vec<_> = f.window().to_vec();
        let last = f.last_observation_s().unwrap();
        let p = obs.position_m[30];
        let nan = Vector3::new(f64::NAN, 0.0, 0.0);
        let cases = [
            (
                Observation {
                    t_s: now,
                    position_m: nan,
                },
                now,
                "NonFinite",
            ),
            (
                Observation {
                    t_s: f64::NAN,
                    position_m: p,
                },
                now,
                "NonFinite",
            ),
            (
                Observation {
                    t_s: now,
                    position_m: p,
                },
                f64::INFINITY,
                "NonFinite",
            ),
            (
                Observation {
                    t_s: last - 0.005,
                    position_m: p,
                },
                now,
                "OutOfOrder",
            ),
            (
                Observation {
                    t_s: last,
                    position_m: p,
                },
                now,
                "OutOfOrder",
            ),
            (
                Observation {
                    t_s: last + 0.001,
                    position_m: p,
                },
                last + 0.5,
                "Stale",
            ),
            (
                Observation {
                    t_s: now + 0.1,
                    position_m: p,
                },
                now,
                "Future",
            ),
        ];
        for (o, at, want) in cases {
            let e = f.push(o, at).unwrap_err();
            assert!(format!("{e:?}").starts_with(want), "{o:?}: {e:?}");
            assert_eq!(f.window(), &window[..]);
            assert_eq!(f.last_observation_s(), Some(last));
            assert_eq!(f.estimate(now, &law).unwrap(), before);
        }
        // A good one is still taken.
        f.push(
            Observation {
                t_s: last + 0.01,
                position_m: p,
            },
            now,
        )
        .unwrap();
        assert_ne!(f.window(), &window[..]);
    }

    #[test]
    fn window_limits_dropouts_and_extrapolation() {
        let cfg = SyntheticConfig {
            dropout_probability: 0.0,
            ..SyntheticConfig::tennis()
        };
        let (_, obs) = throw_pair(&cfg, "0", &mut Rng::new(8));
        let law = cfg.law();
        let mut f = BallFilter::new(FilterConfig::default()).unwrap();
        assert!(f.estimate(0.0, &law).is_none());
        feed(&mut f, &obs, 0.03);
        assert!(f.estimate(0.03, &law).is_none(), "4 observations are too few");
        for o in obs.observations().skip(4).take_while(|o| o.t_s <= 0.6 + 1e-9) {
            f.push(o, o.t_s).unwrap();
        }
        assert_eq!(f.len(), 21, "0.2 s at 100 Hz");
        assert!((f.window()[0].t_s - 0.4).abs() < 1e-9);
        assert!(f.estimate(0.85, &law).is_some());
        assert!(
            f.estimate(0.95, &law).is_none(),
            "0.35 s of extrapolation is too long"
        );
        // After a dropout longer than the window, only the new observations count.
        f.push(obs.observation(90), obs.t_s[90]).unwrap();
        assert_eq!(f.len(), 1);
        f.clear();
        assert!(f.is_empty() && f.last_observation_s().is_none());
        // More than MAX_WINDOW observations inside the window: the oldest go.
        let mut f = BallFilter::new(FilterConfig {
            window_s: 10.0,
            ..Default::default()
        })
        .unwrap();
        for i in 0..200 {
            let t = i as f64 * 0.001;
            f.push(
                Observation {
                    t_s: t,
                    position_m: Vector3::new(t, 0.0, 0.0),
                },
                t,
            )
            .unwrap();
        }
        assert_eq!(f.len(), MAX_WINDOW);
        assert_eq!(f.window()[MAX_WINDOW - 1].t_s, 0.199);
        assert!(f.window().windows(2).all(|w| w[1].t_s > w[0].t_s));
        let e = f
            .estimate(
                0.2,
                &DragLaw {
                    gravity_m_s2: Vector3::zeros(),
                    drag_per_m: 0.0,
                },
            )
            .unwrap();
        assert!((e.state.velocity_m_s.x - 1.0).abs() < 1e-9);
    }

    #[test]
    fn bad_settings_are_refused() {
        for cfg in [
            FilterConfig {
                window_s: 0.0,
                ..Default::default()
            },
            FilterConfig {
                min_observations: 1,
                ..Default::default()
            },
            FilterConfig {
                min_observations: 65,
                ..Default::default()
            },
            FilterConfig {
                noise_m: f64::NAN,
                ..Default::default()
            },
        ] {
            assert!(matches!(
                BallFilter::new(cfg),
                Err(BallError::InvalidParam { .. })
            ));
        }
    }
}
