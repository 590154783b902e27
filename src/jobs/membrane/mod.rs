//! The membrane analysis kind: `membrane.analyze`, every Chapter 3 observable of `engine/membrane`
//! from the trajectories of finished md.run jobs or uploaded trajectories of other engines,
//! overlaid in thesis-style plots.

pub(crate) mod analyze;
pub(crate) mod observables;
mod pass_checkpoint;
pub(crate) mod plots;
mod pressure;
mod source;
mod z_axis;

use crate::jobs::kind::{ArtifactDoc, JobKind, always, only};

pub fn kinds() -> Vec<JobKind> {
    vec![JobKind {
        name: "membrane.analyze",
        description: "Membrane observables of thesis chapter 3 from the trajectories of finished md.run jobs or uploaded DCD/XTC/TRR trajectories (every atom, or a selection: what needs atoms it lacks is skipped): density profiles, P-P thickness and area per lipid, S_CD per carbon, P z fluctuations, the P-water RDF with shell counts, lateral MSD and D per leaflet, the water dipole profile, the P-N angle profile; optionally water layers (residency, lateral D per layer) and bulk water D with the Yeh-Hummer correction; several sources overlay in one plot, the thesis's FS values beside the measured ones.",
        validate: analyze::validate,
        run: analyze::run,
        schema: || crate::jobs::spec::schema_with_kind::<analyze::AnalyzeSpec>("membrane.analyze"),
        artifacts: MEMBRANE_ANALYZE_ARTIFACTS,
    }]
}

/// When the observables a trajectory of a selection may lack are written (the summary's
/// `skipped` names what was not computed).
const NEEDS_ATOMS: &str = "when a source stores their atoms";

/// When the substrate observables are written.
const SUBSTRATE: &str = "when a structure has silica (Si, or O outside water and lipids)";

/// When the pressure-profile overlays are written.
const PRESSURE: &str = "when a source is an md.run with pressure_profile";

/// What `membrane.analyze` writes.
const MEMBRANE_ANALYZE_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("thesis_comparison.csv"),
    always("density.svg"),
    always("density.csv"),
    always("thickness.svg"),
    always("leaflet_heights.svg"),
    always("thickness.csv"),
    only("order.svg", NEEDS_ATOMS),
    only("order.csv", NEEDS_ATOMS),
    always("fluctuations.svg"),
    always("fluctuations.csv"),
    only("rdf.svg", NEEDS_ATOMS),
    only("rdf.csv", NEEDS_ATOMS),
    always("msd.svg"),
    always("msd.csv"),
    only("dipole.svg", NEEDS_ATOMS),
    only("dipole.csv", NEEDS_ATOMS),
    only("pn_angle.svg", NEEDS_ATOMS),
    only("pn_angle.csv", NEEDS_ATOMS),
    only("water_residency.svg", "with water_layers"),
    only("water_layer_msd.svg", "with water_layers"),
    only("water_layers.csv", "with water_layers"),
    only("water_diffusion.svg", "with water_diffusion"),
    only("water_diffusion.csv", "with water_diffusion"),
    only("silica_separation.svg", SUBSTRATE),
    only("trapped_waters.svg", SUBSTRATE),
    only("substrate.csv", SUBSTRATE),
    only("pressure_profile.svg", PRESSURE),
    only("pressure_profile.csv", PRESSURE),
    only("surface_tension_running.svg", PRESSURE),
    only("surface_tension_series.svg", PRESSURE),
];
