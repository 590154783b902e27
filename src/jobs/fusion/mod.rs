use crate::jobs::kind::{JobKind, Preset};

pub fn kinds() -> Vec<JobKind> {
    Vec::new()
}

pub fn presets() -> Vec<Preset> {
    Vec::new()
}
