//! Shape analysis (being written).
