//! The thrown object: its learned dynamics ẍ = f_b(ẋ) (Eq. 10 of Kim, Gribovskaya & Billard
//! 2010), the state estimate it is integrated from, and the ballistic baseline it is
//! compared with.
//!
//! # Pipeline
//! 1. [`Throws`]: recorded throws, CSV `throw,t,x,y,z` (positions as observed: noisy, with
//!    latency and gaps where the ball left the measuring region).
//! 2. [`smoother`]: velocity and acceleration at every observation of a training throw from
//!    all of its observations: a Rauch–Tung–Striebel smoother with a white-jerk model, its
//!    smoothing level and the noise by maximum likelihood, bridging the gaps where the ball
//!    left the measuring region. ([`derivative`], a local quadratic least-squares fit, is
//!    the local alternative; its accelerations are too noisy to learn a tennis ball's drag
//!    from 5–6 throws.)
//! 3. [`BallModel`]: a GMM over the joint samples [ẋ; ẍ] (6-D, K by BIC or given), read by
//!    GMR as ẍ = E[ẍ | ẋ], with no attractor (Eq. 10). It is integrated by RK4 from a position
//!    and velocity ([`BallDynamics::predict_into`], allocation-free) into a [`PathPoint`]
//!    path. Saved as a [`BallFile`] (JSON).
//! 4. [`BallFilter`]: the position and velocity to start from, fitted to the last
//!    observations (noisy, delayed, intermittent) and extrapolated to the current time.
//! 5. [`Parabola`]: the ballistic baseline of the catching literature, a parabola with the
//!    acceleration fixed to gravity fitted by least squares to the recent observations and
//!    extrapolated in closed form.
//! 6. [`evaluate`]: both predictors' errors 0.2, 0.4 and 0.6 s ahead on held-out throws
//!    (`catchds bench ball`).
//!
//! [`synthetic`] generates drag-law throws with measurement noise, for tests and benchmarks.
//!
//! Everything is pure: no clock (times are passed in), no I/O except the explicit file
//! functions, no global RNG.
//!
//! ```
//! use catchds_controller::object::{BallDynamics, BallFilter, FilterConfig, Observation, Parabola};
//! use nalgebra::vector;
//! // A drag-free ball observed for 0.1 s without noise: the gravity-fixed fit is exact.
//! let (p0, v0, g) = (vector![-2.0, 0.2, 0.3], vector![5.0, 0.0, 2.0], vector![0.0, 0.0, -9.81]);
//! let mut f = BallFilter::new(FilterConfig::default()).unwrap();
//! for i in 0..=10 {
//!     let t = 0.01 * i as f64;
//!     f.push(Observation { t_s: t, position_m: p0 + v0 * t + g * (0.5 * t * t) }, t).unwrap();
//! }
//! let est = f.estimate(0.12, &Parabola::gravity()).unwrap(); // 20 ms after the last one
//! assert!((est.state.velocity_m_s - (v0 + g * 0.12)).norm() < 1e-9);
//! let mut path = [Default::default(); 41];
//! Parabola::gravity().predict_into(&est.state, 0.01, &mut path).unwrap();
//! let t = path[40].t_s;
//! assert!((path[40].position_m - (p0 + v0 * t + g * (0.5 * t * t))).norm() < 1e-9);
//! ```

use nalgebra::Vector3;

pub mod derivative;
mod eval;
mod filter;
mod model;
mod parabola;
pub mod smoother;
mod surface;
pub mod synthetic;
mod throws;

pub use derivative::{Derivative, DerivativeConfig};
pub use eval::{BallEval, BallEvalConfig, HorizonErrors, PredictorEval, evaluate, evaluate_model};
pub use filter::{BallFilter, FilterConfig, Fit, MAX_WINDOW, ObservationError, fit_state};
pub use model::{BallFile, BallModel, BallModelConfig, BallTrainReport, KIND_BALL};
pub use parabola::Parabola;
pub use smoother::{Smoothed, SmootherConfig, Smoothing, smooth};
pub use surface::{KIND_SURFACES, Surface, SurfaceBall, SurfaceConfig, SurfaceFile, Surfaces};
pub use throws::{Throw, Throws};

/// Longest RK4 step used to integrate a [`BallDynamics`] \[s\]; longer output steps are
/// split into equal substeps no longer than this.
pub const MAX_STEP_S: f64 = 0.01;

/// Standard gravity in the root frame (z up) \[m/s²\].
pub const GRAVITY_M_S2: Vector3<f64> = Vector3::new(0.0, 0.0, -9.81);

/// One position measurement of the ball.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// When the position was measured (not when it arrived) \[s\].
    pub t_s: f64,
    /// Ball centre \[m\], root frame.
    pub position_m: Vector3<f64>,
}

/// A point of a predicted (or estimated) ball path.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PathPoint {
    /// Time \[s\].
    pub t_s: f64,
    /// Ball centre \[m\], root frame.
    pub position_m: Vector3<f64>,
    /// Ball velocity \[m/s\], root frame.
    pub velocity_m_s: Vector3<f64>,
}

impl PathPoint {
    /// The cubic Hermite interpolant of `self` and `next` (a later point) at `t_s`: the cubic
    /// through both positions with both velocities. Between two states of a smooth flight
    /// h apart it is off by about h⁴/384·|x⁗| in position (well under a micrometre for a
    /// ball over 20 ms); its velocity is the interpolant's derivative.
    pub fn hermite(&self, next: &PathPoint, t_s: f64) -> PathPoint {
        let h = next.t_s - self.t_s;
        if h <= 0.0 || !h.is_finite() {
            return *self;
        }
        let s = (t_s - self.t_s) / h;
        let (s2, s3) = (s * s, s * s * s);
        let (p0, p1) = (&self.position_m, &next.position_m);
        let (m0, m1) = (self.velocity_m_s * h, next.velocity_m_s * h);
        let position_m = p0 * (2.0 * s3 - 3.0 * s2 + 1.0)
            + m0 * (s3 - 2.0 * s2 + s)
            + p1 * (3.0 * s2 - 2.0 * s3)
            + m1 * (s3 - s2);
        let velocity_m_s = (p0 * (6.0 * s2 - 6.0 * s)
            + m0 * (3.0 * s2 - 4.0 * s + 1.0)
            + p1 * (6.0 * s - 6.0 * s2)
            + m1 * (3.0 * s2 - 2.0 * s))
            / h;
        PathPoint {
            t_s,
            position_m,
            velocity_m_s,
        }
    }
}

/// The filtered ball state at a time, with what backs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BallEstimate {
    /// Position and velocity at the time asked for (extrapolated from the last observation).
    pub state: PathPoint,
    /// Observations the fit used.
    pub observations: usize,
    /// Time of the newest of them \[s\]: `state.t_s − last_observation_s` is how far the
    /// estimate is extrapolated (the latency compensated plus any dropout).
    pub last_observation_s: f64,
    /// Root-mean-square residual of the fit \[m\] (about the measurement noise when the
    /// dynamics fit the data; much more after a bounce or a collision).
    pub residual_rms_m: f64,
    /// Standard deviation of each velocity component at the last observation \[m/s\],
    /// assuming independent measurement noise of [`FilterConfig::noise_m`].
    pub velocity_std_m_s: f64,
}

/// Why throws, a ball model or an evaluation could not be made.
#[derive(Debug, thiserror::Error)]
pub enum BallError {
    /// A throws file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// File.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// A line of a throws file is not `throw,t,x,y,z`.
    #[error("{origin}:{line}:{column}: {what}")]
    Parse {
        /// File (or other origin) of the text.
        origin: String,
        /// 1-based line.
        line: usize,
        /// 1-based column (field) of the line.
        column: usize,
        /// What is wrong.
        what: String,
    },
    /// Not enough data for what was asked.
    #[error("not enough data: {what}")]
    NotEnoughData {
        /// What is missing and how to get it.
        what: String,
    },
    /// A setting is out of range.
    #[error("{name} = {value}: {reason}")]
    InvalidParam {
        /// Setting (struct.field).
        name: &'static str,
        /// Value found.
        value: f64,
        /// What is allowed.
        reason: &'static str,
    },
    /// Test and truth throws do not correspond.
    #[error("truth throws do not match the test throws: {what}")]
    TruthMismatch {
        /// What differs.
        what: String,
    },
    /// The mixture could not be fitted.
    #[error("fitting the ball model: {0}")]
    Gmm(#[from] crate::learning::GmmError),
    /// The regression could not be built.
    #[error("building the ball regression: {0}")]
    Gmr(#[from] crate::learning::GmrError),
}

/// Object dynamics ẍ = f(ẋ), autonomous in the velocity (Eq. 10), and their integration.
///
/// A model that also knows where the ball is supported (a learned surface it rolls on,
/// [`SurfaceBall`]) overrides [`BallDynamics::acceleration_at`]; integration and the state
/// fit always call that one.
pub trait BallDynamics {
    /// Acceleration \[m/s²\] at velocity `velocity_m_s` \[m/s\] in free flight.
    fn acceleration(&self, velocity_m_s: &Vector3<f64>) -> Vector3<f64>;

    /// Acceleration \[m/s²\] at position `position_m` \[m\] and velocity `velocity_m_s`
    /// (default: [`BallDynamics::acceleration`], the same everywhere).
    #[inline]
    fn acceleration_at(&self, position_m: &Vector3<f64>, velocity_m_s: &Vector3<f64>) -> Vector3<f64> {
        let _ = position_m;
        self.acceleration(velocity_m_s)
    }

    /// The acceleration if it does not depend on the velocity (a parabola), which lets
    /// [`fit_state`] solve in closed form (default: `None`).
    fn constant_acceleration(&self) -> Option<Vector3<f64>> {
        None
    }

    /// Predicts the path from `start`: `out[i]` is the state at `start.t_s + i·dt_s` (so
    /// `out[0] = start`). Integrates by classical RK4 in substeps of at most [`MAX_STEP_S`];
    /// allocates nothing. Errors (leaving `out` untouched) if `dt_s` is not a positive
    /// finite number or `start` is not finite.
    fn predict_into(&self, start: &PathPoint, dt_s: f64, out: &mut [PathPoint]) -> Result<(), BallError> {
        integrate_into(self, start, dt_s, out)
    }

    /// The state at time `t_s` (before or after `start.t_s`), by RK4 in steps of at most
    /// [`MAX_STEP_S`].
    fn propagate(&self, start: &PathPoint, t_s: f64) -> PathPoint {
        let span = t_s - start.t_s;
        if span == 0.0 || !span.is_finite() {
            return *start;
        }
        let n = substeps(span.abs());
        let h = span / n as f64;
        let mut s = *start;
        for _ in 0..n {
            s = rk4_step(self, &s, h);
        }
        s.t_s = t_s;
        s
    }
}

/// The default [`BallDynamics::predict_into`]: RK4 of `d` from `start`.
pub(crate) fn integrate_into<D: BallDynamics + ?Sized>(
    d: &D,
    start: &PathPoint,
    dt_s: f64,
    out: &mut [PathPoint],
) -> Result<(), BallError> {
    check_start(start, dt_s)?;
    let sub = substeps(dt_s);
    let h = dt_s / sub as f64;
    let mut s = *start;
    for (i, o) in out.iter_mut().enumerate() {
        if i > 0 {
            for _ in 0..sub {
                s = rk4_step(d, &s, h);
            }
            s.t_s = start.t_s + i as f64 * dt_s;
        }
        *o = s;
    }
    Ok(())
}

pub(crate) fn check_start(start: &PathPoint, dt_s: f64) -> Result<(), BallError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(BallError::InvalidParam {
            name: "predict_into.dt_s",
            value: dt_s,
            reason: "the output step must be a positive number of seconds",
        });
    }
    let finite = start.t_s.is_finite()
        && start.position_m.iter().all(|v| v.is_finite())
        && start.velocity_m_s.iter().all(|v| v.is_finite());
    if !finite {
        return Err(BallError::InvalidParam {
            name: "predict_into.start",
            value: f64::NAN,
            reason: "the start state must be finite",
        });
    }
    Ok(())
}

pub(crate) fn substeps(span_s: f64) -> usize {
    // The tolerance keeps a span of exactly MAX_STEP_S (up to rounding) one step.
    ((span_s / MAX_STEP_S - 1e-9).ceil() as usize).max(1)
}

/// One RK4 step of ẋ = v, v̇ = f(x, v).
#[inline]
pub(crate) fn rk4_step<D: BallDynamics + ?Sized>(d: &D, s: &PathPoint, h: f64) -> PathPoint {
    let (x, v) = (s.position_m, s.velocity_m_s);
    let k1 = d.acceleration_at(&x, &v);
    let v2 = v + k1 * (0.5 * h);
    let k2 = d.acceleration_at(&(x + v * (0.5 * h)), &v2);
    let v3 = v + k2 * (0.5 * h);
    let k3 = d.acceleration_at(&(x + v2 * (0.5 * h)), &v3);
    let v4 = v + k3 * h;
    let k4 = d.acceleration_at(&(x + v3 * h), &v4);
    PathPoint {
        t_s: s.t_s + h,
        position_m: s.position_m + (v + v2 * 2.0 + v3 * 2.0 + v4) * (h / 6.0),
        velocity_m_s: v + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0),
    }
}

/// Quadratic drag plus gravity, ẍ = g − k |ẋ| ẋ: the physics service's flight law, for
/// tests, synthetic throws and as a reference predictor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DragLaw {
    /// Gravity \[m/s²\].
    pub gravity_m_s2: Vector3<f64>,
    /// Drag constant k = ½ ρ C_d A / m \[1/m\].
    pub drag_per_m: f64,
}

impl BallDynamics for DragLaw {
    fn acceleration(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.gravity_m_s2 - v * (self.drag_per_m * v.norm())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::vector;

    #[test]
    fn hermite_reproduces_a_cubic_and_both_ends() {
        // x(t) = a + b t + c t² + d t³ per axis: the Hermite interpolant of two of its states
        // is x itself.
        let (a, b) = (vector![0.3, -1.0, 2.0], vector![4.0, 0.5, -2.0]);
        let (c, d) = (vector![0.0, 1.5, -4.9], vector![2.0, -3.0, 0.7]);
        let at = |t: f64| PathPoint {
            t_s: t,
            position_m: a + b * t + c * (t * t) + d * (t * t * t),
            velocity_m_s: b + c * (2.0 * t) + d * (3.0 * t * t),
        };
        let (p0, p1) = (at(0.2), at(0.45));
        for t in [0.2, 0.25, 0.3125, 0.4, 0.45] {
            let h = p0.hermite(&p1, t);
            let want = at(t);
            assert!((h.position_m - want.position_m).norm() < 1e-12, "t {t}: {h:?}");
            assert!(
                (h.velocity_m_s - want.velocity_m_s).norm() < 1e-12,
                "t {t}: {h:?}"
            );
            assert_eq!(h.t_s, t);
        }
        // A degenerate pair (no time between) gives the first point back.
        assert_eq!(p0.hermite(&p0, 0.3), p0);
    }

    #[test]
    fn rk4_matches_the_closed_form_of_vertical_fall_with_drag() {
        // From rest: v(t) = −v_t tanh(g t / v_t), v_t = √(g/k).
        let law = DragLaw {
            gravity_m_s2: GRAVITY_M_S2,
            drag_per_m: 0.35,
        };
        let vt = (9.81f64 / 0.35).sqrt();
        let start = PathPoint::default();
        let mut out = [PathPoint::default(); 61];
        law.predict_into(&start, 0.02, &mut out).unwrap();
        for p in &out {
            let want = -vt * (9.81 * p.t_s / vt).tanh();
            assert!((p.velocity_m_s.z - want).abs() < 1e-6, "{p:?} vs {want}");
            let z = -vt * vt / 9.81 * (9.81 * p.t_s / vt).cosh().ln();
            assert!((p.position_m.z - z).abs() < 1e-6);
        }
        // Forward and back again is the identity (to RK4 accuracy).
        let there = law.propagate(&start, 0.73);
        let back = law.propagate(&there, 0.0);
        assert!(
            back.position_m.norm() < 1e-7 && back.velocity_m_s.norm() < 1e-7,
            "{back:?}"
        );
        assert_eq!(there.t_s, 0.73);
    }

    #[test]
    fn bad_step_or_start_is_refused_and_leaves_the_output() {
        let law = DragLaw {
            gravity_m_s2: GRAVITY_M_S2,
            drag_per_m: 0.0,
        };
        let mut out = [PathPoint {
            t_s: 7.0,
            ..Default::default()
        }; 3];
        for dt in [0.0, -0.01, f64::NAN] {
            assert!(law.predict_into(&PathPoint::default(), dt, &mut out).is_err());
        }
        let bad = PathPoint {
            velocity_m_s: vector![f64::NAN, 0.0, 0.0],
            ..Default::default()
        };
        assert!(law.predict_into(&bad, 0.01, &mut out).is_err());
        assert!(out.iter().all(|p| p.t_s == 7.0));
    }
}
