//! Arriving on time (the paper's Section III): the velocity multiplier λ, the predicted
//! duration T̂ and the PD law that drives it to the wanted T (Eq. 2–6; [`TimingController`],
//! [`TimedDs`]), and the same controller on a DMP through τ̃ = λτ (Eq. 7–9; [`Dmp`]).

mod controller;
mod dmp;

pub use controller::*;
pub use dmp::*;
