//! The timing controller of Kim, Gribovskaya & Billard (2010), Eq. 2–6: arrive at a goal at
//! a wanted time T while the motion stays autonomous, so that the goal and T may change
//! between any two control steps.
//!
//! The motion is scaled by a velocity multiplier λ: ξ̇ = λ f(ξ) for a learned DS (Eq. 2–4;
//! [`TimedDs`]), τ̃ = λ τ for a DMP (Eq. 9; `crate::timing`). Every control step Δt:
//!
//! 1. **Predict** (Eq. 6): from the current state, integrate the model forward at the current
//!    λ with Δt' = Δt / L until ‖ξ − ξᵍ‖ < ε; the predicted total duration from onset is
//!    T̂ᵢ = (time since onset) + (time of that forward integration).
//! 2. **Update** (Eq. 5): λ ← λ + kp (T̂ᵢ − T) − kd (T̂ᵢ − T̂ᵢ₋₁), then clamp λ to
//!    [`TimingParams::lambda_min`, `TimingParams::lambda_max`]. T̂ too late → λ grows.
//! 3. The caller moves the model by Δt with the new λ ([`TimingController::step`] does 1–3).
//!
//! **Horizon cap.** The forward integration stops after `horizon_s` seconds of predicted
//! motion ([`TimingParams::horizon_s`], i.e. `horizon_s / Δt'` model evaluations at most).
//! If the goal is not reached by then, T̂ is taken as (time since onset) + `horizon_s`, a
//! lower bound of the true duration, and the step reports `capped = true`; λ then grows, as
//! it should for a goal that is far away in time.
//!
//! **Distance.** ‖·‖ is the Euclidean norm over the whole state (for ξ = [x; o; ρ]: metres,
//! unit-vector components and grasp, so ε = 2 × 10⁻³ means 2 mm of position when o and ρ
//! have converged).
//!
//! Stability: λ stays in [λ_min, λ_max] with λ_min > 0, so ξ̇ = λ f(ξ) has the same
//! Lyapunov function as f (V̇ scales by λ > 0) and the same paths: λ changes only the speed
//! along the streamlines of f, never where they go.

use nalgebra::SVector;

/// A motion model the timing controller can drive: an autonomous system toward a goal
/// whose speed is scaled by a multiplier λ (ξ̇ = λ f(ξ) for a DS, τ̃ = λτ for a DMP).
/// Implementations must be allocation-free: `State` is `Copy`.
pub trait TimedModel<const D: usize> {
    /// Full integration state (for a DS the position ξ; for a DMP position, velocity, phase).
    type State: Copy;
    /// The part of the state that must reach the goal (ξ itself for both models).
    fn position(&self, state: &Self::State) -> SVector<f64, D>;
    /// Advances `state` by `dt` seconds toward `goal` with speed multiplier `lambda`.
    fn step(&self, state: &mut Self::State, goal: &SVector<f64, D>, lambda: f64, dt: f64);
}

/// Why timing parameters or inputs were refused.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum TimingError {
    /// A parameter is out of range.
    #[error("timing parameter {name} = {value}: {expected}")]
    Param {
        /// Parameter.
        name: &'static str,
        /// Value given.
        value: f64,
        /// What is allowed.
        expected: &'static str,
    },
    /// The wanted duration is not a finite positive number.
    #[error("wanted duration T = {0}: give a finite number of seconds > 0")]
    WantedDuration(f64),
    /// The goal has a non-finite component.
    #[error("goal component {0} is not finite")]
    Goal(usize),
}

/// How λ is updated from the prediction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimingLaw {
    /// Eq. 5 as published: λ ← λ + kp (T̂ᵢ − T) − kd (T̂ᵢ − T̂ᵢ₋₁).
    #[default]
    Paper,
    /// Eq. 5 with its gain normalised by the sensitivity of the prediction: for a constant λ
    /// the remaining time R = T̂ − t scales as 1/λ, so ∂T̂/∂λ = −R/λ², and the increment of
    /// Eq. 5 is multiplied by λ²/R. kp then means "the fraction of the timing error removed
    /// per step" whatever λ and R are, so short wanted durations (large λ) converge as fast
    /// as long ones. With `onset_feedforward`, this is catchds's extension of the paper.
    Scaled,
}

/// Settings of the timing controller; defaults are the paper's.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimingParams {
    /// Control period Δt \[s\] (default: 0.02, the paper's 50 Hz).
    pub dt: f64,
    /// Sub-steps L of the forward integration, Δt' = Δt / L (default: 10).
    pub substeps: usize,
    /// Proportional gain kp [1/s] (default: 0.5).
    pub kp: f64,
    /// Derivative gain kd [1/s] (default: 0.001).
    pub kd: f64,
    /// Arrival threshold ε on ‖ξ − ξᵍ‖ (default: 0.002).
    pub eps: f64,
    /// Smallest λ (default: 0.1). Must be > 0 to keep the DS stable.
    pub lambda_min: f64,
    /// Largest λ (default: 8.0).
    pub lambda_max: f64,
    /// Initial λ (default: 1.0).
    pub lambda0: f64,
    /// Longest forward integration \[s\] (default: 3.0, i.e. 1500 evaluations at Δt' = 2 ms).
    pub horizon_s: f64,
    /// The update law (default: [`TimingLaw::Paper`]).
    pub law: TimingLaw,
    /// At the first step of a motion, start from λ = λ₀ · T̂₁ / T, the multiplier that makes
    /// the first prediction exact for a constant λ (the remaining time of an autonomous
    /// system scales as 1/λ), instead of λ₀ (default: false, as in the paper).
    pub onset_feedforward: bool,
}

impl Default for TimingParams {
    fn default() -> Self {
        Self {
            dt: 0.02,
            substeps: 10,
            kp: 0.5,
            kd: 0.001,
            eps: 0.002,
            lambda_min: 0.1,
            lambda_max: 8.0,
            lambda0: 1.0,
            horizon_s: 3.0,
            law: TimingLaw::Paper,
            onset_feedforward: false,
        }
    }
}

fn check(name: &'static str, value: f64, ok: bool, expected: &'static str) -> Result<(), TimingError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(TimingError::Param {
            name,
            value,
            expected,
        })
    }
}

impl TimingParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), TimingError> {
        check("dt", self.dt, self.dt > 0.0, "must be > 0 s")?;
        check(
            "substeps (L)",
            self.substeps as f64,
            self.substeps >= 1,
            "must be at least 1",
        )?;
        check("kp", self.kp, self.kp >= 0.0, "must be >= 0")?;
        check("kd", self.kd, self.kd >= 0.0, "must be >= 0")?;
        check("eps", self.eps, self.eps > 0.0, "must be > 0")?;
        check(
            "lambda_min",
            self.lambda_min,
            self.lambda_min > 0.0,
            "must be > 0 (λ ≤ 0 stops or reverses the DS)",
        )?;
        check(
            "lambda_max",
            self.lambda_max,
            self.lambda_max >= self.lambda_min,
            "must be >= lambda_min",
        )?;
        check(
            "lambda0",
            self.lambda0,
            (self.lambda_min..=self.lambda_max).contains(&self.lambda0),
            "must lie in [lambda_min, lambda_max]",
        )?;
        check("horizon_s", self.horizon_s, self.horizon_s > 0.0, "must be > 0 s")
    }

    /// Δt' = Δt / L.
    pub fn sub_dt(&self) -> f64 {
        self.dt / self.substeps as f64
    }
}

/// What one control step decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimingTick {
    /// Predicted total duration from onset T̂ᵢ at the λ in force before the update \[s\].
    pub predicted_s: f64,
    /// λ after the update (the one to move with).
    pub lambda: f64,
    /// Whether the forward integration hit the horizon.
    pub capped: bool,
    /// Model evaluations spent on the prediction.
    pub evaluations: usize,
}

/// The velocity-multiplier controller (Eq. 5) with its state λ and T̂ᵢ₋₁.
#[derive(Debug, Clone)]
pub struct TimingController {
    params: TimingParams,
    lambda: f64,
    prev_predicted: Option<f64>,
}

impl TimingController {
    /// A controller at λ = `lambda0`.
    pub fn new(params: TimingParams) -> Result<Self, TimingError> {
        params.validate()?;
        Ok(Self {
            params,
            lambda: params.lambda0,
            prev_predicted: None,
        })
    }

    /// Parameters in force.
    pub fn params(&self) -> &TimingParams {
        &self.params
    }
    /// Current λ.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }
    /// Back to λ = `lambda0` with no prediction history (a new motion).
    pub fn reset(&mut self) {
        self.lambda = self.params.lambda0;
        self.prev_predicted = None;
    }

    /// Eq. 6: time to reach `goal` from `state` at multiplier `lambda`, integrating with
    /// Δt'; `(seconds, capped, evaluations)`. Allocation-free.
    pub fn time_to_goal<const D: usize, M: TimedModel<D>>(
        &self,
        model: &M,
        state: &M::State,
        goal: &SVector<f64, D>,
        lambda: f64,
    ) -> (f64, bool, usize) {
        let h = self.params.sub_dt();
        let max_steps = (self.params.horizon_s / h).ceil() as usize;
        let eps2 = self.params.eps * self.params.eps;
        let mut s = *state;
        for n in 0..max_steps {
            if (model.position(&s) - goal).norm_squared() < eps2 {
                return (n as f64 * h, false, n);
            }
            model.step(&mut s, goal, lambda, h);
        }
        if (model.position(&s) - goal).norm_squared() < eps2 {
            return (max_steps as f64 * h, false, max_steps);
        }
        (self.params.horizon_s, true, max_steps)
    }

    /// Steps 1–2 of the module docs: predicts T̂ᵢ and updates λ. `elapsed_s` is the time
    /// since the motion's onset, `wanted_s` the wanted total duration T from onset.
    pub fn update<const D: usize, M: TimedModel<D>>(
        &mut self,
        model: &M,
        state: &M::State,
        goal: &SVector<f64, D>,
        elapsed_s: f64,
        wanted_s: f64,
    ) -> Result<TimingTick, TimingError> {
        if !(wanted_s.is_finite() && wanted_s > 0.0) {
            return Err(TimingError::WantedDuration(wanted_s));
        }
        if let Some(i) = goal.iter().position(|v| !v.is_finite()) {
            return Err(TimingError::Goal(i));
        }
        let (remaining, capped, evaluations) = self.time_to_goal(model, state, goal, self.lambda);
        let predicted = elapsed_s + remaining;
        let p = &self.params;
        let onset = self.prev_predicted.is_none();
        if onset && p.onset_feedforward && remaining > 0.0 {
            let left = (wanted_s - elapsed_s).max(p.dt);
            let old = self.lambda;
            self.lambda = (old * remaining / left).clamp(p.lambda_min, p.lambda_max);
            // What the prediction is at the new λ (R scales as 1/λ), for the derivative term.
            self.prev_predicted = Some(elapsed_s + remaining * old / self.lambda);
        } else {
            let derivative = self.prev_predicted.map_or(0.0, |prev| predicted - prev);
            let mut delta = p.kp * (predicted - wanted_s) - p.kd * derivative;
            if p.law == TimingLaw::Scaled {
                delta *= self.lambda * self.lambda / remaining.max(p.dt);
            }
            self.lambda = (self.lambda + delta).clamp(p.lambda_min, p.lambda_max);
            self.prev_predicted = Some(predicted);
        }
        Ok(TimingTick {
            predicted_s: predicted,
            lambda: self.lambda,
            capped,
            evaluations,
        })
    }

    /// One control period: [`TimingController::update`], then the model moved by Δt with
    /// the new λ (in L sub-steps of Δt').
    pub fn step<const D: usize, M: TimedModel<D>>(
        &mut self,
        model: &M,
        state: &mut M::State,
        goal: &SVector<f64, D>,
        elapsed_s: f64,
        wanted_s: f64,
    ) -> Result<TimingTick, TimingError> {
        let tick = self.update(model, state, goal, elapsed_s, wanted_s)?;
        let h = self.params.sub_dt();
        for _ in 0..self.params.substeps {
            model.step(state, goal, tick.lambda, h);
        }
        Ok(tick)
    }
}

/// A learned DS as a timed motion model: ξ̇ = λ f(ξ − ξᵍ + ξ*), i.e. the DS learned with
/// attractor ξ* translated so that its attractor is the goal ξᵍ (the demonstrations are
/// expressed relative to their targets, so f is the same for every goal). Explicit Euler.
///
/// It keeps the verdict of the DS's stability certificate (whatever the DS's `method`
/// says), so that whoever runs it on an arm can refuse an uncertified one
/// ([`crate::catching::Catcher::new`] does).
#[derive(Debug, Clone)]
pub struct TimedDs<const D: usize> {
    gmr: crate::learning::FixedGmr<D, D>,
    attractor: SVector<f64, D>,
    certificate: Result<(), crate::learning::StabilityError>,
}

impl<const D: usize> TimedDs<D> {
    /// Wraps a learned DS of dimension D, judging its stability certificate (at the margin
    /// model files are loaded with, [`crate::model::LOAD_MARGIN`]).
    pub fn new(ds: &crate::learning::Ds) -> Result<Self, crate::learning::GmrError> {
        let gmr = crate::learning::FixedGmr::<D, D>::from_gmr(ds.gmr())?;
        Ok(Self {
            gmr,
            attractor: SVector::from_column_slice(&ds.attractor),
            certificate: ds.stability_certificate(crate::model::LOAD_MARGIN).map(|_| ()),
        })
    }

    /// Whether the DS is certified globally asymptotically stable at its attractor, and if
    /// not, which condition fails.
    pub fn certified(&self) -> Result<(), &crate::learning::StabilityError> {
        self.certificate.as_ref().map(|_| ())
    }

    /// f at ξ toward `goal` (λ = 1).
    #[inline]
    pub fn velocity(&self, x: &SVector<f64, D>, goal: &SVector<f64, D>) -> SVector<f64, D> {
        self.gmr.predict(&(x - goal + self.attractor))
    }
}

impl<const D: usize> TimedModel<D> for TimedDs<D> {
    type State = SVector<f64, D>;
    fn position(&self, state: &Self::State) -> SVector<f64, D> {
        *state
    }
    /// Explicit Euler, as Eq. 6 writes the prediction: ξ ← ξ + λ f(ξ) dt.
    #[inline]
    fn step(&self, state: &mut Self::State, goal: &SVector<f64, D>, lambda: f64, dt: f64) {
        let v = self.velocity(state, goal);
        *state += v * (lambda * dt);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// ẋ = −a (x − g): from distance r the time to reach ε at multiplier λ is
    /// ln(r / ε) / (a λ) (continuous time).
    struct Linear {
        a: f64,
    }
    impl TimedModel<2> for Linear {
        type State = Vector2<f64>;
        fn position(&self, s: &Self::State) -> Vector2<f64> {
            *s
        }
        fn step(&self, s: &mut Self::State, g: &Vector2<f64>, lambda: f64, dt: f64) {
            // Exact flow, so the closed form holds on the sub-step grid.
            *s = g + (*s - g) * (-self.a * lambda * dt).exp();
        }
    }

    fn run(
        ctl: &mut TimingController,
        model: &Linear,
        x0: Vector2<f64>,
        goals: &[(f64, Vector2<f64>, f64)],
    ) -> (f64, Vec<f64>) {
        // goals: (from time, goal, wanted total T)
        let mut x = x0;
        let dt = ctl.params().dt;
        let mut t = 0.0;
        let mut lambdas = Vec::new();
        let eps = ctl.params().eps;
        for _ in 0..500 {
            let &(_, g, wanted) = goals.iter().rev().find(|(from, _, _)| t + 1e-9 >= *from).unwrap();
            if (x - g).norm() < eps {
                return (t, lambdas);
            }
            let tick = ctl.step(model, &mut x, &g, t, wanted).unwrap();
            lambdas.push(tick.lambda);
            t += dt;
        }
        (f64::INFINITY, lambdas)
    }

    #[test]
    fn lambda_converges_to_the_closed_form_value() {
        let model = Linear { a: 2.0 };
        let p = TimingParams::default();
        let ctl = TimingController::new(p).unwrap();
        let x0 = Vector2::new(0.3, 0.0);
        let g = Vector2::zeros();
        // Natural duration ln(0.3/0.002)/2 ≈ 2.505 s; want it in 1.5 s: λ* = 2.505/1.5.
        let natural = (0.3f64 / p.eps).ln() / 2.0;
        let (t, _, _) = ctl.time_to_goal(&model, &x0, &g, 1.0);
        assert!((t - natural).abs() <= p.sub_dt() + 1e-12, "{t} vs {natural}");
        let mut ctl = TimingController::new(p).unwrap();
        let mut x = x0;
        let wanted = 1.5;
        // On the exact flow, the λ that makes T̂ = T from onset is natural / wanted.
        for _ in 0..40 {
            ctl.update(&model, &x, &g, 0.0, wanted).unwrap();
        }
        let lambda_star = natural / wanted;
        assert!(
            (ctl.lambda() - lambda_star).abs() < 0.01,
            "λ {} vs {}",
            ctl.lambda(),
            lambda_star
        );
        // And moving with the controller arrives on time.
        ctl.reset();
        let (arrival, lambdas) = run(&mut ctl, &model, x0, &[(0.0, g, wanted)]);
        assert!((arrival - wanted).abs() <= p.dt + 1e-9, "arrived at {arrival}");
        assert!(lambdas.iter().all(|l| (p.lambda_min..=p.lambda_max).contains(l)));
        let _ = &mut x;
    }

    #[test]
    fn a_target_jump_mid_motion_still_arrives_on_time() {
        let model = Linear { a: 2.0 };
        let p = TimingParams::default();
        let mut ctl = TimingController::new(p).unwrap();
        let goals = [
            (0.0, Vector2::zeros(), 1.2),
            (0.4, Vector2::new(0.1, 0.15), 1.0),
            (0.6, Vector2::new(-0.05, 0.1), 1.4),
        ];
        let (arrival, _) = run(&mut ctl, &model, Vector2::new(0.3, 0.0), &goals);
        assert!((arrival - 1.4).abs() <= p.dt + 1e-9, "arrived at {arrival}");
    }

    #[test]
    fn the_scaled_law_with_feedforward_meets_short_wanted_durations() {
        // λ* ≈ 2.5 / 0.35 ≈ 7: the paper's additive law is too slow to get there in time,
        // the scaled law with the onset feed-forward arrives within one control step.
        let model = Linear { a: 2.0 };
        let x0 = Vector2::new(0.3, 0.0);
        let goals = [
            (0.0, Vector2::zeros(), 0.35),
            (0.1, Vector2::new(0.02, 0.05), 0.35),
        ];
        let paper = TimingParams::default();
        let scaled = TimingParams {
            law: TimingLaw::Scaled,
            onset_feedforward: true,
            ..paper
        };
        let (late, _) = run(&mut TimingController::new(paper).unwrap(), &model, x0, &goals);
        let (on_time, _) = run(&mut TimingController::new(scaled).unwrap(), &model, x0, &goals);
        assert!((late - 0.35).abs() > 0.04, "paper law arrived at {late}");
        assert!(
            (on_time - 0.35).abs() <= paper.dt + 1e-9,
            "scaled law arrived at {on_time}"
        );
    }

    #[test]
    fn the_horizon_cap_is_reported_and_pushes_lambda_up() {
        let model = Linear { a: 0.1 };
        let p = TimingParams {
            horizon_s: 0.5,
            ..TimingParams::default()
        };
        let mut ctl = TimingController::new(p).unwrap();
        let tick = ctl
            .update(&model, &Vector2::new(1.0, 0.0), &Vector2::zeros(), 0.0, 0.2)
            .unwrap();
        assert!(tick.capped);
        assert_eq!(tick.predicted_s, 0.5);
        assert_eq!(tick.evaluations, (0.5 / p.sub_dt()).ceil() as usize);
        assert!(tick.lambda > 1.0);
    }

    #[test]
    fn lambda_stays_within_bounds_so_the_motion_stays_stable() {
        let model = Linear { a: 2.0 };
        let p = TimingParams::default();
        let mut ctl = TimingController::new(p).unwrap();
        let mut x = Vector2::new(0.3, 0.0);
        let g = Vector2::zeros();
        let mut v_prev = x.norm_squared();
        for i in 0..100 {
            // An impossible wish (arrive in 10 ms) and then a very late one.
            let wanted = if i < 50 { 0.01 } else { 100.0 };
            let tick = ctl.step(&model, &mut x, &g, 0.0, wanted).unwrap();
            assert!((p.lambda_min..=p.lambda_max).contains(&tick.lambda));
            let v = x.norm_squared();
            assert!(v <= v_prev, "V increased");
            v_prev = v;
        }
        assert_eq!(ctl.lambda(), p.lambda_min);
    }

    #[test]
    fn invalid_parameters_and_inputs_are_typed_errors() {
        let bad = [
            TimingParams {
                kp: -0.5,
                ..TimingParams::default()
            },
            TimingParams {
                substeps: 0,
                ..TimingParams::default()
            },
            TimingParams {
                dt: 0.0,
                ..TimingParams::default()
            },
            TimingParams {
                eps: f64::NAN,
                ..TimingParams::default()
            },
            TimingParams {
                lambda_min: 0.0,
                ..TimingParams::default()
            },
            TimingParams {
                lambda_max: 0.05,
                ..TimingParams::default()
            },
        ];
        for p in bad {
            assert!(
                matches!(TimingController::new(p), Err(TimingError::Param { .. })),
                "{p:?}"
            );
        }
        let e = TimingController::new(TimingParams {
            kp: -1.0,
            ..TimingParams::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("kp"), "{e}");
        let model = Linear { a: 1.0 };
        let mut ctl = TimingController::new(TimingParams::default()).unwrap();
        let x = Vector2::new(1.0, 0.0);
        for t in [f64::NAN, f64::INFINITY, 0.0, -1.0] {
            assert!(matches!(
                ctl.update(&model, &x, &Vector2::zeros(), 0.0, t),
                Err(TimingError::WantedDuration(_))
            ));
        }
        assert!(matches!(
            ctl.update(&model, &x, &Vector2::new(0.0, f64::NAN), 0.0, 1.0),
            Err(TimingError::Goal(1))
        ));
    }
}
