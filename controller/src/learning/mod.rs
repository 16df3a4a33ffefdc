//! Learning a stable DS from demonstrations (the paper's Section II): demonstrations and
//! their velocities ([`Demos`], [`Table`]), the Gaussian mixture by EM ([`Gmm`]), GMR and the
//! DS ξ̇ = f(ξ) it gives (Eq. 1; [`Gmr`], [`Ds`]), SEDS's constrained fit that makes it
//! globally asymptotically stable ([`fit`], [`SedsParams`]), reproduction metrics, and the
//! synthetic catching demonstrations of ξ = [x; o; ρ] ([`generate`]).

mod data;
mod demos;
mod ds;
mod gmm;
mod gmr;
mod metrics;
mod seds;

pub use data::*;
pub use demos::*;
pub use ds::*;
pub use gmm::*;
pub use gmr::*;
pub use metrics::*;
pub use seds::*;
