//! The arm's side of a catch: damped-least-squares IK for palm position and direction
//! ([`IkSolver`]) on the robot's kinematics, and the reachable workspace ([`ReachModel`]) the
//! catch points are chosen in.

mod ik;
mod reach;

pub use ik::*;
pub use reach::*;
