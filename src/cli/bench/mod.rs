//! `catchds bench …` that have no other home: DS learning on LASA and EM speed
//! ([`learning`]), the DMP step ([`dmp`]), ball prediction ([`ball`]) and `catchds yarp` on
//! a YARP test robot ([`yarp`]). `bench ik`, `bench timing` and `bench physics` live with
//! `kin`, `repro` and `physics`.

pub mod ball;
pub mod dmp;
pub mod learning;
pub mod yarp;
