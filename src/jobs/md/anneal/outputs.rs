//! What `silica.anneal` writes: the temperature and energy series with their plots, the
//! structural checks of the annealed box (Si–O g(r), the O–Si–O and Si–O–Si angle
//! distributions, as SVG and CSV), and the annealed box and the cleaved slab as PDB.

use crate::jobs::artifacts as output;
use crate::jobs::context::JobContext;
use crate::jobs::kind::JobError;
use crate::plots::xy::{Curve, XyChart, render};
use md::annealing::{AnnealedSilica, THESIS_SILICA_DENSITY_G_PER_CM3};
use md::buckingham::BksSpecies;
use md::pdb::{PdbAtom, PdbStructure};
use md::silica_checks::{AngleDistribution, SI_O_NEIGHBOUR_CUTOFF_NM};
use md::silica_slab::{CleavedSlab, pdb_text, slab_surfaces};
use serde_json::{Map, Value, json};

/// The series table's name and columns.
pub const SERIES: &str = "series.csv";
pub const SERIES_COLUMNS: [&str; 7] = [
    "time_ps",
    "target_temperature_K",
    "temperature_K",
    "potential_kJ_mol",
    "buckingham_kJ_mol",
    "coulomb_kJ_mol",
    "pore_grid_kJ_mol",
];

/// Å per nm.
const ANGSTROM_PER_NM: f64 = 10.0;

fn chart(title: &str, x_label: &str, y_label: &str, curves: Vec<Curve>) -> XyChart {
    XyChart::of_curves(title, x_label, y_label, curves)
}

fn curve(label: &str, points: Vec<(f64, f64)>, dashed: bool) -> Curve {
    Curve {
        label: label.into(),
        points,
        dashed,
    }
}

/// Temperature (kinetic and the schedule's target) and energies against time.
pub fn plot_series(ctx: &mut JobContext, rows: &[Vec<f64>]) -> Result<(), JobError> {
    let column = |c: usize| rows.iter().map(|r| (r[0], r[c])).collect::<Vec<_>>();
    output::svg(
        ctx,
        "temperature.svg",
        render(&chart(
            "Annealing schedule (Langevin NVT)",
            "t / ps",
            "T / K",
            vec![
                curve("kinetic temperature", column(2), false),
                curve("target", column(1), true),
            ],
        )),
    )?;
    output::svg(
        ctx,
        "energy.svg",
        render(&chart(
            "Potential energy (BKS + pore grid)",
            "t / ps",
            "E / (kJ/mol)",
            vec![
                curve("potential", column(3), false),
                curve("Buckingham", column(4), false),
                curve("Coulomb (PME)", column(5), false),
                curve("pore grid", column(6), false),
            ],
        )),
    )
}

/// The fraction per bin as (bin centre, fraction) points.
fn angle_points(distribution: &AngleDistribution) -> Vec<(f64, f64)> {
    (distribution.fraction.iter().enumerate())
        .map(|(k, &f)| ((k as f64 + 0.5) * distribution.bin_deg, f))
        .collect()
}

/// The annealed box as a structure: each atom its own residue named by its element (no bonds:
/// the box is periodic in z too, which the slab's bonding rule is not).
fn annealed_structure(annealed: &AnnealedSilica) -> PdbStructure {
    let atoms = (annealed
        .species
        .iter()
        .zip(&annealed.positions_nm)
        .enumerate())
    .map(|(i, (species, &position_nm))| {
        let element = match species {
            BksSpecies::Silicon => "SI",
            BksSpecies::Oxygen => "O",
        };
        PdbAtom {
            serial: i as i64 + 1,
            name: element.into(),
            residue_name: element.into(),
            chain: "A".into(),
            residue_number: i as i64 + 1,
            element: element.into(),
            position_nm,
        }
    })
    .collect();
    PdbStructure::from_atoms(atoms, Some(annealed.box_nm), Vec::new())
}

/// The checks' artifacts and PDBs; the summary's entries `checks` and `slab`.
pub fn write_structure(
    ctx: &mut JobContext,
    annealed: &AnnealedSilica,
    slab: &CleavedSlab,
) -> Result<Map<String, Value>, JobError> {
    let c = &annealed.checks;
    let rdf = &c.silicon_oxygen_rdf;
    output::csv(
        ctx,
        "si_o_rdf.csv",
        &["r_angstrom", "g_si_o"],
        (rdf.r_nm.iter().zip(&rdf.g)).map(|(r, g)| vec![r * ANGSTROM_PER_NM, *g]),
    )?;
    output::svg(
        ctx,
        "si_o_rdf.svg",
        render(&chart(
            &format!(
                "Si–O pair distribution, first peak {:.3} Å",
                c.silicon_oxygen_first_peak_nm * ANGSTROM_PER_NM
            ),
            "r / Å",
            "g(r)",
            vec![curve(
                "g_SiO",
                (rdf.r_nm.iter().zip(&rdf.g))
                    .map(|(r, g)| (r * ANGSTROM_PER_NM, *g))
                    .collect(),
                false,
            )],
        )),
    )?;
    let (o_si_o, si_o_si) = (angle_points(&c.o_si_o), angle_points(&c.si_o_si));
    output::csv(
        ctx,
        "angles.csv",
        &["angle_deg", "o_si_o_fraction", "si_o_si_fraction"],
        (o_si_o.iter().zip(&si_o_si)).map(|(a, b)| vec![a.0, a.1, b.1]),
    )?;
    for (name, title, points, distribution) in [
        ("o_si_o_angles.svg", "O–Si–O", o_si_o, &c.o_si_o),
        ("si_o_si_angles.svg", "Si–O–Si", si_o_si, &c.si_o_si),
    ] {
        output::svg(
            ctx,
            name,
            render(&chart(
                &format!(
                    "{title} angles: mean {:.1}°, most probable {:.1}°",
                    distribution.mean_deg, distribution.most_probable_deg
                ),
                "angle / degrees",
                "fraction per bin",
                vec![curve(title, points, false)],
            )),
        )?;
    }
    let annealed_pdb = pdb_text(&annealed_structure(annealed));
    ctx.write_artifact("annealed.pdb", "chemical/x-pdb", annealed_pdb.as_bytes())?;
    ctx.write_artifact(
        "slab.pdb",
        "chemical/x-pdb",
        pdb_text(&slab.structure).as_bytes(),
    )?;

    let n_slab_silicon = (slab.species.iter())
        .filter(|&&s| s == BksSpecies::Silicon)
        .count();
    let mut residues = std::collections::BTreeMap::<String, usize>::new();
    for atom in &slab.structure.atoms {
        *residues.entry(atom.residue_name.clone()).or_default() += 1;
    }
    let surfaces = slab_surfaces(&slab.positions_nm, slab.box_nm);
    let stages: Vec<Value> = (annealed.stages.iter())
        .map(|s| {
            json!({
                "temperature_K": s.stage.temperature_k,
                "duration_ps": s.stage.duration_ps,
                "second_half_mean_temperature_K": s.mean_kinetic_temperature_k,
                "second_half_mean_potential_kJ_mol": s.mean_potential_kj_mol,
                "final_energies_kJ_mol": {
                    "buckingham": s.final_energies.buckingham_kj_mol,
                    "coulomb": s.final_energies.coulomb_kj_mol,
                    "pore_grid": s.final_energies.pore_grid_kj_mol,
                },
            })
        })
        .collect();
    let mut entries = Map::new();
    entries.insert("stages".into(), json!(stages));
    entries.insert(
        "checks".into(),
        json!({
            "density_box_g_cm3": c.box_density_g_per_cm3,
            "density_outside_pore_g_cm3": c.density_outside_pore_g_per_cm3,
            "si_o_first_peak_angstrom": c.silicon_oxygen_first_peak_nm * ANGSTROM_PER_NM,
            "si_o_neighbour_cutoff_angstrom": SI_O_NEIGHBOUR_CUTOFF_NM * ANGSTROM_PER_NM,
            "fraction_fourfold_silicon": c.fraction_fourfold_silicon,
            "mean_silicon_coordination": c.mean_silicon_coordination,
            "o_si_o_mean_deg": c.o_si_o.mean_deg,
            "o_si_o_most_probable_deg": c.o_si_o.most_probable_deg,
            "si_o_si_mean_deg": c.si_o_si.mean_deg,
            "si_o_si_most_probable_deg": c.si_o_si.most_probable_deg,
            "pore_free_radius_angstrom": c.pore_free_radius_nm.map(|r| r * ANGSTROM_PER_NM),
            "thesis": {
                "density_g_cm3": THESIS_SILICA_DENSITY_G_PER_CM3,
                "vitreous_si_o_angstrom": 1.62,
                "tetrahedral_o_si_o_deg": 109.47,
            },
        }),
    );
    entries.insert(
        "slab".into(),
        json!({
            "atoms": slab.species.len(),
            "silicon": n_slab_silicon,
            "oxygen": slab.species.len() - n_slab_silicon,
            "si_o_bonds": slab.structure.bonds.len(),
            "fraction_fourfold_silicon":
                residues.get("SI4").copied().unwrap_or(0) as f64 / n_slab_silicon.max(1) as f64,
            "residues": residues,
            "box_angstrom": slab.box_nm.map(|x| x * ANGSTROM_PER_NM),
            "thickness_angstrom": surfaces.thickness_nm * ANGSTROM_PER_NM,
            "top_roughness_angstrom": surfaces.top_roughness_nm * ANGSTROM_PER_NM,
            "bottom_roughness_angstrom": surfaces.bottom_roughness_nm * ANGSTROM_PER_NM,
            "file": "slab.pdb",
        }),
    );
    Ok(entries)
}
