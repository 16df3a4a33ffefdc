//! catchds-physics: the Rapier world (iCub arm, hand, ball and the paper's three scenes) and
//! the physics service. Not built yet: this crate holds its place in the workspace (issue 5).
