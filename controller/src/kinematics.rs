//! (issue 4) kinematics: not built yet.
