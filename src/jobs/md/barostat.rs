//! md.run's `barostat`: constant pressure by the engine's Monte Carlo barostat
//! ([`md::barostat`], OpenMM's MonteCarloBarostat / MonteCarloMembraneBarostat), its spec and
//! checks, the box's columns of `series.csv` and `box.svg`.
//!
//! The thesis (section 3.3.1) equilibrated its bilayer by 100 ns of NPT for the lateral box and
//! an NPAT run for its height, with NAMD; it states neither the barostat nor the pressure
//! (../shared/science/chapter3.md, item 22). `semi_isotropic` then `constant_area` is that
//! sequence; the default 1.01325 bar (1 atm) is NAMD's usual `LangevinPistonTarget`, our choice.

use md::barostat::{BarostatSettings, PressureCoupling};
use md::integrator::ThermodynamicState;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use crate::jobs::artifacts as output;
use crate::jobs::context::JobContext;
use crate::jobs::kind::{FieldError, JobError};
use crate::jobs::spec::check;
use crate::plots::xy::{Curve, XyChart};

/// Which box edges follow the pressure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum CouplingSpec {
    /// x, y, z scaled together (a water box).
    Isotropic,
    /// x = y scaled together, z separately (a bilayer, NPT), with `surface_tension_bar_nm`.
    SemiIsotropic,
    /// z alone, the lateral area fixed (NPAT).
    ConstantArea,
}

fn one_atmosphere() -> f64 {
    1.01325
}
fn openmm_interval() -> u64 {
    25
}

/// A Monte Carlo barostat: every `interval_steps` a trial box change scaling the molecules'
/// centres, accepted by the Metropolis rule on ΔU + PΔV − γΔA − N_mol kT ln(V′/V).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BarostatSpec {
    /// Target pressure, bar (default 1.01325 = 1 atm).
    #[serde(default = "one_atmosphere")]
    pub pressure_bar: f64,
    pub coupling: CouplingSpec,
    /// Steps between trials (default 25, OpenMM's).
    #[serde(default = "openmm_interval")]
    pub interval_steps: u64,
    /// Surface tension of `semi_isotropic` coupling, bar·nm (OpenMM's unit; 1 bar·nm =
    /// 0.1 mN/m; default 0, a tensionless bilayer).
    #[serde(default)]
    pub surface_tension_bar_nm: f64,
}

impl BarostatSpec {
    /// The spec's own ranges (`barostat.<field>`), and the engine's settings.
    pub fn settings(&self) -> Result<BarostatSettings, FieldError> {
        check("barostat.pressure_bar", self.pressure_bar, -1e4, 1e4)?;
        if !(1..=100_000).contains(&self.interval_steps) {
            return Err(FieldError::new(
                "barostat.interval_steps",
                format!(
                    "must be between 1 and 100000 steps (got {})",
                    self.interval_steps
                ),
            ));
        }
        check(
            "barostat.surface_tension_bar_nm",
            self.surface_tension_bar_nm,
            -1e4,
            1e4,
        )?;
        if self.surface_tension_bar_nm != 0.0 && self.coupling != CouplingSpec::SemiIsotropic {
            return Err(FieldError::new(
                "barostat.surface_tension_bar_nm",
                "a surface tension needs \"coupling\": \"semi_isotropic\" (the lateral area must move)",
            ));
        }
        Ok(BarostatSettings {
            pressure_bar: self.pressure_bar,
            coupling: match self.coupling {
                CouplingSpec::Isotropic => PressureCoupling::Isotropic,
                CouplingSpec::SemiIsotropic => PressureCoupling::SemiIsotropic,
                CouplingSpec::ConstantArea => PressureCoupling::ConstantArea,
            },
            interval_steps: self.interval_steps,
            surface_tension_bar_nm: self.surface_tension_bar_nm,
        })
    }
}

/// g/cm³ per amu/nm³.
const G_CM3_PER_AMU_NM3: f64 = 1.660_539_066_60e-3;

/// What the box columns of the series are computed with: the system's mass and its lipids.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxMeasures {
    pub mass_amu: f64,
    /// Lipids of both leaflets (residues with a phosphorus atom); 0 for no bilayer.
    pub lipids: usize,
}

impl BoxMeasures {
    pub fn of(pdb: &md::pdb::PdbStructure, masses_amu: &[f64]) -> Self {
        let lipids = (pdb.residues.iter())
            .filter(|r| {
                pdb.atoms[r.atoms.clone()]
                    .iter()
                    .any(|a| a.element.eq_ignore_ascii_case("P"))
            })
            .count();
        Self {
            mass_amu: masses_amu.iter().sum(),
            lipids,
        }
    }

    /// Box edges (nm), volume (nm³), density (g/cm³) and area per lipid, 2 L_x L_y / N_lipid
    /// (Å², NaN without lipids): the box columns of `series.csv`.
    pub fn columns(&self, state: &ThermodynamicState) -> [f64; 6] {
        let [x, y, z] = state.box_nm;
        let volume = x * y * z;
        let area_per_lipid = if self.lipids == 0 {
            f64::NAN
        } else {
            2.0 * x * y * 100.0 / self.lipids as f64
        };
        [
            x,
            y,
            z,
            volume,
            self.mass_amu / volume * G_CM3_PER_AMU_NM3,
            area_per_lipid,
        ]
    }
}

/// The columns [`BoxMeasures::columns`] fills, after the energies and pressures.
pub const BOX_COLUMNS: [&str; 6] = [
    "box_x_nm",
    "box_y_nm",
    "box_z_nm",
    "volume_nm3",
    "density_g_cm3",
    "area_per_lipid_angstrom2",
];

/// `box.svg`: the box edges against time, from the series rows (`first` is the column of
/// `box_x_nm`).
pub fn plot_box(ctx: &mut JobContext, rows: &[Vec<f64>], first: usize) -> Result<(), JobError> {
    let curve = |label: &str, column: usize| Curve {
        label: label.into(),
        points: rows.iter().map(|r| (r[0], r[column])).collect(),
        dashed: false,
    };
    output::svg(
        ctx,
        "box.svg",
        crate::plots::xy::render(&XyChart {
            title: "Box under the barostat".into(),
            x_label: "t / ps".into(),
            y_label: "L / nm".into(),
            curves: vec![
                curve("L_x", first),
                curve("L_y", first + 1),
                curve("L_z", first + 2),
            ],
            points: vec![],
            y_range: None,
        }),
    )
}

/// The summary's `barostat`: trials and acceptances of each move, the last box, and the
/// second-half means of the box columns (`first` as in [`plot_box`]).
pub fn summary(
    barostat: &md::barostat::MonteCarloBarostat,
    rows: &[Vec<f64>],
    first: usize,
) -> Value {
    let tail = &rows[rows.len() / 2..];
    let mean = |column: usize| tail.iter().map(|r| r[column]).sum::<f64>() / tail.len() as f64;
    let state = &barostat.state;
    let moves = ["isotropic", "lateral", "normal"];
    let by_move = |values: [u64; 3]| {
        (moves.iter().zip(values))
            .map(|(name, v)| (name.to_string(), json!(v)))
            .collect::<serde_json::Map<_, _>>()
    };
    json!({
        "settings": barostat.settings,
        "molecules": barostat.molecules.len(),
        "trials": by_move(state.attempted),
        "accepted": by_move(state.accepted),
        "volume_step_nm3": (moves.iter().zip(state.volume_step_nm3))
            .map(|(name, v)| (name.to_string(), json!(v)))
            .collect::<serde_json::Map<_, _>>(),
        "second_half_means": (BOX_COLUMNS.iter().enumerate())
            .map(|(k, name)| (name.to_string(), json!(mean(first + k))))
            .collect::<serde_json::Map<_, _>>(),
    })
}
