//! A learned autonomous dynamical system ξ̇ = f(ξ) (Eq. 1 of Kim, Gribovskaya & Billard
//! 2010): a joint mixture over [ξ; ξ̇] conditioned by GMR on ξ. Written as a mixture of
//! linear systems, f(ξ) = Σₖ hₖ(ξ) (Aₖ ξ + bₖ) with Aₖ = Σₖ^{ξ̇ξ} (Σₖ^{ξξ})⁻¹ and
//! bₖ = μₖ^{ξ̇} − Aₖ μₖ^{ξ}.
//!
//! A model is *certified stable* at the attractor ξ* (SEDS, Khansari-Zadeh & Billard 2011,
//! Theorem 1) when every Aₖ + Aₖᵀ is negative definite and every bₖ = −Aₖ ξ*: then
//! V(ξ) = ‖ξ − ξ*‖² decreases along every trajectory, V̇ = Σₖ hₖ (ξ − ξ*)ᵀ(Aₖ + Aₖᵀ)(ξ − ξ*)
//! < 0 for ξ ≠ ξ*, so every motion converges to ξ*. [`Ds::stability_certificate`] checks
//! these conditions numerically; it runs after training and on every load.

use nalgebra::{DMatrix, SymmetricEigen};
use serde::{Deserialize, Serialize};

use crate::learning::Gmm;
use crate::learning::{Gmr, GmrError, GmrWorkspace};

/// How a DS was learned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Stable estimator of dynamical systems: every component certified (see module docs).
    Seds,
    /// Unconstrained GMR of an EM-fitted mixture: accurate near the data, no guarantee.
    Gmr,
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "seds" => Ok(Self::Seds),
            "gmr" => Ok(Self::Gmr),
            _ => Err(format!("unknown method {s:?}: use seds or gmr")),
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Seds => "seds",
            Self::Gmr => "gmr",
        })
    }
}

/// Why a DS is not certified stable.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum StabilityError {
    /// The symmetric part of some Aₖ is not negative definite.
    #[error(
        "component {component}: the symmetric part of A has eigenvalue {eigenvalue:+.3e} ≥ −{margin:.1e}, so the DS may diverge there"
    )]
    NotContracting {
        /// Component.
        component: usize,
        /// Largest eigenvalue of (Aₖ + Aₖᵀ)/2.
        eigenvalue: f64,
        /// Required margin.
        margin: f64,
    },
    /// Some bₖ does not vanish at the attractor.
    #[error(
        "component {component}: b + A ξ* = {residual:.3e} (relative), so ξ* is not an equilibrium of that component"
    )]
    OffsetMismatch {
        /// Component.
        component: usize,
        /// ‖bₖ + Aₖ ξ*‖ relative to ‖Aₖ‖‖ξ*‖ + 1.
        residual: f64,
    },
}

/// What the certificate found: per component, the largest eigenvalue of (Aₖ + Aₖᵀ)/2 and
/// the relative residual ‖bₖ + Aₖ ξ*‖.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Certificate {
    /// max eig((Aₖ + Aₖᵀ)/2), all negative.
    pub max_sym_eigenvalue: Vec<f64>,
    /// Relative ‖bₖ + Aₖ ξ*‖, all ≈ 0.
    pub offset_residual: Vec<f64>,
}

/// Relative tolerance of the offset condition bₖ = −Aₖ ξ*.
pub const OFFSET_TOL: f64 = 1e-7;

/// A dynamical system ξ̇ = f(ξ) learned from demonstrations.
#[derive(Debug, Clone)]
pub struct Ds {
    /// How it was learned.
    pub method: Method,
    /// Joint mixture over [ξ; ξ̇] (dimension 2·dim).
    pub gmm: Gmm,
    /// Attractor ξ* (the common end point of the demonstrations).
    pub attractor: Vec<f64>,
    /// Names of the state dimensions.
    pub columns: Vec<String>,
    gmr: Gmr,
}

impl Ds {
    /// Builds the DS from its mixture; `gmm` has dimension `2 · attractor.len()`.
    pub fn new(
        method: Method,
        gmm: Gmm,
        attractor: Vec<f64>,
        columns: Vec<String>,
    ) -> Result<Self, GmrError> {
        let d = attractor.len();
        if gmm.dim() != 2 * d {
            return Err(GmrError::Dimension {
                expected: 2 * d,
                got: gmm.dim(),
            });
        }
        let input: Vec<usize> = (0..d).collect();
        let output: Vec<usize> = (d..2 * d).collect();
        let gmr = Gmr::new(&gmm, &input, &output)?;
        Ok(Self {
            method,
            gmm,
            attractor,
            columns,
            gmr,
        })
    }

    /// State dimension.
    pub fn dim(&self) -> usize {
        self.attractor.len()
    }
    /// Number of components.
    pub fn k(&self) -> usize {
        self.gmm.k()
    }
    /// The regression behind f.
    pub fn gmr(&self) -> &Gmr {
        &self.gmr
    }

    /// Scratch for [`Ds::velocity_into`].
    pub fn workspace(&self) -> GmrWorkspace {
        self.gmr.workspace()
    }
    /// f(ξ) into `out`, allocation-free.
    pub fn velocity_into(&self, x: &[f64], ws: &mut GmrWorkspace, out: &mut [f64]) {
        self.gmr.predict_into(x, ws, out);
    }
    /// f(ξ).
    pub fn velocity(&self, x: &[f64]) -> Vec<f64> {
        self.gmr.predict(x)
    }

    /// Evaluates the stability conditions (see the module docs) without judging them.
    pub fn certificate(&self) -> Certificate {
        let d = self.dim();
        let xs = nalgebra::DVector::from_column_slice(&self.attractor);
        let mut max_sym_eigenvalue = Vec::with_capacity(self.k());
        let mut offset_residual = Vec::with_capacity(self.k());
        for c in 0..self.k() {
            let a = self.gmr.regression_matrix(c);
            let sym = (&a + a.transpose()) * 0.5;
            let eig = SymmetricEigen::new(sym).eigenvalues.max();
            max_sym_eigenvalue.push(eig);
            let b = nalgebra::DVector::from_column_slice(self.gmr.offset(c));
            let r = (&b + &a * &xs).norm() / (a.norm() * xs.norm() + b.norm() + 1.0);
            offset_residual.push(r);
            debug_assert_eq!(a.nrows(), d);
        }
        Certificate {
            max_sym_eigenvalue,
            offset_residual,
        }
    }

    /// Checks that every component is contracting (eigenvalues of the symmetric part below
    /// −`margin`) and has its equilibrium at the attractor.
    pub fn stability_certificate(&self, margin: f64) -> Result<Certificate, StabilityError> {
        let cert = self.certificate();
        for (c, &e) in cert.max_sym_eigenvalue.iter().enumerate() {
            if !(e < -margin) {
                return Err(StabilityError::NotContracting {
                    component: c,
                    eigenvalue: e,
                    margin,
                });
            }
        }
        for (c, &r) in cert.offset_residual.iter().enumerate() {
            if !(r <= OFFSET_TOL) {
                return Err(StabilityError::OffsetMismatch {
                    component: c,
                    residual: r,
                });
            }
        }
        Ok(cert)
    }

    /// The linear systems (Aₖ, bₖ) of the components.
    pub fn linear_parts(&self) -> Vec<(DMatrix<f64>, Vec<f64>)> {
        (0..self.k())
            .map(|c| (self.gmr.regression_matrix(c), self.gmr.offset(c).to_vec()))
            .collect()
    }
}

/// Explicit-Euler rollout of ξ̇ = f(ξ) from `x0`: `steps + 1` states, `dt` apart.
pub fn rollout(ds: &Ds, x0: &[f64], dt: f64, steps: usize) -> crate::learning::Table {
    let d = ds.dim();
    let mut out = crate::learning::Table {
        d,
        values: Vec::with_capacity((steps + 1) * d),
    };
    let mut ws = ds.workspace();
    let mut x = x0.to_vec();
    let mut v = vec![0.0; d];
    out.push(&x);
    for _ in 0..steps {
        ds.velocity_into(&x, &mut ws, &mut v);
        for j in 0..d {
            x[j] += dt * v[j];
        }
        out.push(&x);
    }
    out
}
