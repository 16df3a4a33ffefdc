//! The iCub right arm as data (issue 4): not built yet.
