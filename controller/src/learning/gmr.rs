//! Gaussian mixture regression (Cohn, Ghahramani & Jordan 1996; Calinon 2007): the
//! conditional mean of a mixture, E[y | x] = Σₖ hₖ(x) (μₖʸ + Σₖʸˣ (Σₖˣˣ)⁻¹ (x − μₖˣ)),
//! with hₖ(x) ∝ πₖ N(x | μₖˣ, Σₖˣˣ). With x = ξ and y = ξ̇ this is Eq. 1 of Kim,
//! Gribovskaya & Billard (2010); with x = ẋ and y = ẍ it is the ball model of Eq. 10.
//!
//! Any split of the mixture's dimensions into inputs and outputs is allowed.
//! [`Gmr::predict_into`] is the allocation-free path for control loops (scratch lives in a
//! [`GmrWorkspace`]); [`Gmr::predict_batch`] maps a whole table. [`FixedGmr`] is the same
//! regression with compile-time dimensions for the 50 Hz loop and the timing controller.
//!
//! ```
//! use catchds_controller::learning::{Gmm, Gmr};
//! use nalgebra::{dmatrix, dvector};
//! // One Gaussian: GMR is the linear regression y = 1 + 0.5 (x − 2).
//! let g = Gmm { weights: vec![1.0], means: vec![dvector![2.0, 1.0]],
//!               covariances: vec![dmatrix![2.0, 1.0; 1.0, 3.0]], report: Default::default() };
//! let r = Gmr::new(&g, &[0], &[1]).unwrap();
//! assert!((r.predict(&[4.0])[0] - 2.0).abs() < 1e-12);
//! ```

use nalgebra::{DMatrix, SMatrix, SVector};

use crate::learning::{Gmm, Precomputed, log_sum_exp};

/// Largest number of components the fixed-size path supports.
pub const MAX_COMPONENTS: usize = 64;

/// Why a regression could not be built.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum GmrError {
    /// The input/output split is not a valid partition of the mixture's dimensions.
    #[error("bad input/output split {input:?} → {output:?} for a {dim}-D mixture: {reason}")]
    Split {
        /// Input indices.
        input: Vec<usize>,
        /// Output indices.
        output: Vec<usize>,
        /// Mixture dimension.
        dim: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// A component's input block is not positive definite.
    #[error("component {0}: input covariance block is not positive definite")]
    NotPositiveDefinite(usize),
    /// Dimensions do not match a fixed-size regression.
    #[error("dimension mismatch: expected {expected}, got {got}")]
    Dimension {
        /// Expected.
        expected: usize,
        /// Found.
        got: usize,
    },
    /// Too many components for the fixed-size path.
    #[error("{0} components; the fixed-size path supports at most {MAX_COMPONENTS}")]
    TooManyComponents(usize),
}

/// Scratch buffers of [`Gmr::predict_into`], made once by [`Gmr::workspace`].
#[derive(Debug, Clone)]
pub struct GmrWorkspace {
    diff: Vec<f64>,
    lp: Vec<f64>,
}

/// A Gaussian mixture regression with run-time dimensions.
#[derive(Debug, Clone)]
pub struct Gmr {
    input: Vec<usize>,
    output: Vec<usize>,
    gate: Precomputed,
    /// Regression matrices Aₖ = Σₖʸˣ (Σₖˣˣ)⁻¹, row-major `k × dout × din`.
    a: Vec<f64>,
    /// Offsets bₖ = μₖʸ − Aₖ μₖˣ, `k × dout`.
    b: Vec<f64>,
}

fn check_split(dim: usize, input: &[usize], output: &[usize]) -> Result<(), GmrError> {
    let err = |reason| GmrError::Split {
        input: input.to_vec(),
        output: output.to_vec(),
        dim,
        reason,
    };
    if input.is_empty() || output.is_empty() {
        return Err(err("inputs and outputs must both be non-empty"));
    }
    let mut seen = vec![false; dim];
    for &i in input.iter().chain(output) {
        if i >= dim {
            return Err(err("index out of range"));
        }
        if seen[i] {
            return Err(err("an index appears twice"));
        }
        seen[i] = true;
    }
    Ok(())
}

impl Gmr {
    /// Conditions `gmm` on the dimensions `input` to predict the dimensions `output`.
    pub fn new(gmm: &Gmm, input: &[usize], output: &[usize]) -> Result<Self, GmrError> {
        check_split(gmm.dim(), input, output)?;
        let (di, dout, k) = (input.len(), output.len(), gmm.k());
        let mut means_in = Vec::with_capacity(k);
        let mut covs_in = Vec::with_capacity(k);
        let mut a = Vec::with_capacity(k * dout * di);
        let mut b = Vec::with_capacity(k * dout);
        for c in 0..k {
            let s = &gmm.covariances[c];
            let m = &gmm.means[c];
            let sxx = DMatrix::from_fn(di, di, |r, q| s[(input[r], input[q])]);
            let syx = DMatrix::from_fn(dout, di, |r, q| s[(output[r], input[q])]);
            let chol = nalgebra::Cholesky::new(sxx.clone()).ok_or(GmrError::NotPositiveDefinite(c))?;
            // A = Syx Sxx⁻¹  ⇔  Aᵀ = Sxx⁻¹ Sxy.
            let at = chol.solve(&syx.transpose());
            let mx = nalgebra::DVector::from_fn(di, |r, _| m[input[r]]);
            for r in 0..dout {
                let mut off = m[output[r]];
                for q in 0..di {
                    a.push(at[(q, r)]);
                    off -= at[(q, r)] * mx[q];
                }
                b.push(off);
            }
            means_in.push(mx);
            covs_in.push(sxx);
        }
        let gate = Precomputed::new(&gmm.weights, &means_in, &covs_in)
            .map_err(|_| GmrError::NotPositiveDefinite(0))?;
        Ok(Self {
            input: input.to_vec(),
            output: output.to_vec(),
            gate,
            a,
            b,
        })
    }

    /// Input dimension.
    pub fn input_dim(&self) -> usize {
        self.input.len()
    }
    /// Output dimension.
    pub fn output_dim(&self) -> usize {
        self.output.len()
    }
    /// Number of components.
    pub fn k(&self) -> usize {
        self.gate.k
    }
    /// The regression matrix Aₖ (dout × din).
    pub fn regression_matrix(&self, k: usize) -> DMatrix<f64> {
        let (di, dout) = (self.input_dim(), self.output_dim());
        DMatrix::from_row_slice(dout, di, &self.a[k * dout * di..(k + 1) * dout * di])
    }
    /// The offset bₖ.
    pub fn offset(&self, k: usize) -> &[f64] {
        let dout = self.output_dim();
        &self.b[k * dout..(k + 1) * dout]
    }

    /// Scratch for [`Gmr::predict_into`].
    pub fn workspace(&self) -> GmrWorkspace {
        GmrWorkspace {
            diff: vec![0.0; self.input_dim()],
            lp: vec![0.0; self.k()],
        }
    }

    /// Mixing weights hₖ(x) into `ws.lp`, normalised.
    fn gate_into(&self, x: &[f64], ws: &mut GmrWorkspace) {
        self.gate.log_joint(x, &mut ws.diff, &mut ws.lp);
        let lse = log_sum_exp(&ws.lp);
        for v in ws.lp.iter_mut() {
            *v = (*v - lse).exp();
        }
    }

    /// The mixing weights hₖ(x).
    pub fn weights(&self, x: &[f64]) -> Vec<f64> {
        let mut ws = self.workspace();
        self.gate_into(x, &mut ws);
        ws.lp
    }

    /// E[y | x] into `out` (length `output_dim`), allocating nothing. `x` has `input_dim`
    /// entries in the order of the `input` indices.
    pub fn predict_into(&self, x: &[f64], ws: &mut GmrWorkspace, out: &mut [f64]) {
        let (di, dout) = (self.input_dim(), self.output_dim());
        debug_assert_eq!(x.len(), di);
        debug_assert_eq!(out.len(), dout);
        self.gate_into(x, ws);
        out.fill(0.0);
        for c in 0..self.k() {
            let h = ws.lp[c];
            if h < 1e-300 {
                continue;
            }
            let a = &self.a[c * dout * di..(c + 1) * dout * di];
            let b = &self.b[c * dout..(c + 1) * dout];
            for r in 0..dout {
                let row = &a[r * di..(r + 1) * di];
                let mut y = b[r];
                for q in 0..di {
                    y += row[q] * x[q];
                }
                out[r] += h * y;
            }
        }
    }

    /// E[y | x] (allocates; see [`Gmr::predict_into`] for the loop path).
    pub fn predict(&self, x: &[f64]) -> Vec<f64> {
        let mut ws = self.workspace();
        let mut out = vec![0.0; self.output_dim()];
        self.predict_into(x, &mut ws, &mut out);
        out
    }

    /// E[y | x] for every row of `xs` (each `input_dim` wide).
    pub fn predict_batch(&self, xs: &crate::learning::Table) -> crate::learning::Table {
        let dout = self.output_dim();
        let mut ws = self.workspace();
        let mut out = crate::learning::Table {
            d: dout,
            values: vec![0.0; xs.n() * dout],
        };
        for (x, o) in xs.rows().zip(out.values.chunks_exact_mut(dout)) {
            self.predict_into(x, &mut ws, o);
        }
        out
    }
}

#[derive(Debug, Clone)]
struct FixedComponent<const I: usize, const O: usize> {
    mean: SVector<f64, I>,
    /// L⁻¹ (lower triangular), full storage.
    prec: SMatrix<f64, I, I>,
    log_norm: f64,
    a: SMatrix<f64, O, I>,
    b: SVector<f64, O>,
}

/// [`Gmr`] with compile-time input (`I`) and output (`O`) dimensions: no heap, no scratch,
/// nalgebra's unrolled small-matrix kernels.
#[derive(Debug, Clone)]
pub struct FixedGmr<const I: usize, const O: usize> {
    comps: Vec<FixedComponent<I, O>>,
}

impl<const I: usize, const O: usize> FixedGmr<I, O> {
    /// Converts a run-time regression of matching dimensions.
    pub fn from_gmr(g: &Gmr) -> Result<Self, GmrError> {
        if g.input_dim() != I {
            return Err(GmrError::Dimension {
                expected: I,
                got: g.input_dim(),
            });
        }
        if g.output_dim() != O {
            return Err(GmrError::Dimension {
                expected: O,
                got: g.output_dim(),
            });
        }
        if g.k() > MAX_COMPONENTS {
            return Err(GmrError::TooManyComponents(g.k()));
        }
        let tl = crate::learning::tri_len(I);
        let comps = (0..g.k())
            .map(|c| {
                let mut prec = SMatrix::<f64, I, I>::zeros();
                let p = &g.gate.prec[c * tl..(c + 1) * tl];
                let mut idx = 0;
                for r in 0..I {
                    for q in 0..=r {
                        prec[(r, q)] = p[idx];
                        idx += 1;
                    }
                }
                FixedComponent {
                    mean: SVector::from_column_slice(&g.gate.means[c * I..(c + 1) * I]),
                    prec,
                    log_norm: g.gate.log_norm[c],
                    a: SMatrix::from_row_slice(&g.a[c * O * I..(c + 1) * O * I]),
                    b: SVector::from_column_slice(&g.b[c * O..(c + 1) * O]),
                }
            })
            .collect();
        Ok(Self { comps })
    }

    /// Number of components.
    pub fn k(&self) -> usize {
        self.comps.len()
    }

    /// E[y | x]; allocation-free.
    ///
    /// With one component this is the linear regression alone. Otherwise a component
    /// whose gate is below e⁻⁴⁰ (4 × 10⁻¹⁸) of the largest one is left out of
    /// the sum: its share is below f64 rounding, and most of a DS's components are that far
    /// from any one state, so this skips most of the output products and exponentials.
    #[inline]
    pub fn predict(&self, x: &SVector<f64, I>) -> SVector<f64, O> {
        // One component (the ball model's usual fit): the gate is 1, the regression linear.
        if let [only] = self.comps.as_slice() {
            return only.a * x + only.b;
        }
        let mut lp = [0.0f64; MAX_COMPONENTS];
        let mut max = f64::NEG_INFINITY;
        for (c, comp) in self.comps.iter().enumerate() {
            let v = comp.log_norm - 0.5 * whitened_norm_squared(&comp.prec, &(x - comp.mean));
            lp[c] = v;
            max = max.max(v);
        }
        let mut sum = 0.0;
        let mut out = SVector::<f64, O>::zeros();
        for (comp, &v) in self.comps.iter().zip(&lp) {
            let rel = v - max;
            // Written so that a NaN gate is kept (and propagates) rather than skipped.
            if rel < NEGLIGIBLE_LOG_GATE {
                continue;
            }
            let h = rel.exp();
            sum += h;
            out += (comp.a * x + comp.b) * h;
        }
        out / sum
    }
}

/// ‖L⁻¹ d‖² for the lower-triangular L⁻¹ of [`FixedComponent::prec`]: each row summed over
/// its lower triangle only, left to right, the order nalgebra's full product adds its
/// terms in, so the result is the same to the bit while the zeros above the diagonal (21
/// of 49 products in 7-D) are not multiplied.
#[inline]
fn whitened_norm_squared<const I: usize>(prec: &SMatrix<f64, I, I>, d: &SVector<f64, I>) -> f64 {
    let mut sum = 0.0;
    for r in 0..I {
        let mut w = prec[(r, 0)] * d[0];
        for q in 1..=r {
            w += prec[(r, q)] * d[q];
        }
        sum += w * w;
    }
    sum
}

/// Gates this far (in log) below the largest are left out of [`FixedGmr::predict`].
const NEGLIGIBLE_LOG_GATE: f64 = -40.0;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::learning::Table;
    use catchds_robot::rng::Rng;
    use nalgebra::{DVector, dmatrix, dvector};

    fn random_spd(d: usize, rng: &mut Rng) -> DMatrix<f64> {
        let m = DMatrix::from_fn(d, d, |_, _| rng.normal());
        &m * m.transpose() + DMatrix::identity(d, d) * 0.5
    }

    #[test]
    fn single_gaussian_is_the_linear_regression() {
        let mut rng = Rng::new(3);
        let s = random_spd(5, &mut rng);
        let mu = DVector::from_fn(5, |_, _| rng.normal());
        let g = Gmm {
            weights: vec![1.0],
            means: vec![mu.clone()],
            covariances: vec![s.clone()],
            report: Default::default(),
        };
        let input = [0, 3, 4];
        let output = [2, 1];
        let r = Gmr::new(&g, &input, &output).unwrap();
        let x = [0.3, -1.0, 2.0];
        // Reference: μy + Syx Sxx⁻¹ (x − μx) with an explicit inverse.
        let sxx = DMatrix::from_fn(3, 3, |a, b| s[(input[a], input[b])]);
        let syx = DMatrix::from_fn(2, 3, |a, b| s[(output[a], input[b])]);
        let dx = DVector::from_fn(3, |a, _| x[a] - mu[input[a]]);
        let y = DVector::from_fn(2, |a, _| mu[output[a]]) + syx * sxx.try_inverse().unwrap() * dx;
        let got = r.predict(&x);
        for a in 0..2 {
            assert!((got[a] - y[a]).abs() < 1e-10, "{got:?} vs {y}");
        }
    }

    #[test]
    fn far_apart_components_each_give_their_own_regression() {
        let g = Gmm {
            weights: vec![0.5, 0.5],
            means: vec![dvector![-10.0, 0.0], dvector![10.0, 5.0]],
            covariances: vec![dmatrix![1.0, 2.0; 2.0, 5.0], dmatrix![1.0, -1.0; -1.0, 2.0]],
            report: Default::default(),
        };
        let r = Gmr::new(&g, &[0], &[1]).unwrap();
        assert!((r.predict(&[-10.5])[0] - (-1.0)).abs() < 1e-9);
        assert!((r.predict(&[10.5])[0] - 4.5).abs() < 1e-9);
        let w = r.weights(&[0.0]);
        assert!((w[0] - 0.5).abs() < 1e-12 && (w[1] - 0.5).abs() < 1e-12);
    }

    #[test]
    fn fixed_batch_and_workspace_paths_agree() {
        let mut rng = Rng::new(9);
        let k = 6;
        let g = Gmm {
            weights: (0..k).map(|i| (i + 1) as f64 / 21.0).collect(),
            means: (0..k)
                .map(|_| DVector::from_fn(14, |_, _| rng.normal()))
                .collect(),
            covariances: (0..k).map(|_| random_spd(14, &mut rng)).collect(),
            report: Default::default(),
        };
        let input: Vec<usize> = (0..7).collect();
        let output: Vec<usize> = (7..14).collect();
        let r = Gmr::new(&g, &input, &output).unwrap();
        let f = FixedGmr::<7, 7>::from_gmr(&r).unwrap();
        let mut xs = Table::new(7);
        for _ in 0..20 {
            let row: Vec<f64> = (0..7).map(|_| rng.normal()).collect();
            xs.push(&row);
        }
        let batch = r.predict_batch(&xs);
        for (i, x) in xs.rows().enumerate() {
            let one = r.predict(x);
            let fx = f.predict(&SVector::<f64, 7>::from_column_slice(x));
            for j in 0..7 {
                assert!((one[j] - batch.row(i)[j]).abs() < 1e-12);
                assert!(
                    (one[j] - fx[j]).abs() < 1e-9 * (1.0 + one[j].abs()),
                    "{one:?} {fx}"
                );
            }
        }
        assert!(matches!(
            FixedGmr::<6, 7>::from_gmr(&r),
            Err(GmrError::Dimension { .. })
        ));
    }

    #[test]
    fn the_fixed_path_skips_only_what_rounding_would_lose() {
        // Two far-apart components: at a point near one, the other's gate is e^-1250.
        let g = Gmm {
            weights: vec![0.3, 0.7],
            means: vec![dvector![0.0, 0.0, 1.0], dvector![50.0, 50.0, -2.0]],
            covariances: vec![
                dmatrix![1.0, 0.2, 0.5; 0.2, 1.0, 0.1; 0.5, 0.1, 2.0],
                dmatrix![2.0, 0.0, -0.4; 0.0, 2.0, 0.3; -0.4, 0.3, 1.0],
            ],
            report: Default::default(),
        };
        let r = Gmr::new(&g, &[0, 1], &[2]).unwrap();
        let f = FixedGmr::<2, 1>::from_gmr(&r).unwrap();
        for x in [[0.3, -0.2], [49.0, 51.0], [25.0, 25.0], [24.9, 25.2]] {
            let want = r.predict(&x)[0];
            let got = f.predict(&SVector::<f64, 2>::from(x))[0];
            assert!(
                (want - got).abs() < 1e-12 * (1.0 + want.abs()),
                "{x:?}: {got} vs {want}"
            );
        }
        // Near the first component the result is its regression alone: 1 + Σyx Σxx⁻¹ x.
        let one = Gmm {
            weights: vec![1.0],
            means: vec![g.means[0].clone()],
            covariances: vec![g.covariances[0].clone()],
            report: Default::default(),
        };
        let single = FixedGmr::<2, 1>::from_gmr(&Gmr::new(&one, &[0, 1], &[2]).unwrap()).unwrap();
        let x = SVector::<f64, 2>::new(0.3, -0.2);
        assert_eq!(single.k(), 1);
        assert!((single.predict(&x)[0] - f.predict(&x)[0]).abs() < 1e-12);
        // A non-finite input gives a non-finite output on both paths, never a silent number.
        let nan = SVector::<f64, 2>::new(f64::NAN, 0.0);
        assert!(!f.predict(&nan)[0].is_finite());
        assert!(!single.predict(&nan)[0].is_finite());
    }

    #[test]
    fn the_triangular_gate_sum_is_the_full_products_to_the_bit() {
        // The gate's quadratic form skips the zeros above L⁻¹'s diagonal; it must add the
        // remaining terms in nalgebra's order, or the demo's trials would change.
        let mut rng = Rng::new(11);
        for _ in 0..200 {
            let prec = SMatrix::<f64, 7, 7>::from_fn(|r, q| if q <= r { rng.normal() } else { 0.0 });
            let d = SVector::<f64, 7>::from_fn(|_, _| 3.0 * rng.normal());
            let want = (prec * d).norm_squared();
            assert_eq!(whitened_norm_squared(&prec, &d).to_bits(), want.to_bits());
        }
    }

    #[test]
    fn bad_splits_are_refused() {
        let g = Gmm {
            weights: vec![1.0],
            means: vec![dvector![0.0, 0.0]],
            covariances: vec![DMatrix::identity(2, 2)],
            report: Default::default(),
        };
        assert!(Gmr::new(&g, &[0], &[0]).is_err());
        assert!(Gmr::new(&g, &[0], &[2]).is_err());
        assert!(Gmr::new(&g, &[], &[1]).is_err());
    }
}
