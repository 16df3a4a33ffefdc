//! The ballistic baseline: x(t) = x₀ + v₀ t + ½ a t², a parabola fitted by least squares to
//! the recent observations and extrapolated in closed form.
//!
//! The default, [`Parabola::gravity`], fixes a to gravity (0, 0, −9.81) m/s² and fits only
//! x₀ and v₀ — what the catching work the paper builds on assumes for a thrown ball (Hove &
//! Slotine 1991; Frese et al. 2001: a ballistic flight model whose parameters are the
//! initial state). Drag is ignored, which is what Eq. 10's learned model corrects.
//! [`Parabola::fit_free`] also fits a per axis (three parameters per axis), which absorbs
//! a constant part of the drag at the price of a much noisier velocity on short windows.
//!
//! Fitting with the filter ([`super::BallFilter::estimate`] with `&Parabola::gravity()`)
//! and with [`Parabola::fit`] is the same computation: [`super::fit_state`] under constant
//! acceleration, exact in one linear solve.

use nalgebra::{Matrix3, Vector3};

use super::{BallDynamics, BallError, GRAVITY_M_S2, Observation, PathPoint, check_start, fit_state};

/// A constant-acceleration flight (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parabola {
    /// The acceleration a \[m/s²\], root frame.
    pub acceleration_m_s2: Vector3<f64>,
}

impl Parabola {
    /// The gravity-fixed baseline, a = (0, 0, −9.81) m/s².
    pub fn gravity() -> Self {
        Self {
            acceleration_m_s2: GRAVITY_M_S2,
        }
    }

    /// The least-squares x₀, v₀ at the newest of `obs` (time-ordered) with a fixed to
    /// `self.acceleration_m_s2`; `None` with fewer than 2 observations or no time span.
    pub fn fit(&self, obs: &[Observation]) -> Option<PathPoint> {
        fit_state(obs, self, 0).map(|f| f.state)
    }

    /// Fits x₀, v₀ and a per axis (needs 3 observations at distinct times); the state is at
    /// the newest observation.
    pub fn fit_free(obs: &[Observation]) -> Option<(Self, PathPoint)> {
        Self::fit_free_with_gain(obs).map(|(p, s, _)| (p, s))
    }

    /// [`Parabola::fit_free`], and the fitted velocity's standard deviation per unit of
    /// position noise (√[M⁻¹]₁₁ of the normal matrix M) \[1/s\].
    pub(crate) fn fit_free_with_gain(obs: &[Observation]) -> Option<(Self, PathPoint, f64)> {
        let t_r = obs.last()?.t_s;
        let mut m = Matrix3::<f64>::zeros();
        let mut rhs = Matrix3::<f64>::zeros();
        for o in obs {
            let tau = o.t_s - t_r;
            let pw = [1.0, tau, 0.5 * tau * tau];
            for a in 0..3 {
                for b in 0..3 {
                    m[(a, b)] += pw[a] * pw[b];
                }
                for ax in 0..3 {
                    rhs[(a, ax)] += pw[a] * o.position_m[ax];
                }
            }
        }
        if obs.len() < 3 {
            return None;
        }
        let chol = m.cholesky()?;
        let c = chol.solve(&rhs);
        if c.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let row = |r: usize| Vector3::new(c[(r, 0)], c[(r, 1)], c[(r, 2)]);
        Some((
            Self {
                acceleration_m_s2: row(2),
            },
            PathPoint {
                t_s: t_r,
                position_m: row(0),
                velocity_m_s: row(1),
            },
            chol.inverse()[(1, 1)].max(0.0).sqrt(),
        ))
    }
}

impl BallDynamics for Parabola {
    fn acceleration(&self, _velocity_m_s: &Vector3<f64>) -> Vector3<f64> {
        self.acceleration_m_s2
    }

    fn constant_acceleration(&self) -> Option<Vector3<f64>> {
        Some(self.acceleration_m_s2)
    }

    /// Closed form: `out[i]` at `start.t_s + i·dt_s`.
    fn predict_into(&self, start: &PathPoint, dt_s: f64, out: &mut [PathPoint]) -> Result<(), BallError> {
        check_start(start, dt_s)?;
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.propagate(start, start.t_s + i as f64 * dt_s);
        }
        Ok(())
    }

    fn propagate(&self, start: &PathPoint, t_s: f64) -> PathPoint {
        let tau = t_s - start.t_s;
        let a = self.acceleration_m_s2;
        PathPoint {
            t_s,
            position_m: start.position_m + start.velocity_m_s * tau + a * (0.5 * tau * tau),
            velocity_m_s: start.velocity_m_s + a * tau,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::object::DragLaw;
    use catchds_robot::rng::Rng;

    fn observe(
        p0: Vector3<f64>,
        v0: Vector3<f64>,
        a: Vector3<f64>,
        noise: f64,
        seed: u64,
    ) -> Vec<Observation> {
        let mut rng = Rng::new(seed);
        (0..20)
            .map(|i| {
                let t = 0.01 * i as f64;
                Observation {
                    t_s: t,
                    position_m: p0
                        + v0 * t
                        + a * (0.5 * t * t)
                        + Vector3::from_fn(|_, _| noise * rng.normal()),
                }
            })
            .collect()
    }

    #[test]
    fn fits_are_exact_on_parabolas_and_agree_with_rk4() {
        let (p0, v0) = (Vector3::new(-2.0, 0.1, 0.4), Vector3::new(5.0, -0.5, 2.0));
        let obs = observe(p0, v0, GRAVITY_M_S2, 0.0, 1);
        let s = Parabola::gravity().fit(&obs).unwrap();
        assert_eq!(s.t_s, 0.19);
        assert!((s.velocity_m_s - (v0 + GRAVITY_M_S2 * 0.19)).norm() < 1e-10);
        let a = Vector3::new(-1.0, 0.5, -8.0);
        let obs = observe(p0, v0, a, 0.0, 1);
        let (par, s) = Parabola::fit_free(&obs).unwrap();
        assert!((par.acceleration_m_s2 - a).norm() < 1e-8);
        assert!((s.position_m - (p0 + v0 * 0.19 + a * (0.5 * 0.19 * 0.19))).norm() < 1e-10);
        // Closed form and the generic RK4 path agree for constant acceleration.
        let rk4 = DragLaw {
            gravity_m_s2: a,
            drag_per_m: 0.0,
        };
        let mut x = [PathPoint::default(); 50];
        let mut y = [PathPoint::default(); 50];
        par.predict_into(&s, 0.013, &mut x).unwrap();
        rk4.predict_into(&s, 0.013, &mut y).unwrap();
        for (a, b) in x.iter().zip(&y) {
            assert!((a.position_m - b.position_m).norm() < 1e-9 && (a.t_s - b.t_s).abs() < 1e-12);
        }
        assert!(Parabola::fit_free(&obs[..2]).is_none());
        assert!(Parabola::gravity().fit(&obs[..1]).is_none());
    }

    #[test]
    fn free_acceleration_costs_velocity_precision() {
        // 3 mm noise, 20 samples: the gravity-fixed velocity is several times better.
        let (p0, v0) = (Vector3::new(-2.0, 0.1, 0.4), Vector3::new(5.0, -0.5, 2.0));
        let (mut fixed, mut free) = (0.0, 0.0);
        for seed in 0..200 {
            let obs = observe(p0, v0, GRAVITY_M_S2, 0.003, seed);
            let want = v0 + GRAVITY_M_S2 * 0.19;
            fixed += (Parabola::gravity().fit(&obs).unwrap().velocity_m_s - want).norm_squared();
            free += (Parabola::fit_free(&obs).unwrap().1.velocity_m_s - want).norm_squared();
        }
        assert!(free > 9.0 * fixed, "{free} vs {fixed}");
    }
}
