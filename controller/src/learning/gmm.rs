//! Gaussian mixture models with full covariances, fitted by expectation–maximisation
//! (Dempster, Laird & Rubin 1977): the density p(ξ, ξ̇) that GMR conditions in Eq. 1 of
//! Kim, Gribovskaya & Billard (2010), and the encoding that SEDS starts from.
//!
//! - Initialisation: k-means++ seeding (Arthur & Vassilvitskii 2007) followed by Lloyd
//!   iterations, then weights, means and covariances from the hard assignment.
//! - Each EM iteration is one pass over the data: the E-step's responsibilities are
//!   accumulated straight into the M-step's weighted moments. Sums run over fixed chunks
//!   of [`CHUNK`] rows, combined in order, so results do not depend on the thread count.
//! - Covariances are regularised by `reg_covar · I` (default 1e-6, as scikit-learn).
//! - Model order: [`select_k_bic`] picks K by the Bayesian information criterion.
//!
//! ```
//! use catchds_controller::learning::{GmmParams, Table};
//! let mut rng = catchds_robot::rng::Rng::new(1);
//! let mut t = Table::new(1);
//! for i in 0..400 {
//!     let c = if i % 2 == 0 { -5.0 } else { 5.0 };
//!     t.push(&[c + 0.5 * rng.normal()]);
//! }
//! let gmm = GmmParams::new(2).seed(3).fit(&t).unwrap();
//! let mut m: Vec<f64> = gmm.means.iter().map(|m| m[0]).collect();
//! m.sort_by(f64::total_cmp);
//! assert!((m[0] + 5.0).abs() < 0.2 && (m[1] - 5.0).abs() < 0.2);
//! ```

use nalgebra::{DMatrix, DVector};

use crate::learning::Table;
use catchds_robot::rng::Rng;

mod kmeans;
use kmeans::{Init, kmeans_init};

/// Rows per accumulation chunk (the unit of work of one thread).
pub const CHUNK: usize = 512;

const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Why a mixture could not be fitted.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum GmmError {
    /// No samples.
    #[error("no samples to fit; give at least one demonstration")]
    Empty,
    /// A sample holds NaN or an infinity.
    #[error("sample {row}, column {column} is {value}; remove or repair non-finite samples")]
    NonFinite {
        /// Row of the sample.
        row: usize,
        /// Column.
        column: usize,
        /// The value.
        value: f64,
    },
    /// Not enough samples for the dimension.
    #[error(
        "{n} samples of dimension {d}: a full covariance needs more samples than dimensions; add data or reduce the dimension"
    )]
    FewerPointsThanDims {
        /// Samples.
        n: usize,
        /// Dimension.
        d: usize,
    },
    /// Not enough samples for the number of components.
    #[error("{n} samples cannot support {k} components; decrease k or add data")]
    TooFewPoints {
        /// Samples.
        n: usize,
        /// Components asked for.
        k: usize,
    },
    /// A column is constant.
    #[error(
        "column {column} has zero variance (every sample is {value}); drop the column or add measurement noise"
    )]
    ZeroVariance {
        /// Constant column.
        column: usize,
        /// Its value.
        value: f64,
    },
    /// A parameter is out of range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParam {
        /// Parameter.
        name: &'static str,
        /// Allowed range.
        reason: String,
    },
    /// A covariance stopped being positive definite.
    #[error(
        "component {component}'s covariance is not positive definite; increase reg_covar (now {reg_covar:e}) or decrease k"
    )]
    NotPositiveDefinite {
        /// Component.
        component: usize,
        /// Regularisation in force.
        reg_covar: f64,
    },
}

/// EM settings. Plain fields with their defaults; [`GmmParams::fit`] validates them.
#[derive(Debug, Clone, PartialEq)]
pub struct GmmParams {
    /// Number of components K (no default: always given).
    pub k: usize,
    /// Maximum EM iterations (default: 300).
    pub max_iter: usize,
    /// Stop when the per-sample log-likelihood improves by less than this; 0 runs exactly
    /// `max_iter` iterations (default: 1e-7).
    pub tol: f64,
    /// Added to every covariance diagonal (default: 1e-6, in squared data units).
    pub reg_covar: f64,
    /// Lloyd iterations after k-means++ seeding (default: 30).
    pub kmeans_iter: usize,
    /// Seed of the initialisation (default: 0).
    pub seed: u64,
    /// Worker threads for the EM pass; results do not depend on it (default: 1).
    pub threads: usize,
}

impl GmmParams {
    /// Defaults with `k` components.
    pub fn new(k: usize) -> Self {
        Self {
            k,
            max_iter: 300,
            tol: 1e-7,
            reg_covar: 1e-6,
            kmeans_iter: 30,
            seed: 0,
            threads: 1,
        }
    }
    /// Sets `max_iter`.
    #[must_use]
    pub fn max_iter(mut self, n: usize) -> Self {
        self.max_iter = n;
        self
    }
    /// Sets `tol`.
    #[must_use]
    pub fn tol(mut self, tol: f64) -> Self {
        self.tol = tol;
        self
    }
    /// Sets `reg_covar`.
    #[must_use]
    pub fn reg_covar(mut self, r: f64) -> Self {
        self.reg_covar = r;
        self
    }
    /// Sets `seed`.
    #[must_use]
    pub fn seed(mut self, s: u64) -> Self {
        self.seed = s;
        self
    }
    /// Sets `threads`.
    #[must_use]
    pub fn threads(mut self, t: usize) -> Self {
        self.threads = t;
        self
    }

    fn check(&self, data: &Table) -> Result<(), GmmError> {
        if self.k == 0 {
            return Err(GmmError::InvalidParam {
                name: "k",
                reason: "need at least one component".into(),
            });
        }
        if !(self.reg_covar >= 0.0 && self.reg_covar.is_finite()) {
            return Err(GmmError::InvalidParam {
                name: "reg_covar",
                reason: format!("{} must be finite and >= 0", self.reg_covar),
            });
        }
        if !(self.tol >= 0.0) {
            return Err(GmmError::InvalidParam {
                name: "tol",
                reason: format!("{} must be >= 0", self.tol),
            });
        }
        check_data(data)?;
        let (n, d) = (data.n(), data.d);
        if n <= d {
            return Err(GmmError::FewerPointsThanDims { n, d });
        }
        if n < self.k {
            return Err(GmmError::TooFewPoints { n, k: self.k });
        }
        Ok(())
    }

    /// Checks the data and parameters and initialises EM (k-means++ and Lloyd), for
    /// callers that drive the iterations themselves (benchmarks, progress reporting).
    pub fn initialize(&self, data: &Table) -> Result<EmState, GmmError> {
        self.check(data)?;
        let mut rng = Rng::new(self.seed);
        let init = kmeans_init(data, self.k, self.kmeans_iter, self.reg_covar, &mut rng)?;
        EmState::new(init, data.d, self.reg_covar, self.threads)
    }

    /// Initialises by k-means++ and runs EM.
    pub fn fit(&self, data: &Table) -> Result<Gmm, GmmError> {
        let mut em = self.initialize(data)?;
        let mut prev = f64::NEG_INFINITY;
        let mut iterations = 0;
        let mut converged = false;
        for _ in 0..self.max_iter {
            let ll = em.step(data)?;
            iterations += 1;
            if self.tol > 0.0 && (ll - prev).abs() < self.tol {
                converged = true;
                break;
            }
            prev = ll;
        }
        let mut gmm = em.into_gmm(data);
        gmm.report.iterations = iterations;
        gmm.report.converged = converged;
        Ok(gmm)
    }
}

/// How a fit went.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FitReport {
    /// EM iterations run.
    pub iterations: usize,
    /// Whether the tolerance was met before `max_iter`.
    pub converged: bool,
    /// Mean log-likelihood per sample under the final parameters.
    pub loglik_per_sample: f64,
}

/// A fitted mixture: weights (priors) π_k, means μ_k and covariances Σ_k.
#[derive(Debug, Clone, PartialEq)]
pub struct Gmm {
    /// Priors, summing to 1.
    pub weights: Vec<f64>,
    /// Means.
    pub means: Vec<DVector<f64>>,
    /// Covariances (symmetric positive definite).
    pub covariances: Vec<DMatrix<f64>>,
    /// How the fit went (zeroed for mixtures not fitted here).
    pub report: FitReport,
}

fn check_data(data: &Table) -> Result<(), GmmError> {
    let (n, d) = (data.n(), data.d);
    if n == 0 || d == 0 {
        return Err(GmmError::Empty);
    }
    if let Some(i) = data.values.iter().position(|v| !v.is_finite()) {
        return Err(GmmError::NonFinite {
            row: i / d,
            column: i % d,
            value: data.values[i],
        });
    }
    for j in 0..d {
        let first = data.values[j];
        if data.rows().all(|r| r[j] == first) {
            return Err(GmmError::ZeroVariance {
                column: j,
                value: first,
            });
        }
    }
    Ok(())
}

/// Per-component quantities for fast density evaluation: the mean, the inverse Cholesky
/// factor P = L⁻¹ (Σ = L Lᵀ, so the Mahalanobis distance is ‖P (x − μ)‖²) packed by rows
/// of its lower triangle, and ln π_k − ½ (d ln 2π + ln det Σ).
#[derive(Debug, Clone)]
pub(crate) struct Precomputed {
    pub d: usize,
    pub k: usize,
    pub means: Vec<f64>,
    pub prec: Vec<f64>,
    pub log_norm: Vec<f64>,
}

pub(crate) fn tri_len(d: usize) -> usize {
    d * (d + 1) / 2
}

/// Inverse of the Cholesky factor of `cov`, packed lower triangle, and ln det `cov`.
pub(crate) fn inverse_cholesky(cov: &DMatrix<f64>) -> Option<(Vec<f64>, f64)> {
    let d = cov.nrows();
    let chol = nalgebra::Cholesky::new(cov.clone())?;
    let l = chol.l();
    let logdet = 2.0 * (0..d).map(|i| l[(i, i)].ln()).sum::<f64>();
    let linv = l.solve_lower_triangular(&DMatrix::identity(d, d))?;
    let mut packed = Vec::with_capacity(tri_len(d));
    for a in 0..d {
        for b in 0..=a {
            packed.push(linv[(a, b)]);
        }
    }
    if !logdet.is_finite() || packed.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some((packed, logdet))
}

impl Precomputed {
    pub(crate) fn new(
        weights: &[f64],
        means: &[DVector<f64>],
        covs: &[DMatrix<f64>],
    ) -> Result<Self, GmmError> {
        let k = weights.len();
        let d = means.first().map_or(0, |m| m.len());
        let mut p = Self {
            d,
            k,
            means: Vec::with_capacity(k * d),
            prec: Vec::with_capacity(k * tri_len(d)),
            log_norm: Vec::with_capacity(k),
        };
        for c in 0..k {
            let (packed, logdet) = inverse_cholesky(&covs[c]).ok_or(GmmError::NotPositiveDefinite {
                component: c,
                reg_covar: 0.0,
            })?;
            p.means.extend(means[c].iter());
            p.prec.extend(packed);
            p.log_norm
                .push(weights[c].max(f64::MIN_POSITIVE).ln() - 0.5 * (d as f64 * LN_2PI + logdet));
        }
        Ok(p)
    }

    /// ln(π_k N(x | μ_k, Σ_k)) for every k, written into `out[..k]`; `diff` is scratch of
    /// length d.
    #[inline]
    pub(crate) fn log_joint(&self, x: &[f64], diff: &mut [f64], out: &mut [f64]) {
        let d = self.d;
        let tl = tri_len(d);
        for c in 0..self.k {
            let mu = &self.means[c * d..(c + 1) * d];
            for j in 0..d {
                diff[j] = x[j] - mu[j];
            }
            let p = &self.prec[c * tl..(c + 1) * tl];
            let mut m = 0.0;
            let mut idx = 0;
            for a in 0..d {
                let mut y = 0.0;
                for &db in &diff[..=a] {
                    y += p[idx] * db;
                    idx += 1;
                }
                m += y * y;
            }
            out[c] = self.log_norm[c] - 0.5 * m;
        }
    }
}

/// ln Σ exp(v).
#[inline]
pub(crate) fn log_sum_exp(v: &[f64]) -> f64 {
    let m = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return m;
    }
    m + v.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
}

impl Gmm {
    /// Number of components.
    pub fn k(&self) -> usize {
        self.weights.len()
    }
    /// Dimension.
    pub fn dim(&self) -> usize {
        self.means.first().map_or(0, |m| m.len())
    }

    /// Mean log-likelihood per sample of `data`.
    pub fn mean_log_likelihood(&self, data: &Table) -> f64 {
        self.log_likelihood(data) / data.n().max(1) as f64
    }

    /// Total log-likelihood of `data`.
    pub fn log_likelihood(&self, data: &Table) -> f64 {
        let Ok(pre) = Precomputed::new(&self.weights, &self.means, &self.covariances) else {
            return f64::NEG_INFINITY;
        };
        let mut diff = vec![0.0; pre.d];
        let mut lp = vec![0.0; pre.k];
        data.rows()
            .map(|x| {
                pre.log_joint(x, &mut diff, &mut lp);
                log_sum_exp(&lp)
            })
            .sum()
    }

    /// Number of free parameters: (K − 1) + K d + K d (d + 1) / 2.
    pub fn n_parameters(&self) -> usize {
        let (k, d) = (self.k(), self.dim());
        k - 1 + k * d + k * tri_len(d)
    }

    /// Bayesian information criterion on `data`: −2 ln L + p ln n (lower is better).
    pub fn bic(&self, data: &Table) -> f64 {
        -2.0 * self.log_likelihood(data) + self.n_parameters() as f64 * (data.n() as f64).ln()
    }
}

/// Fits K = 1..=`k_max` and returns the mixture of lowest BIC.
pub fn select_k_bic(params: &GmmParams, data: &Table, k_max: usize) -> Result<Gmm, GmmError> {
    let mut best: Option<(f64, Gmm)> = None;
    for k in 1..=k_max.max(1) {
        if k > data.n() {
            break;
        }
        let mut p = params.clone();
        p.k = k;
        let g = p.fit(data)?;
        let bic = g.bic(data);
        if best.as_ref().is_none_or(|(b, _)| bic < *b) {
            best = Some((bic, g));
        }
    }
    best.map(|(_, g)| g).ok_or(GmmError::Empty)
}

/// Weighted moments of one chunk: per component Σr, Σr x, Σr x xᵀ (packed), and Σ ln p.
#[derive(Clone)]
struct Acc {
    nk: Vec<f64>,
    s1: Vec<f64>,
    s2: Vec<f64>,
    ll: f64,
}

impl Acc {
    fn zero(k: usize, d: usize) -> Self {
        Self {
            nk: vec![0.0; k],
            s1: vec![0.0; k * d],
            s2: vec![0.0; k * tri_len(d)],
            ll: 0.0,
        }
    }
    fn reset(&mut self) {
        self.nk.fill(0.0);
        self.s1.fill(0.0);
        self.s2.fill(0.0);
        self.ll = 0.0;
    }
    fn add(&mut self, o: &Acc) {
        self.ll += o.ll;
        self.nk.iter_mut().zip(&o.nk).for_each(|(a, b)| *a += b);
        self.s1.iter_mut().zip(&o.s1).for_each(|(a, b)| *a += b);
        self.s2.iter_mut().zip(&o.s2).for_each(|(a, b)| *a += b);
    }
}

/// EM in progress: [`GmmParams::initialize`] makes one, [`EmState::step`] runs one
/// iteration, [`EmState::into_gmm`] ends it.
pub struct EmState {
    d: usize,
    threads: usize,
    k: usize,
    reg: f64,
    /// Data shift (global mean of the first pass); moments are taken about it so that the
    /// one-pass covariance Σ r x xᵀ / N − μ μᵀ does not cancel catastrophically.
    shift: Vec<f64>,
    pre: Precomputed,
    weights: Vec<f64>,
    means: Vec<DVector<f64>>,
    covs: Vec<DMatrix<f64>>,
    accs: Vec<Acc>,
}

fn em_chunk(pre: &Precomputed, shift: &[f64], rows: &[f64], acc: &mut Acc) {
    // Monomorphised kernels for the dimensions catchds uses (constant loop bounds let the
    // compiler unroll the triangular products); a run-time-dimension fallback otherwise.
    match pre.d {
        1 => em_chunk_fixed::<1>(pre, shift, rows, acc),
        2 => em_chunk_fixed::<2>(pre, shift, rows, acc),
        3 => em_chunk_fixed::<3>(pre, shift, rows, acc),
        4 => em_chunk_fixed::<4>(pre, shift, rows, acc),
        6 => em_chunk_fixed::<6>(pre, shift, rows, acc),
        7 => em_chunk_fixed::<7>(pre, shift, rows, acc),
        14 => em_chunk_fixed::<14>(pre, shift, rows, acc),
        _ => em_chunk_dyn(pre, shift, rows, acc),
    }
}

/// Turns log-joints into responsibilities in place; returns ln Σ exp(lp).
#[inline(always)]
fn normalise(lp: &mut [f64]) -> f64 {
    let max = lp.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut sum = 0.0;
    for v in lp.iter_mut() {
        *v = (*v - max).exp();
        sum += *v;
    }
    let inv = 1.0 / sum;
    for v in lp.iter_mut() {
        *v *= inv;
    }
    max + sum.ln()
}

fn em_chunk_fixed<const D: usize>(pre: &Precomputed, shift: &[f64], rows: &[f64], acc: &mut Acc) {
    let k = pre.k;
    let tl = tri_len(D);
    let mut lp = vec![0.0; k];
    let mut outer = vec![0.0; tl];
    acc.reset();
    for x in rows.chunks_exact(D) {
        let x: &[f64; D] = x.try_into().expect("chunks_exact yields D values");
        for c in 0..k {
            let mu: &[f64; D] = pre.means[c * D..(c + 1) * D].try_into().expect("D means");
            let mut diff = [0.0; D];
            for j in 0..D {
                diff[j] = x[j] - mu[j];
            }
            let p = &pre.prec[c * tl..(c + 1) * tl];
            let mut m = 0.0;
            let mut idx = 0;
            for a in 0..D {
                let mut y = 0.0;
                for b in 0..=a {
                    y += p[idx + b] * diff[b];
                }
                idx += a + 1;
                m += y * y;
            }
            lp[c] = pre.log_norm[c] - 0.5 * m;
        }
        acc.ll += normalise(&mut lp);
        let mut xs = [0.0; D];
        for j in 0..D {
            xs[j] = x[j] - shift[j];
        }
        let mut idx = 0;
        for a in 0..D {
            for b in 0..=a {
                outer[idx + b] = xs[a] * xs[b];
            }
            idx += a + 1;
        }
        for c in 0..k {
            let r = lp[c];
            acc.nk[c] += r;
            let s1 = &mut acc.s1[c * D..(c + 1) * D];
            for j in 0..D {
                s1[j] += r * xs[j];
            }
            let s2 = &mut acc.s2[c * tl..(c + 1) * tl];
            for (s, o) in s2.iter_mut().zip(&outer) {
                *s += r * o;
            }
        }
    }
}

fn em_chunk_dyn(pre: &Precomputed, shift: &[f64], rows: &[f64], acc: &mut Acc) {
    let (d, k) = (pre.d, pre.k);
    let tl = tri_len(d);
    let mut diff = vec![0.0; d];
    let mut lp = vec![0.0; k];
    let mut xs = vec![0.0; d];
    let mut outer = vec![0.0; tl];
    acc.reset();
    for x in rows.chunks_exact(d) {
        pre.log_joint(x, &mut diff, &mut lp);
        acc.ll += normalise(&mut lp);
        for j in 0..d {
            xs[j] = x[j] - shift[j];
        }
        let mut idx = 0;
        for a in 0..d {
            for b in 0..=a {
                outer[idx] = xs[a] * xs[b];
                idx += 1;
            }
        }
        for c in 0..k {
            let r = lp[c];
            acc.nk[c] += r;
            let s1 = &mut acc.s1[c * d..(c + 1) * d];
            for j in 0..d {
                s1[j] += r * xs[j];
            }
            let s2 = &mut acc.s2[c * tl..(c + 1) * tl];
            for (s, o) in s2.iter_mut().zip(&outer) {
                *s += r * o;
            }
        }
    }
}

impl EmState {
    fn new(init: Init, d: usize, reg: f64, threads: usize) -> Result<Self, GmmError> {
        let k = init.weights.len();
        let pre = Precomputed::new(&init.weights, &init.means, &init.covs)?;
        let shift = {
            let mut s = vec![0.0; d];
            for (w, m) in init.weights.iter().zip(&init.means) {
                for j in 0..d {
                    s[j] += w * m[j];
                }
            }
            s
        };
        Ok(Self {
            d,
            threads,
            k,
            reg,
            shift,
            pre,
            weights: init.weights,
            means: init.means,
            covs: init.covs,
            accs: Vec::new(),
        })
    }

    /// One E+M step over `data` (the table given to [`GmmParams::initialize`]); returns
    /// the mean log-likelihood under the parameters before the step.
    pub fn step(&mut self, data: &Table) -> Result<f64, GmmError> {
        let (d, k, threads) = (self.d, self.k, self.threads);
        let n = data.n();
        let chunks: Vec<&[f64]> = data.values.chunks(CHUNK * d).collect();
        if self.accs.len() != chunks.len() {
            self.accs = vec![Acc::zero(k, d); chunks.len()];
        }
        let threads = threads.clamp(1, chunks.len().max(1));
        if threads == 1 {
            for (rows, acc) in chunks.iter().zip(self.accs.iter_mut()) {
                em_chunk(&self.pre, &self.shift, rows, acc);
            }
        } else {
            let pre = &self.pre;
            let shift = &self.shift[..];
            let per = chunks.len().div_ceil(threads);
            std::thread::scope(|s| {
                for (cs, accs) in chunks.chunks(per).zip(self.accs.chunks_mut(per)) {
                    s.spawn(move || {
                        for (rows, acc) in cs.iter().zip(accs.iter_mut()) {
                            em_chunk(pre, shift, rows, acc);
                        }
                    });
                }
            });
        }
        let mut total = Acc::zero(k, d);
        for a in &self.accs {
            total.add(a);
        }
        let tl = tri_len(d);
        for c in 0..k {
            let nk = total.nk[c];
            if nk < 1e-12 * n as f64 {
                // Empty component: keep its shape, give it a negligible weight.
                self.weights[c] = 1e-12;
                continue;
            }
            self.weights[c] = nk / n as f64;
            let mu_s: Vec<f64> = (0..d).map(|j| total.s1[c * d + j] / nk).collect();
            let mut cov = DMatrix::zeros(d, d);
            let mut idx = 0;
            for a in 0..d {
                for b in 0..=a {
                    let v = total.s2[c * tl + idx] / nk - mu_s[a] * mu_s[b];
                    cov[(a, b)] = v;
                    cov[(b, a)] = v;
                    idx += 1;
                }
            }
            for j in 0..d {
                cov[(j, j)] += self.reg;
            }
            self.means[c] = DVector::from_iterator(d, (0..d).map(|j| mu_s[j] + self.shift[j]));
            self.covs[c] = cov;
        }
        let s: f64 = self.weights.iter().sum();
        self.weights.iter_mut().for_each(|w| *w /= s);
        self.pre = Precomputed::new(&self.weights, &self.means, &self.covs).map_err(|e| match e {
            GmmError::NotPositiveDefinite { component, .. } => GmmError::NotPositiveDefinite {
                component,
                reg_covar: self.reg,
            },
            other => other,
        })?;
        Ok(total.ll / n as f64)
    }

    /// Ends EM: the mixture, with its log-likelihood on `data` in the report.
    pub fn into_gmm(self, data: &Table) -> Gmm {
        let mut g = Gmm {
            weights: self.weights,
            means: self.means,
            covariances: self.covs,
            report: FitReport::default(),
        };
        g.report.loglik_per_sample = g.mean_log_likelihood(data);
        g
    }
}

#[cfg(test)]
mod tests;
