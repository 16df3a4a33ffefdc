//! Learning a globally asymptotically stable DS from demonstrations, in the spirit of SEDS
//! (Khansari-Zadeh & Billard, "Learning Stable Nonlinear Dynamical Systems With Gaussian
//! Mixture Models", IEEE T-RO 2011): f(ξ) = Σₖ hₖ(ξ) Aₖ (ξ − ξ*) with every Aₖ + Aₖᵀ ≺ 0
//! and bₖ = −Aₖ ξ* (the conditions of [`crate::learning`]).
//!
//! How it is fitted (and how that differs from the original SEDS):
//! 1. EM fits a K-component mixture to the joint samples [ξ; ξ̇], exactly as SEDS
//!    initialises; its ξ-marginal gives the initial gating hₖ(ξ).
//! 2. With the gating hₖ fixed, the mean squared velocity error
//!    J(A) = (1/N) Σᵢ ‖Σₖ hₖ(ξᵢ) Aₖ (ξᵢ − ξ*) − ξ̇ᵢ‖² is a convex quadratic in A = [A₁ … A_K],
//!    and the constraint set {Aₖ : (Aₖ + Aₖᵀ)/2 ≼ −ε I} is convex. We minimise J over that
//!    set by accelerated projected gradient (FISTA, Beck & Teboulle 2009, with adaptive
//!    restart, O'Donoghue & Candès 2015). The Frobenius projection keeps the skew part of
//!    Aₖ and clips the eigenvalues of its symmetric part at −ε. Started from the projected
//!    least-squares solution; stops when a step changes A by less than `tol` (relative).
//!    Original SEDS instead optimises priors, means and covariances jointly with a
//!    non-convex SQP; fixing the gating makes the problem convex, so the optimum found is
//!    the global one for that gating (the approach of LPV-DS, Figueroa & Billard 2018).
//! 3. Gating refinement (`refine_iters` rounds, default 40): with A fixed, a few gradient
//!    steps with backtracking on J over the gating's priors, means and precision factors
//!    (in per-axis scaled coordinates, log-diagonal so they stay invertible), then a new
//!    warm-started convex A-solve. Each round can only lower J; it stops when a round gains
//!    less than 0.01 %. This moves toward what SEDS optimises (all mixture parameters)
//!    while every iterate stays certified: the constraint is on A alone.
//! 4. The result is written back as a joint mixture whose GMR is exactly f: means
//!    [μₖ; Aₖ(μₖ − ξ*)], covariances [[Σₖ, Σₖ Aₖᵀ], [Aₖ Σₖ, Aₖ Σₖ Aₖᵀ + σ²I]] with σ² the
//!    residual variance, so the model file is the GMM of DESIGN.md and the certificate can
//!    be re-checked on load.
//!
//! ε (`min_rate`, in 1/s) bounds the slowest contraction: V = ‖ξ − ξ*‖² decays at least as
//! e^(−2εt). Default: 0.5 / (mean demo duration). Optionally `max_rate` bounds the fastest
//! (the symmetric parts' eigenvalues are clipped into [−max_rate, −ε]), which keeps a DS
//! that must be integrated by explicit Euler at a fixed step from being stiff.

use std::time::Instant;

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::learning::GmrError;
use crate::learning::{Demos, Table};
use crate::learning::{Ds, Method, StabilityError};
use crate::learning::{Gmm, GmmError, GmmParams, select_k_bic};

mod gating;
use gating::Gating;

/// Why learning failed.
#[derive(Debug, thiserror::Error)]
pub enum SedsError {
    /// The mixture could not be fitted.
    #[error(transparent)]
    Gmm(#[from] GmmError),
    /// The regression could not be built.
    #[error(transparent)]
    Gmr(#[from] GmrError),
    /// The result failed its own certificate (a bug, reported rather than hidden).
    #[error("the learned DS failed its stability certificate: {0}")]
    Unstable(#[from] StabilityError),
    /// A parameter is out of range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParam {
        /// Parameter.
        name: &'static str,
        /// Allowed range.
        reason: String,
    },
    /// The demonstrations cannot be learned from.
    #[error("bad demonstrations: {0}")]
    Demos(String),
}

/// Number of components: fixed, or chosen by BIC up to a maximum.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Components {
    /// Exactly this many.
    Fixed(usize),
    /// BIC over 1..=max.
    Auto {
        /// Largest K tried.
        max: usize,
    },
}

impl std::str::FromStr for Components {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s == "auto" {
            return Ok(Self::Auto { max: 10 });
        }
        match s.parse::<usize>() {
            Ok(k) if k > 0 => Ok(Self::Fixed(k)),
            _ => Err(format!("{s:?}: give a positive number of components or `auto`")),
        }
    }
}

/// Settings of [`fit`]. Plain fields with their defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct SedsParams {
    /// Components (default: `Fixed(6)`).
    pub components: Components,
    /// How the DS is learned (default: [`Method::Seds`]).
    pub method: Method,
    /// Seed of the EM initialisation (default: 0).
    pub seed: u64,
    /// Slowest contraction rate ε [1/s]; `None` = 0.5 / mean demo duration (default).
    pub min_rate: Option<f64>,
    /// Projected-gradient iterations at most (default: 20 000).
    pub max_iter: usize,
    /// Relative change of A that ends the optimisation (default: 1e-10).
    pub tol: f64,
    /// Covariance regularisation of EM, relative to the data's variance (default: 1e-6).
    pub reg_covar: f64,
    /// Keep every `subsample`-th sample of each demonstration for fitting (default: 1).
    pub subsample: usize,
    /// Fastest contraction [1/s]: the symmetric part of every Aₖ is kept ≽ −`max_rate` I,
    /// which bounds how stiff the DS is (explicit Euler at step h stays accurate while
    /// h · λ · max_rate ≪ 1); `None` leaves it free (default: `None`).
    pub max_rate: Option<f64>,
    /// Rounds of gating refinement (gradient steps on the mixing weights' means, shapes
    /// and priors, then a new convex A-solve); 0 keeps the EM gating (default: 40; stops
    /// earlier once a round improves J by less than 0.01 %).
    pub refine_iters: usize,
}

impl Default for SedsParams {
    fn default() -> Self {
        Self {
            components: Components::Fixed(6),
            method: Method::Seds,
            seed: 0,
            min_rate: None,
            max_iter: 20_000,
            tol: 1e-10,
            reg_covar: 1e-6,
            subsample: 1,
            refine_iters: 40,
            max_rate: None,
        }
    }
}

/// What training measured.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainReport {
    /// Components used.
    pub k: usize,
    /// Samples fitted.
    pub samples: usize,
    /// RMS velocity error on the fitted samples (data units per second).
    pub vrmse: f64,
    /// Optimiser iterations (0 for `gmr`).
    pub iterations: usize,
    /// Contraction margin ε used (0 for `gmr`).
    pub min_rate: f64,
    /// Wall time of the fit \[s\].
    pub fit_s: f64,
}

/// Learns a DS from demonstrations. The attractor is the demonstrations' mean end point.
pub fn fit(demos: &Demos, params: &SedsParams) -> Result<(Ds, TrainReport), SedsError> {
    let start = Instant::now();
    let d = demos.dim();
    if demos.demos.is_empty() {
        return Err(SedsError::Demos("no demonstrations".into()));
    }
    if params.subsample == 0 {
        return Err(SedsError::InvalidParam {
            name: "subsample",
            reason: "must be at least 1".into(),
        });
    }
    let attractor = demos.mean_end();
    let joint = joint_samples(demos, params.subsample);
    let var_scale = mean_variance(&joint);
    let gmm = fit_mixture(params, &joint, var_scale)?;
    let k = gmm.k();
    if params.method == Method::Gmr {
        let ds = Ds::new(Method::Gmr, gmm, attractor, demos.columns.clone())?;
        let vrmse = velocity_rmse(&ds, &joint);
        return Ok((
            ds,
            TrainReport {
                k,
                samples: joint.n(),
                vrmse,
                iterations: 0,
                min_rate: 0.0,
                fit_s: start.elapsed().as_secs_f64(),
            },
        ));
    }

    let eps = contraction_rate(demos, params)?;
    let n = joint.n();
    let (e, xdot) = errors_and_velocities(&joint, &attractor);
    let problem = Problem {
        n,
        d,
        k,
        e: &e,
        xdot: &xdot,
        eps,
        max_rate: params.max_rate,
    };
    // Gating from the ξ-marginal of the joint mixture, in coordinates scaled per axis.
    let mut gating = Gating::from_gmm(&gmm, &attractor, &e, n)?;
    let (a, iterations, cost) = alternate(&problem, &mut gating, params);

    // Back to a joint mixture whose GMR is f (see the module docs).
    let sigma2 = (cost * n as f64 / (n * d) as f64).max(1e-12 * var_scale.max(1e-300));
    let gmm_out = joint_mixture(&gmm, &gating, &a, &attractor, sigma2);
    let ds = Ds::new(Method::Seds, gmm_out, attractor, demos.columns.clone())?;
    // The projection guarantees max eig ≤ −ε up to rounding; certify with half the margin.
    ds.stability_certificate(0.5 * eps)?;
    let vrmse = velocity_rmse(&ds, &joint);
    Ok((
        ds,
        TrainReport {
            k,
            samples: n,
            vrmse,
            iterations,
            min_rate: eps,
            fit_s: start.elapsed().as_secs_f64(),
        },
    ))
}

/// Joint samples [x; ẋ], every `subsample`-th of each demonstration (absolute positions:
/// the mixture lives in the data frame).
fn joint_samples(demos: &Demos, subsample: usize) -> Table {
    let d = demos.dim();
    let full = demos.state_velocity_table();
    let mut joint = Table::new(2 * d);
    let mut start_row = 0;
    for demo in &demos.demos {
        for i in (0..demo.len()).step_by(subsample) {
            joint.push(full.row(start_row + i));
        }
        start_row += demo.len();
    }
    joint
}

/// The mean over the columns of their variance: the scale of the covariance floor.
fn mean_variance(joint: &Table) -> f64 {
    let n = joint.n() as f64;
    let cols = joint.d;
    let mut s = 0.0;
    for j in 0..cols {
        let m: f64 = joint.rows().map(|r| r[j]).sum::<f64>() / n;
        s += joint.rows().map(|r| (r[j] - m).powi(2)).sum::<f64>() / n;
    }
    s / cols as f64
}

/// The joint mixture by EM: `K` fixed, or chosen by BIC.
fn fit_mixture(params: &SedsParams, joint: &Table, var_scale: f64) -> Result<Gmm, SedsError> {
    let em = GmmParams::new(1)
        .seed(params.seed)
        .reg_covar(params.reg_covar * var_scale.max(f64::MIN_POSITIVE));
    Ok(match params.components {
        Components::Fixed(k) => {
            let mut p = em;
            p.k = k;
            p.fit(joint)?
        }
        Components::Auto { max } => select_k_bic(&em, joint, max)?,
    })
}

/// The contraction margin ε: `min_rate`, or half the inverse mean demonstration duration;
/// checks `max_rate` against it.
fn contraction_rate(demos: &Demos, params: &SedsParams) -> Result<f64, SedsError> {
    let mean_duration = demos.demos.iter().map(|m| m.duration()).sum::<f64>() / demos.demos.len() as f64;
    let eps = match params.min_rate {
        Some(r) if r > 0.0 && r.is_finite() => r,
        Some(r) => {
            return Err(SedsError::InvalidParam {
                name: "min_rate",
                reason: format!("{r} must be positive and finite"),
            });
        }
        None => 0.5 / mean_duration.max(1e-9),
    };
    if let Some(r) = params.max_rate
        && !(r.is_finite() && r > eps)
    {
        return Err(SedsError::InvalidParam {
            name: "max_rate",
            reason: format!("{r} must be finite and above the slowest rate ε = {eps}"),
        });
    }
    Ok(eps)
}

/// eᵢ = ξᵢ − ξ* and ξ̇ᵢ of the joint samples, row-major `n × d`.
fn errors_and_velocities(joint: &Table, attractor: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let d = attractor.len();
    let n = joint.n();
    let mut e = vec![0.0; n * d];
    let mut xdot = vec![0.0; n * d];
    for (i, row) in joint.rows().enumerate() {
        for j in 0..d {
            e[i * d + j] = row[j] - attractor[j];
            xdot[i * d + j] = row[d + j];
        }
    }
    (e, xdot)
}

/// Alternates the A-subproblem and the gating descent until the cost stalls (or
/// `refine_iters` rounds); returns the A's, the optimiser's iterations and the cost.
fn alternate(problem: &Problem<'_>, gating: &mut Gating, params: &SedsParams) -> (DMatrix<f64>, usize, f64) {
    let mut h = vec![0.0; problem.n * problem.k];
    gating.weights(&mut h);
    let (mut a, mut iterations) = problem.solve_a(&h, None, params.max_iter, params.tol);
    let mut cost = problem.cost(&h, &a);
    for round in 0..params.refine_iters {
        let before = cost;
        gating.descend(problem, &a, 10);
        gating.weights(&mut h);
        // Inner solves are warm-started and looser; the last one is run to `tol`.
        let last = round + 1 == params.refine_iters;
        let (iters, tol) = if last {
            (params.max_iter, params.tol)
        } else {
            (2000, 1e-7)
        };
        let (a_new, it) = problem.solve_a(&h, Some(&a), iters, tol);
        iterations += it;
        let c_new = problem.cost(&h, &a_new);
        a = a_new;
        cost = c_new;
        if before - cost < 1e-4 * before {
            let (a_fin, it) = problem.solve_a(&h, Some(&a), params.max_iter, params.tol);
            iterations += it;
            cost = problem.cost(&h, &a_fin);
            a = a_fin;
            break;
        }
    }
    (a, iterations, cost)
}

/// The joint mixture over [ξ; ξ̇] whose GMR is f(ξ) = Σ hₖ(ξ) Aₖ (ξ − ξ*): the gating's
/// ξ-marginal, ξ̇ = Aₖ e + noise of variance `sigma2`.
fn joint_mixture(gmm: &Gmm, gating: &Gating, a: &DMatrix<f64>, attractor: &[f64], sigma2: f64) -> Gmm {
    let d = attractor.len();
    let mut gmm_out = gmm.clone();
    let (priors, means_x, covs_x) = gating.to_mixture(attractor);
    gmm_out.weights = priors;
    for kk in 0..gmm.k() {
        let a_k = a.columns(kk * d, d).into_owned();
        let sx = covs_x[kk].clone();
        let mx = means_x[kk].clone();
        let ex = &mx - DVector::from_column_slice(attractor);
        let mv = &a_k * ex;
        let sxv = &sx * a_k.transpose();
        let svv = &a_k * &sx * a_k.transpose() + DMatrix::identity(d, d) * sigma2;
        let mut cov = DMatrix::zeros(2 * d, 2 * d);
        cov.view_mut((0, 0), (d, d)).copy_from(&sx);
        cov.view_mut((0, d), (d, d)).copy_from(&sxv);
        cov.view_mut((d, 0), (d, d)).copy_from(&sxv.transpose());
        cov.view_mut((d, d), (d, d)).copy_from(&svv);
        let mut mean = DVector::zeros(2 * d);
        mean.rows_mut(0, d).copy_from(&mx);
        mean.rows_mut(d, d).copy_from(&mv);
        gmm_out.means[kk] = mean;
        gmm_out.covariances[kk] = cov;
    }
    gmm_out
}

/// The data of the A-subproblem: target-relative states eᵢ = ξᵢ − ξ*, velocities ξ̇ᵢ.
struct Problem<'a> {
    n: usize,
    d: usize,
    k: usize,
    e: &'a [f64],
    xdot: &'a [f64],
    eps: f64,
    max_rate: Option<f64>,
}

impl Problem<'_> {
    /// J(A) = (1/N) Σᵢ ‖Σₖ hᵢₖ Aₖ eᵢ − ξ̇ᵢ‖² for gating `h` (n × k).
    fn cost(&self, h: &[f64], a: &DMatrix<f64>) -> f64 {
        let (d, k) = (self.d, self.k);
        let mut total = 0.0;
        for i in 0..self.n {
            let ei = &self.e[i * d..(i + 1) * d];
            for r in 0..d {
                let mut v = 0.0;
                for kk in 0..k {
                    let hk = h[i * k + kk];
                    for q in 0..d {
                        v += hk * a[(r, kk * d + q)] * ei[q];
                    }
                }
                total += (v - self.xdot[i * d + r]).powi(2);
            }
        }
        total / self.n as f64
    }

    /// Minimises J over {Aₖ : (Aₖ + Aₖᵀ)/2 ≼ −ε I} by FISTA with adaptive restart, from
    /// `warm` or from the projected least-squares solution. Returns A (d × Kd) and the
    /// iterations run.
    fn solve_a(
        &self,
        h: &[f64],
        warm: Option<&DMatrix<f64>>,
        max_iter: usize,
        tol: f64,
    ) -> (DMatrix<f64>, usize) {
        let (n, d, k) = (self.n, self.d, self.k);
        let kd = k * d;
        // Sufficient statistics: G = (1/N) Σ zᵢ zᵢᵀ with zᵢ = hᵢ ⊗ eᵢ, C = (1/N) Σ ξ̇ᵢ zᵢᵀ.
        let mut g = DMatrix::<f64>::zeros(kd, kd);
        let mut c = DMatrix::<f64>::zeros(d, kd);
        let mut z = vec![0.0; kd];
        for i in 0..n {
            for kk in 0..k {
                for q in 0..d {
                    z[kk * d + q] = h[i * k + kk] * self.e[i * d + q];
                }
            }
            for p in 0..kd {
                let zp = z[p];
                if zp == 0.0 {
                    continue;
                }
                for q in p..kd {
                    g[(p, q)] += zp * z[q];
                }
                for r in 0..d {
                    c[(r, p)] += self.xdot[i * d + r] * zp;
                }
            }
        }
        for p in 0..kd {
            for q in 0..p {
                g[(p, q)] = g[(q, p)];
            }
        }
        g /= n as f64;
        c /= n as f64;
        let lip = SymmetricEigen::new(g.clone()).eigenvalues.max().max(1e-300);
        let mut x = match warm {
            Some(w) => w.clone(),
            None => {
                let ridge = &g + DMatrix::identity(kd, kd) * (lip * 1e-9);
                match ridge.cholesky() {
                    Some(ch) => ch.solve(&c.transpose()).transpose(),
                    None => DMatrix::from_fn(d, kd, |r, q| if q % d == r { -self.eps } else { 0.0 }),
                }
            }
        };
        project(&mut x, d, k, self.eps, self.max_rate);
        // J up to a constant: tr(A G Aᵀ) − 2 tr(A Cᵀ).
        let objective = |a: &DMatrix<f64>| -> f64 {
            (a * &g * a.transpose()).trace() - 2.0 * (a * c.transpose()).trace()
        };
        let mut y = x.clone();
        let mut t = 1.0f64;
        let mut f_prev = objective(&x);
        let mut iterations = 0;
        for it in 0..max_iter {
            iterations = it + 1;
            let grad = &y * &g - &c; // ∇J / 2
            let mut xn = &y - grad * (1.0 / lip);
            project(&mut xn, d, k, self.eps, self.max_rate);
            let f_new = objective(&xn);
            if f_new > f_prev {
                // Adaptive restart: drop the momentum.
                t = 1.0;
                y = x.clone();
                continue;
            }
            let step = (&xn - &x).norm();
            let scale = x.norm().max(1e-300);
            let tn = 0.5 * (1.0 + (1.0 + 4.0 * t * t).sqrt());
            y = &xn + (&xn - &x) * ((t - 1.0) / tn);
            t = tn;
            x = xn;
            f_prev = f_new;
            if step <= tol * scale {
                break;
            }
        }
        (x, iterations)
    }
}

/// Frobenius projection of each d×d block of `a` (d × Kd) onto
/// {A : −r_max I ≼ (A + Aᵀ)/2 ≼ −ε I} (r_max = ∞ when `max_rate` is `None`): the skew part
/// is kept and the eigenvalues of the symmetric part are clipped into [−r_max, −ε].
fn project(a: &mut DMatrix<f64>, d: usize, k: usize, eps: f64, max_rate: Option<f64>) {
    let lo = max_rate.map_or(f64::NEG_INFINITY, |r| -r);
    for kk in 0..k {
        let blk = a.columns(kk * d, d).into_owned();
        let sym = (&blk + blk.transpose()) * 0.5;
        let skew = (&blk - blk.transpose()) * 0.5;
        let eig = SymmetricEigen::new(sym);
        if eig.eigenvalues.max() <= -eps && eig.eigenvalues.min() >= lo {
            continue;
        }
        let clipped = eig.eigenvalues.map(|l| l.clamp(lo, -eps));
        let s = &eig.eigenvectors * DMatrix::from_diagonal(&clipped) * eig.eigenvectors.transpose();
        let s = (&s + s.transpose()) * 0.5;
        a.columns_mut(kk * d, d).copy_from(&(s + skew));
    }
}

/// RMS of ‖f(ξᵢ) − ξ̇ᵢ‖ over rows `[ξ; ξ̇]` of `joint`.
pub fn velocity_rmse(ds: &Ds, joint: &Table) -> f64 {
    let d = ds.dim();
    let mut ws = ds.workspace();
    let mut v = vec![0.0; d];
    let mut s = 0.0;
    for row in joint.rows() {
        ds.velocity_into(&row[..d], &mut ws, &mut v);
        s += (0..d).map(|j| (v[j] - row[d + j]).powi(2)).sum::<f64>();
    }
    (s / joint.n().max(1) as f64).sqrt()
}

#[cfg(test)]
mod tests;
