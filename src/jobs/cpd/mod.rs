//! The CPD job kinds: `cpd.aggregate` (build and equilibrate one aggregate), `cpd.fusion`
//! (two aggregates fusing, with the shape analysis and the τ, t0 fit), `cpd.tube` (the wall
//! of a tube of many aggregates fusing, Fig. 2.16), `cpd.export` (a fusion scene as a LAMMPS
//! deck) and `cpd.analyze` (cpd.fusion's analysis and fit of an uploaded trajectory, such as
//! the dump of that deck).

mod aggregate;
mod analyze;
mod cache;
mod export;
mod external;
mod fusion;
mod resume;
mod spec;
mod state;
mod stepping;
mod trajectory;
mod tube;

use crate::jobs::kind::{ArtifactDoc, JobKind, Preset, always, only};
use serde_json::json;

pub fn kinds() -> Vec<JobKind> {
    vec![
        JobKind {
            name: "cpd.aggregate",
            description: "Builds a spherical aggregate of N cells (10 CPs each, Table 2.1 potentials) and equilibrates it by Langevin dynamics (overdamped, Eq. 2.2, or inertial), reporting its radius, Rg and density.",
            validate: aggregate::validate,
            run: aggregate::run,
            schema: || {
                crate::jobs::spec::schema_with_kind::<aggregate::AggregateSpec>("cpd.aggregate")
            },
            artifacts: CPD_AGGREGATE_ARTIFACTS,
        },
        JobKind {
            name: "cpd.fusion",
            description: "CPD fusion of two spheres or two periodic cylinders one CP diameter apart: contact angles, radii, neck, volume and mixing per frame, and the fitted tau and t0.",
            validate: fusion::validate,
            run: fusion::run,
            schema: || crate::jobs::spec::schema_with_kind::<fusion::FusionSpec>("cpd.fusion"),
            artifacts: CPD_FUSION_ARTIFACTS,
        },
        JobKind {
            name: "cpd.tube",
            description: "CPD fusion of a tube wall built from many aggregates (Fig. 2.16): rings of spheres stacked in layers, or a ring of periodic cylinders; inner and outer radius, roundness and neck fill per frame, cross-section snapshots.",
            validate: tube::validate,
            run: tube::run,
            schema: || crate::jobs::spec::schema_with_kind::<tube::TubeSpec>("cpd.tube"),
            artifacts: CPD_TUBE_ARTIFACTS,
        },
        JobKind {
            name: "cpd.export",
            description: "The LAMMPS deck of the scene a cpd.fusion spec names: data file, analytic bond table and input script (lj/expand, table bonds, fix brownian — or fix nve + fix langevin for inertial dynamics — with the fusion's seed, a dump every frame), with a README of what carries over exactly and what differs.",
            validate: export::validate,
            run: export::run,
            schema: || crate::jobs::spec::schema_with_kind::<fusion::FusionSpec>("cpd.export"),
            artifacts: CPD_EXPORT_ARTIFACTS,
        },
        JobKind {
            name: "cpd.analyze",
            description: "cpd.fusion's shape analysis and tau, t0 fit of an uploaded trajectory of CPD particles with cell labels (a LAMMPS text dump, such as the cpd.export deck's, or extended XYZ): contact angles, radii, neck, volume, mixing and intercellular energy per frame.",
            validate: analyze::validate,
            run: analyze::run,
            schema: || crate::jobs::spec::schema_with_kind::<analyze::AnalyzeSpec>("cpd.analyze"),
            artifacts: CPD_ANALYZE_ARTIFACTS,
        },
    ]
}

pub fn presets() -> Vec<Preset> {
    vec![
        Preset::new(
            "cpd-aggregate-500",
            "The thesis's 500-cell spherical aggregate (R0 = 10.2 in section 2.4.2), equilibrated for 50 T (500,000 steps of 1e-4).",
            json!({"kind": "cpd.aggregate", "cells": 500, "seed": 1, "equilibration_time": 50.0, "record_interval": 2.0}),
        ),
        Preset::new(
            "cpd-aggregate-cylinder-1535",
            "The thesis's single cylinder: 1,535 cells, periodic length 41.4 along z (R0 = 10.2, L about 4 R0 in section 2.5), equilibrated for 50 T; R0 from the transaxial cross section.",
            json!({"kind": "cpd.aggregate", "geometry": "cylinders", "cells": 1535, "length": 41.4, "seed": 1, "equilibration_time": 50.0, "record_interval": 2.0}),
        ),
        Preset::new(
            "cpd-aggregate-small",
            "A 60-cell aggregate equilibrated for 2 T: finishes in seconds.",
            json!({"kind": "cpd.aggregate", "cells": 60, "seed": 1, "equilibration_time": 2.0, "record_interval": 0.25}),
        ),
        Preset::new(
            "cpd-spheres-S1",
            "S1 at the thesis's full length: two 500-cell spheres one CP diameter apart, 35 million steps (3500 T) after 50 T of equilibration each; frames every 25 T.",
            json!({"kind": "cpd.fusion", "geometry": "spheres", "cells": [500, 500], "seed": 1, "equilibration_time": 50.0, "time": 3500.0, "frame_interval": 25.0}),
        ),
        Preset::new(
            "cpd-spheres-S2",
            "S2 (Table 2.3): uneven spheres R10 = 15.9, R20 = 9.4 (b = 1.7): 2090 and 430 cells at this engine's density (500 cells equilibrate to R0 = 9.87 here; the thesis's R0 = 10.2 would give 1900 and 390), 50 million steps (5000 T).",
            json!({"kind": "cpd.fusion", "geometry": "spheres", "cells": [2090, 430], "seed": 1, "equilibration_time": 50.0, "time": 5000.0, "frame_interval": 25.0}),
        ),
        Preset::new(
            "cpd-spheres-b3",
            "A very uneven pair, b = 3: R10 = 28.2 and S2's R20 = 9.4, 11670 and 430 cells at this engine's density, 5000 T.",
            json!({"kind": "cpd.fusion", "geometry": "spheres", "cells": [11670, 430], "seed": 1, "equilibration_time": 50.0, "time": 5000.0, "frame_interval": 25.0}),
        ),
        Preset::new(
            "cpd-cylinders-S2",
            "S2 (Table 2.5): two cylinders of 1,535 cells each (R0 = 10.2 in the thesis), periodic length 41.4 (about 4 R0) along z, 3000 T.",
            json!({"kind": "cpd.fusion", "geometry": "cylinders", "cells": [1535, 1535], "length": 41.4, "seed": 1, "equilibration_time": 50.0, "time": 3000.0, "frame_interval": 25.0}),
        ),
        Preset::new(
            "cpd-export-spheres-S1",
            "S1 as a LAMMPS deck: the two 500-cell spheres of cpd-spheres-S1 (equilibrated here, 50 T each), the data file, bond table and input script for its 3500 T with a dump every 25 T.",
            json!({"kind": "cpd.export", "geometry": "spheres", "cells": [500, 500], "seed": 1, "equilibration_time": 50.0, "time": 3500.0, "frame_interval": 25.0}),
        ),
        Preset::new(
            "cpd-spheres-S1-small",
            "A small even pair (2 x 20 cells, R0 about 3.5) that finishes in about a minute: 1 T of equilibration, 16 T of fusion (160,000 steps of 1e-4), frames every T, with the tau and t0 fit.",
            json!({"kind": "cpd.fusion", "geometry": "spheres", "cells": [20, 20], "seed": 1, "equilibration_time": 1.0, "time": 16.0, "frame_interval": 1.0}),
        ),
        Preset::new(
            "cpd-spheres-S2-small",
            "A small uneven pair, 60 and 12 cells (radius ratio about 1.7 as in S2), 1 T of equilibration and 16 T of fusion.",
            json!({"kind": "cpd.fusion", "geometry": "spheres", "cells": [60, 12], "seed": 1, "equilibration_time": 1.0, "time": 16.0, "frame_interval": 1.0}),
        ),
        Preset::new(
            "cpd-spheres-b3-small",
            "A small very uneven pair, 540 and 20 cells (b = 3.0), 2 T of equilibration and 8 T of fusion: about a minute.",
            json!({"kind": "cpd.fusion", "geometry": "spheres", "cells": [540, 20], "seed": 1, "equilibration_time": 2.0, "time": 8.0, "frame_interval": 0.5}),
        ),
        Preset::new(
            "cpd-tube-spheres",
            "Fig. 2.16 (top): a tube wall of 2 stacked rings of 10 spheres of 500 cells (10,000 cells), fused for 620 T as in the thesis's snapshot.",
            json!({"kind": "cpd.tube", "geometry": "spheres", "cells": 500, "ring": 10, "layers": 2, "seed": 1, "equilibration_time": 50.0, "time": 620.0, "frame_interval": 10.0}),
        ),
        Preset::new(
            "cpd-tube-cylinders",
            "Fig. 2.16 (bottom): a tube wall of 10 parallel cylinders of R = 10.2, periodic length 41.4 along the tube axis, fused for 620 T.",
            json!({"kind": "cpd.tube", "geometry": "cylinders", "radius": 10.2, "length": 41.4, "ring": 10, "seed": 1, "equilibration_time": 50.0, "time": 620.0, "frame_interval": 10.0}),
        ),
        Preset::new(
            "cpd-tube-20000",
            "The 20,000-cell tube of the large-system check (200,000 CPs): 2 rings of 10 spheres of 1,000 cells; 1 T of fusion after 5 T of equilibration (long runs: raise time).",
            json!({"kind": "cpd.tube", "geometry": "spheres", "cells": 1000, "ring": 10, "layers": 2, "seed": 1, "equilibration_time": 5.0, "time": 1.0, "frame_interval": 0.25}),
        ),
        Preset::new(
            "cpd-tube-spheres-small",
            "A small tube wall: 2 rings of 6 spheres of 20 cells, 1 T of equilibration and 8 T of fusion.",
            json!({"kind": "cpd.tube", "geometry": "spheres", "cells": 20, "ring": 6, "layers": 2, "seed": 1, "equilibration_time": 1.0, "time": 8.0, "frame_interval": 0.5}),
        ),
        Preset::new(
            "cpd-tube-cylinders-small",
            "A small tube wall: a ring of 5 cylinders of R = 3, periodic length 8, 1 T of equilibration and 8 T of fusion.",
            json!({"kind": "cpd.tube", "geometry": "cylinders", "radius": 3.0, "length": 8.0, "ring": 5, "seed": 1, "equilibration_time": 1.0, "time": 8.0, "frame_interval": 0.5}),
        ),
        Preset::new(
            "cpd-cylinders-S2-small",
            "Two small cylinders (R = 3, periodic length 8 along z): 1 T of equilibration, 12 T of fusion.",
            json!({"kind": "cpd.fusion", "geometry": "cylinders", "radius": 3.0, "length": 8.0, "seed": 1, "equilibration_time": 1.0, "time": 12.0, "frame_interval": 1.0}),
        ),
    ]
}

/// What `cpd.aggregate` writes.
const CPD_AGGREGATE_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("radius.svg"),
    always("radius.csv"),
    only("snapshot.svg", "unless it blew up"),
    only("positions.csv", "unless it blew up"),
    only("final_state.json", "unless it blew up"),
];

/// What `cpd.fusion` writes.
const CPD_FUSION_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("frames.csv"),
    always("fusion.svg"),
    always("radius.svg"),
    always("volume.svg"),
    always("snapshot_start.svg"),
    only("snapshot_end.svg", "unless it blew up"),
    only(
        "snapshot_<k>.svg",
        "with snapshot_times: k = 1, 2, … in time order",
    ),
    only("snapshot_strip.svg", "with snapshot_times"),
    only("trajectory.mcap", "with trajectory_every > 0"),
];

/// What `cpd.tube` writes.
const CPD_TUBE_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("frames.csv"),
    always("radii.svg"),
    always("fusion.svg"),
    always("cross_section_start.svg"),
    only("cross_section_end.svg", "unless it blew up"),
    only("side_start.svg", "spheres"),
    only("side_end.svg", "spheres, unless it blew up"),
    only("trajectory.mcap", "with trajectory_every > 0"),
];

/// What `cpd.export` writes.
const CPD_EXPORT_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always(export::README),
    always(cpd::lammps_export::DATA_FILE),
    always(cpd::lammps_export::BOND_TABLE_FILE),
    always(cpd::lammps_export::INPUT_FILE),
];

/// What `cpd.analyze` writes.
const CPD_ANALYZE_ARTIFACTS: &[ArtifactDoc] = &[
    always("results.json"),
    always("frames.csv"),
    always("fusion.svg"),
    always("radius.svg"),
    always("volume.svg"),
    always("snapshot_start.svg"),
    only("snapshot_end.svg", "with more than one frame"),
];
