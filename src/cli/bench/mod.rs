//! `catchds bench …` that have no other home: DS learning on LASA and EM speed
//! ([`learning`]), the DMP step ([`dmp`]), the timing controller's step ([`timing`]), ball
//! prediction ([`ball`]) and `catchds yarp` on a YARP test robot ([`yarp`]). `bench ik` and
//! `bench physics` live with `kin` and `physics`.

pub mod ball;
pub mod dmp;
pub mod learning;
pub mod timing;
pub mod yarp;
