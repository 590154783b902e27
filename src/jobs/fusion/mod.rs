//! The fusion-theory job kinds: thin adapters from validated specs to `engine/fusion` and from
//! its results to artifacts (results.json, CSV, SVG).

mod curve;
mod fit;
mod predict;
mod presets;
mod spec;
mod sweep;

use crate::jobs::kind::{ArtifactDoc, JobKind, Preset, always, only};

pub fn kinds() -> Vec<JobKind> {
    vec![
        JobKind {
            name: "fusion.curve",
            description: "Model curves of a fusion law (spheres even/uneven, volume loss; cylinders with volume loss and length contraction) for given tau and t0.",
            validate: curve::validate,
            run: curve::run,
            schema: || crate::jobs::spec::schema_with_kind::<curve::CurveSpec>("fusion.curve"),
            artifacts: FUSION_CURVE_ARTIFACTS,
        },
        JobKind {
            name: "fusion.fit",
            description: "Least-squares fit of tau and t0 (with standard errors) to contact-angle series, after (a0, lambda_a) and (b0, lambda_b) from volume and length data.",
            validate: fit::validate,
            run: fit::run,
            schema: || crate::jobs::spec::schema_with_kind::<fit::FitSpec>("fusion.fit"),
            artifacts: FUSION_FIT_ARTIFACTS,
        },
        JobKind {
            name: "fusion.predict",
            description: "Calibration of the CPD time unit (T1, T2 by Eqs 2.29-2.32 or the six steps of 2.5.4) and the predicted contour timeline of an experiment.",
            validate: predict::validate,
            run: predict::run,
            schema: || {
                crate::jobs::spec::schema_with_kind::<predict::PredictSpec>("fusion.predict")
            },
            artifacts: FUSION_PREDICT_ARTIFACTS,
        },
        JobKind {
            name: "fusion.sweep",
            description: "Effective fusion time ratio tau*/tau over a grid of a0 x lambda_a tau (spheres) or b0 x lambda_b tau_c (cylinders), as a heat map; checkpoints per row.",
            validate: sweep::validate,
            run: sweep::run,
            schema: || crate::jobs::spec::schema_with_kind::<sweep::SweepSpec>("fusion.sweep"),
            artifacts: FUSION_SWEEP_ARTIFACTS,
        },
    ]
}

pub fn presets() -> Vec<Preset> {
    presets::presets()
}

/// What `fusion.curve` writes.
const FUSION_CURVE_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("curve.svg"),
    always("radius.svg"),
    always("curve.csv"),
];

/// What `fusion.fit` writes.
const FUSION_FIT_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("fit.svg"),
    always("fit_data.csv"),
    always("fit_curve.csv"),
    always("radius.svg"),
    only("volume.svg", "with volume_data"),
    only("volume.csv", "with volume_data"),
    only("length.svg", "with length_data"),
    only("length.csv", "with length_data"),
];

/// What `fusion.predict` writes.
const FUSION_PREDICT_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("predicted_curve.svg"),
    always("predicted_curve.csv"),
    always("contours.svg"),
    always("contours.csv"),
    always("timeline.csv"),
    only("time_unit_fit.svg", "with t1_fit"),
    only("time_unit_fit.csv", "with t1_fit"),
];

/// What `fusion.sweep` writes.
const FUSION_SWEEP_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("sweep.svg"),
    always("sweep.csv"),
];
