//! (issue 4) reach: not built yet.
