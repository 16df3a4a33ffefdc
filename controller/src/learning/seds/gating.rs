//! The gating of SEDS's joint mixture: the softmax weights hₖ(ξ), their parameters, and
//! the descent on them that alternates with the Aₖ solve (`super::alternate`).

use super::*;

/// Softmax gating hₖ(ξ) ∝ exp(wₖ + ln det Pₖ − ½ ‖Pₖ (uᵢ − μₖ)‖²), uᵢ = S⁻¹ eᵢ with S the
/// per-axis spread of the data: the ξ-marginal of a mixture, parameterised for descent
/// (Pₖ lower triangular with a log diagonal, so every Pₖ stays invertible).
pub(super) struct Gating {
    n: usize,
    d: usize,
    k: usize,
    scale: Vec<f64>,
    u: Vec<f64>,
    w: Vec<f64>,
    mu: Vec<f64>,
    /// Packed lower triangle of Pₖ; diagonal entries hold ln Pₖ,ₐₐ.
    p: Vec<f64>,
}

impl Gating {
    pub(super) fn from_gmm(
        gmm: &crate::learning::Gmm,
        attractor: &[f64],
        e: &[f64],
        n: usize,
    ) -> Result<Self, SedsError> {
        let d = attractor.len();
        let k = gmm.k();
        let tl = d * (d + 1) / 2;
        let scale: Vec<f64> = (0..d)
            .map(|j| {
                let m = (0..n).map(|i| e[i * d + j]).sum::<f64>() / n as f64;
                let v = (0..n).map(|i| (e[i * d + j] - m).powi(2)).sum::<f64>() / n as f64;
                v.sqrt().max(1e-12)
            })
            .collect();
        let u: Vec<f64> = (0..n * d).map(|i| e[i] / scale[i % d]).collect();
        let mut g = Self {
            n,
            d,
            k,
            scale,
            u,
            w: gmm.weights.iter().map(|w| w.max(1e-300).ln()).collect(),
            mu: Vec::with_capacity(k * d),
            p: Vec::with_capacity(k * tl),
        };
        for c in 0..k {
            for j in 0..d {
                g.mu.push((gmm.means[c][j] - attractor[j]) / g.scale[j]);
            }
            let su = DMatrix::from_fn(d, d, |a, b| {
                gmm.covariances[c][(a, b)] / (g.scale[a] * g.scale[b])
            });
            let chol = su
                .cholesky()
                .ok_or(SedsError::Gmr(GmrError::NotPositiveDefinite(c)))?;
            let linv = chol
                .l()
                .solve_lower_triangular(&DMatrix::identity(d, d))
                .ok_or(SedsError::Gmr(GmrError::NotPositiveDefinite(c)))?;
            for a in 0..d {
                for b in 0..=a {
                    g.p.push(if a == b { linv[(a, a)].ln() } else { linv[(a, b)] });
                }
            }
        }
        Ok(g)
    }

    /// Scores sᵢₖ for sample i into `s`; `z`, `q` scratch of length d.
    fn scores(&self, i: usize, s: &mut [f64], z: &mut [f64], q: &mut [f64]) {
        let (d, tl) = (self.d, self.d * (self.d + 1) / 2);
        let ui = &self.u[i * d..(i + 1) * d];
        for c in 0..self.k {
            let p = &self.p[c * tl..(c + 1) * tl];
            let mut logdet = 0.0;
            let mut m = 0.0;
            let mut idx = 0;
            for a in 0..d {
                z[a] = ui[a] - self.mu[c * d + a];
            }
            for a in 0..d {
                let mut y = 0.0;
                for b in 0..=a {
                    let pab = if a == b {
                        logdet += p[idx];
                        p[idx].exp()
                    } else {
                        p[idx]
                    };
                    y += pab * z[b];
                    idx += 1;
                }
                q[a] = y;
                m += y * y;
            }
            s[c] = self.w[c] + logdet - 0.5 * m;
        }
    }

    /// hᵢₖ for every sample into `h` (n × k).
    pub(super) fn weights(&self, h: &mut [f64]) {
        let (d, k) = (self.d, self.k);
        let (mut z, mut q) = (vec![0.0; d], vec![0.0; d]);
        for i in 0..self.n {
            let row = &mut h[i * k..(i + 1) * k];
            self.scores(i, row, &mut z, &mut q);
            let lse = crate::learning::log_sum_exp(row);
            for v in row.iter_mut() {
                *v = (*v - lse).exp();
            }
        }
    }

    fn params(&self) -> Vec<f64> {
        [self.w.as_slice(), &self.mu, &self.p].concat()
    }

    fn set_params(&mut self, v: &[f64]) {
        let (k, kd) = (self.k, self.k * self.d);
        self.w.copy_from_slice(&v[..k]);
        self.mu.copy_from_slice(&v[k..k + kd]);
        self.p.copy_from_slice(&v[k + kd..]);
    }

    /// J at fixed A and, if `grad` is given, ∂J/∂θ into it.
    fn cost_grad(&self, prob: &Problem<'_>, a: &DMatrix<f64>, mut grad: Option<&mut [f64]>) -> f64 {
        let (d, k, n) = (self.d, self.k, self.n);
        let tl = d * (d + 1) / 2;
        let (mut z, mut q) = (vec![0.0; d], vec![0.0; d]);
        let mut s = vec![0.0; k];
        let mut y = vec![0.0; k * d];
        let mut f = vec![0.0; d];
        let mut r = vec![0.0; d];
        if let Some(g) = grad.as_deref_mut() {
            g.fill(0.0);
        }
        let mut total = 0.0;
        for i in 0..n {
            self.scores(i, &mut s, &mut z, &mut q);
            let lse = crate::learning::log_sum_exp(&s);
            for v in s.iter_mut() {
                *v = (*v - lse).exp();
            }
            let ei = &prob.e[i * d..(i + 1) * d];
            f.fill(0.0);
            for c in 0..k {
                for row in 0..d {
                    let mut v = 0.0;
                    for col in 0..d {
                        v += a[(row, c * d + col)] * ei[col];
                    }
                    y[c * d + row] = v;
                    f[row] += s[c] * v;
                }
            }
            for row in 0..d {
                r[row] = f[row] - prob.xdot[i * d + row];
                total += r[row] * r[row];
            }
            let Some(g) = grad.as_deref_mut() else {
                continue;
            };
            let ui = &self.u[i * d..(i + 1) * d];
            for c in 0..k {
                // ∂J/∂sᵢₖ = (2/N) hᵢₖ rᵢ·(yᵢₖ − fᵢ)
                let mut dot = 0.0;
                for row in 0..d {
                    dot += r[row] * (y[c * d + row] - f[row]);
                }
                let gs = 2.0 / n as f64 * s[c] * dot;
                if gs == 0.0 {
                    continue;
                }
                g[c] += gs;
                let p = &self.p[c * tl..(c + 1) * tl];
                for a in 0..d {
                    z[a] = ui[a] - self.mu[c * d + a];
                }
                // q = P z
                let mut idx = 0;
                for a2 in 0..d {
                    let mut v = 0.0;
                    for b in 0..=a2 {
                        let pab = if a2 == b { p[idx].exp() } else { p[idx] };
                        v += pab * z[b];
                        idx += 1;
                    }
                    q[a2] = v;
                }
                // ∂s/∂μ = Pᵀ q
                let gmu = &mut g[k + c * d..k + (c + 1) * d];
                let mut idx = 0;
                for a2 in 0..d {
                    for b in 0..=a2 {
                        let pab = if a2 == b { p[idx].exp() } else { p[idx] };
                        gmu[b] += gs * pab * q[a2];
                        idx += 1;
                    }
                }
                // ∂s/∂P_ab = −q_a z_b (+ 1 on the log diagonal, chain rule through exp).
                let gp = &mut g[k + k * d + c * tl..k + k * d + (c + 1) * tl];
                let mut idx = 0;
                for a2 in 0..d {
                    for b in 0..=a2 {
                        gp[idx] += if a2 == b {
                            gs * (1.0 - q[a2] * z[b] * p[idx].exp())
                        } else {
                            -gs * q[a2] * z[b]
                        };
                        idx += 1;
                    }
                }
            }
        }
        total / n as f64
    }

    /// Up to `steps` gradient steps on J(θ) at fixed A, each with a backtracking line
    /// search, so J never increases.
    pub(super) fn descend(&mut self, prob: &Problem<'_>, a: &DMatrix<f64>, steps: usize) {
        let mut theta = self.params();
        let mut grad = vec![0.0; theta.len()];
        let mut lr = 1.0;
        let mut j = self.cost_grad(prob, a, Some(&mut grad));
        for _ in 0..steps {
            let gnorm2: f64 = grad.iter().map(|g| g * g).sum();
            if gnorm2 == 0.0 || !gnorm2.is_finite() {
                return;
            }
            // Step length normalised by the gradient (θ is O(1) in scaled coordinates).
            let mut accepted = false;
            for _ in 0..30 {
                let step = lr / gnorm2.sqrt();
                let trial: Vec<f64> = theta.iter().zip(&grad).map(|(t, g)| t - step * g).collect();
                self.set_params(&trial);
                let jt = self.cost_grad(prob, a, None);
                if jt.is_finite() && jt < j - 1e-4 * step * gnorm2 {
                    theta = trial;
                    accepted = true;
                    lr *= 1.5;
                    break;
                }
                lr *= 0.5;
            }
            self.set_params(&theta);
            if !accepted {
                return;
            }
            j = self.cost_grad(prob, a, Some(&mut grad));
        }
    }

    /// Priors, ξ-means and ξ-covariances of the gating as a mixture in data coordinates.
    pub(super) fn to_mixture(&self, attractor: &[f64]) -> (Vec<f64>, Vec<DVector<f64>>, Vec<DMatrix<f64>>) {
        let (d, k) = (self.d, self.k);
        let tl = d * (d + 1) / 2;
        let lse = crate::learning::log_sum_exp(&self.w);
        let priors: Vec<f64> = self.w.iter().map(|w| (w - lse).exp()).collect();
        let mut means = Vec::with_capacity(k);
        let mut covs = Vec::with_capacity(k);
        for c in 0..k {
            means.push(DVector::from_fn(d, |j, _| {
                self.mu[c * d + j] * self.scale[j] + attractor[j]
            }));
            let p = &self.p[c * tl..(c + 1) * tl];
            let mut pm = DMatrix::<f64>::zeros(d, d);
            let mut idx = 0;
            for a in 0..d {
                for b in 0..=a {
                    pm[(a, b)] = if a == b { p[idx].exp() } else { p[idx] };
                    idx += 1;
                }
            }
            // Σᵤ = (Pᵀ P)⁻¹; Σₓ = S Σᵤ S.
            let pinv = pm
                .solve_lower_triangular(&DMatrix::identity(d, d))
                .unwrap_or_else(|| DMatrix::identity(d, d));
            let su = &pinv * pinv.transpose();
            let sx = DMatrix::from_fn(d, d, |a, b| su[(a, b)] * self.scale[a] * self.scale[b]);
            covs.push((&sx + sx.transpose()) * 0.5);
        }
        (priors, means, covs)
    }
}
