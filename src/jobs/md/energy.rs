//! `md.energy`: a single-point evaluation (this engine's `gmx mdrun -rerun`): every term's energy
//! in kJ/mol and kcal/mol, OpenMM's force groups, the virial tensor, and the forces as `.npy`.

use super::load::load;
use super::spec::{ConstraintsSpec, NonbondedSpec, ParametersSpec, StructureSpec};
use crate::jobs::artifacts as output;
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError, Limits};
use crate::jobs::spec::parse;
use md::evaluator::{Evaluation, ForceEvaluator, ForceGroup};
use md::units::KJ_PER_KCAL;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::time::Instant;

#[derive(Debug, Clone, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EnergySpec {
    pub structure: StructureSpec,
    /// Default `{"force_field": "charmm36"}`.
    #[serde(default)]
    pub parameters: ParametersSpec,
    #[serde(default)]
    pub nonbonded: NonbondedSpec,
    /// Constraints change which bonded terms exist (a constrained bond has no harmonic term).
    #[serde(default)]
    pub constraints: ConstraintsSpec,
}

pub fn validate(spec: &Value, _limits: &Limits) -> Result<(), FieldError> {
    let s: EnergySpec = parse(spec)?;
    s.structure.validate("structure")?;
    s.nonbonded.validate("nonbonded")?;
    if s.nonbonded.verlet_buffer_tolerance.is_some() {
        return Err(FieldError::new(
            "nonbonded.verlet_buffer_tolerance",
            "md.energy evaluates one configuration with the exact list; the tolerance is md.run's",
        ));
    }
    Ok(())
}

fn both_units(kj: f64) -> Value {
    json!({"kJ_mol": kj, "kcal_mol": kj / KJ_PER_KCAL})
}

pub fn run(spec: &Value, ctx: &mut JobContext) -> Result<Value, JobError> {
    let s: EnergySpec = parse(spec).map_err(|e| JobError::Failed(e.to_string()))?;
    let loaded = load(&s.structure, &s.parameters, &s.constraints, ctx)?;
    ctx.progress(0.2);
    let settings = s
        .nonbonded
        .settings(loaded.system.box_nm, super::spec::PrecisionSpec::Double);
    let n = loaded.system.n_atoms();
    let mut evaluator = ForceEvaluator::new(loaded.system, settings).map_err(JobError::Failed)?;
    let started = Instant::now();
    let mut out = Evaluation::new(n);
    evaluator
        .evaluate(&loaded.positions, &ForceGroup::ALL, &mut out)
        .map_err(JobError::Failed)?;
    let seconds = started.elapsed().as_secs_f64();
    ctx.progress(0.9);
    let e = out.energies;
    let terms: serde_json::Map<String, Value> = e
        .named()
        .iter()
        .map(|(name, kj)| (name.to_string(), both_units(*kj)))
        .collect();
    let groups = json!({
        "bond": both_units(e.bond),
        "urey_bradley": both_units(e.urey_bradley),
        "angle": both_units(e.angle),
        "dihedral": both_units(e.dihedral),
        "improper": both_units(e.improper),
        "coulomb_direct": both_units(e.coulomb_direct()),
        "coulomb_reciprocal": both_units(e.coulomb_reciprocal()),
        "lj": both_units(e.lennard_jones),
        "lj14": both_units(e.lennard_jones_14),
    });
    let (grid, order) = match settings.electrostatics {
        md::evaluator::Electrostatics::Pme { grid, order, .. } => (Some(grid), Some(order)),
        md::evaluator::Electrostatics::None => (None, None),
    };
    let energies = json!({
        "units": "kJ/mol and kcal/mol (kcal = 4.184 kJ)",
        "terms": terms,
        "openmm_groups": groups,
        "total": both_units(e.total()),
        "virial_kJ_mol": out.virial,
        "virial_convention": "W_ab = sum_i F_i,a r_i,b = -dE/d(strain_ab)",
    });
    output::json(ctx, "energies.json", &energies)?;
    let mut csv = String::from("term,kJ_mol,kcal_mol\n");
    for (name, kj) in e.named() {
        csv.push_str(&format!("{name},{kj:.10},{:.10}\n", kj / KJ_PER_KCAL));
    }
    csv.push_str(&format!(
        "total,{:.10},{:.10}\n",
        e.total(),
        e.total() / KJ_PER_KCAL
    ));
    ctx.write_artifact("energies.csv", "text/csv", csv.as_bytes())?;
    output::svg(
        ctx,
        "energies.svg",
        crate::plots::bars::render(&crate::plots::bars::BarChart {
            title: format!("Energy terms, total {:.1} kJ/mol", e.total()),
            x_label: "kJ/mol".into(),
            bars: e
                .named()
                .iter()
                .map(|(name, kj)| (name.to_string(), *kj))
                .collect(),
        }),
    )?;
    let npy = md::npy::vectors_to_npy(&out.forces)?;
    ctx.write_artifact("forces.npy", "application/octet-stream", &npy)?;
    let summary = json!({
        "atoms": n,
        "source": loaded.source,
        "box_angstrom": evaluator.system.box_nm.map(|x| x * 10.0),
        "total_kJ_mol": e.total(),
        "total_kcal_mol": e.total() / KJ_PER_KCAL,
        "energies_kJ_mol": e.named().iter().map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<_, _>>(),
        "ewald_alpha_per_nm": evaluator.ewald_alpha_per_nm(),
        "pme_grid": grid,
        "pme_order": order,
        "evaluation_seconds": seconds,
        "forces": "forces.npy: N x 3 float64, kJ/mol/nm, atom order of the structure",
    });
    output::json(
        ctx,
        "results.json",
        &json!({"kind": "md.energy", "spec": spec, "summary": summary, "energies": energies}),
    )?;
    ctx.progress(1.0);
    Ok(summary)
}
