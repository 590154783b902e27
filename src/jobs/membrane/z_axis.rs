//! One z axis for the profiles of every source of a `membrane.analyze` job. A source's
//! profiles are in its own frame (`profile_frame`: FS, from the bilayer centre; SP, from the
//! silica's centre of mass). When a plot overlays both, each FS source is moved so that its
//! bilayer centre sits at the first SP source's mean bilayer centre, as the thesis aligns its
//! FS and SP profiles (Figs 3.12, 3.14); SP sources are never moved.

use membrane::profile_frame::{ProfileFrame, ProfileOrigin};

use super::analyze::SourceResults;

pub struct ZAxis {
    /// Per source (index into the results): what its profiles' z is moved by, nm.
    shift_nm: Vec<f64>,
    /// Per source: its bilayer centre's z on this axis, nm (for the bilayer-centred pressure
    /// profiles).
    bilayer_centre_nm: Vec<f64>,
    label: String,
}

impl ZAxis {
    pub fn of(results: &[SourceResults]) -> Self {
        fn frame(r: &SourceResults) -> &ProfileFrame {
            &r.observed.profile_frame
        }
        let supported = results
            .iter()
            .find(|r| frame(r).origin == ProfileOrigin::SubstrateCentre);
        let aligned_centre_nm = supported.map(|r| frame(r).bilayer_centre_z_nm.mean);
        let mixed = supported.is_some()
            && results
                .iter()
                .any(|r| frame(r).origin == ProfileOrigin::BilayerCentre);
        let shift_nm: Vec<f64> = results
            .iter()
            .map(|r| match (frame(r).origin, aligned_centre_nm) {
                (ProfileOrigin::BilayerCentre, Some(centre)) => centre,
                _ => 0.0,
            })
            .collect();
        let bilayer_centre_nm = results
            .iter()
            .zip(&shift_nm)
            .map(|(r, shift)| frame(r).bilayer_centre_z_nm.mean + shift)
            .collect();
        let label = match (supported, mixed) {
            (None, _) => ProfileOrigin::BilayerCentre.describe().to_string(),
            (Some(_), false) => ProfileOrigin::SubstrateCentre.describe().to_string(),
            (Some(first), true) => format!(
                "{} (FS sources: bilayer centre at {}'s)",
                ProfileOrigin::SubstrateCentre.describe(),
                first.label
            ),
        };
        Self {
            shift_nm,
            bilayer_centre_nm,
            label: format!("{label} / nm"),
        }
    }

    /// A z of source `k`'s profiles on this axis.
    pub fn place(&self, k: usize, z_nm: f64) -> f64 {
        z_nm + self.shift_nm[k]
    }

    /// A z from source `k`'s bilayer centre on this axis.
    pub fn place_from_centre(&self, k: usize, z_nm: f64) -> f64 {
        z_nm + self.bilayer_centre_nm[k]
    }

    /// The axis label, with its unit.
    pub fn label(&self) -> &str {
        &self.label
    }
}
