//! (issue 4) ik: not built yet.
