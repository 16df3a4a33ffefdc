//! (issue 4) hand: not built yet.
