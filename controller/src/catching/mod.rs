//! The catch (the paper's Section IV and Algorithm 1): choosing the catch point and its time
//! from the predicted path ([`CatchPlanner`]), and the catcher that runs prediction, planning,
//! the timed DS, the IK and the hand every 20 ms ([`Catcher`]).

mod catcher;
mod catchpoint;

pub use catcher::*;
pub use catchpoint::*;
