//! Specs shared by the MD job kinds. Lengths are in Å (as NAMD and the thesis state them) and
//! converted to the engine's nm here; energies are reported in kJ/mol and kcal/mol.

use crate::jobs::kind::FieldError;
use crate::jobs::spec::{check, check_count};
use md::evaluator::{Electrostatics, ForceSettings};
use md::forcefield::BuildOptions;
use md::nonbonded::LennardJonesSwitch;
use md::units::NM_PER_ANGSTROM;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A structure vendored with the service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum StructurePreset {
    /// The free-standing DMPC bilayer of thesis section 3.3.1: 128 DMPC + 7,299 TIP3P,
    /// 37,001 atoms, 62 × 62 × 91 Å.
    FsBilayer,
    /// 1,157 TIP3P waters in a 32.6 Å cube.
    WaterBox,
}

/// Where the coordinates come from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(try_from = "StructureSource", into = "StructureSource")]
pub enum StructureSpec {
    /// `{"preset": "fs-bilayer"}`: a structure vendored with the service.
    Preset(StructurePreset),
    /// `{"upload": "<id>"}`: an id returned by `POST /api/structures`.
    Upload(String),
    /// `{"job": "<id>"}`: the final state of a finished `md.run` (positions, velocities, step,
    /// pair list): the dynamics continue from it, bit for bit as one longer run would.
    /// `{"job": "<id>", "frame": k}`: frame k of its trajectory, which must hold every atom;
    /// the velocities are drawn anew. The topology is that job's structure's.
    Job { id: String, frame: Option<usize> },
    /// `{"assemble": {…}}`: the fields of an `md.assemble` job (without `kind`), built when the
    /// job starts (the same bits every time, so a resumed run resumes exactly): a hydrated slab
    /// or a supported bilayer that a preset can name without a job id.
    Assemble(Box<super::assemble::AssembleSpec>),
}

impl StructureSpec {
    /// The checks of the fields inside an inline assembly, named from `path` (`structure`).
    pub fn validate(&self, path: &str) -> Result<(), FieldError> {
        match self {
            StructureSpec::Assemble(spec) => {
                super::assemble::check(spec).map_err(|e| e.prefixed(&format!("{path}.assemble")))
            }
            _ => Ok(()),
        }
    }
}

/// The JSON of a [`StructureSpec`]: exactly one of `preset`, `upload` or `job` (with an
/// optional `frame`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StructureSource {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<StructurePreset>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upload: Option<String>,
    /// A finished md.run's id.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub job: Option<String>,
    /// With `job`: the trajectory frame to start from (0 = its first).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<usize>,
    /// An md.assemble spec (without `kind`) built at the job's start.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub assemble: Option<Box<super::assemble::AssembleSpec>>,
}

impl TryFrom<StructureSource> for StructureSpec {
    type Error = String;

    fn try_from(s: StructureSource) -> Result<Self, String> {
        match (s.preset, s.upload, s.job, s.frame, s.assemble) {
            (Some(p), None, None, None, None) => Ok(StructureSpec::Preset(p)),
            (None, Some(id), None, None, None) => Ok(StructureSpec::Upload(id)),
            (None, None, Some(id), frame, None) => Ok(StructureSpec::Job { id, frame }),
            (None, None, None, None, Some(a)) => Ok(StructureSpec::Assemble(a)),
            (None, None, None, Some(_), None) => Err("`frame` needs a `job`".into()),
            _ => Err(
                "give exactly one of {\"preset\": \"fs-bilayer\" | \"water-box\"}, \
                 {\"upload\": \"<id>\"}, {\"job\": \"<id>\"} (with an optional \"frame\") \
                 or {\"assemble\": {…md.assemble's fields}}"
                    .into(),
            ),
        }
    }
}

impl From<StructureSpec> for StructureSource {
    fn from(s: StructureSpec) -> Self {
        match s {
            StructureSpec::Preset(p) => StructureSource {
                preset: Some(p),
                ..Default::default()
            },
            StructureSpec::Upload(id) => StructureSource {
                upload: Some(id),
                ..Default::default()
            },
            StructureSpec::Job { id, frame } => StructureSource {
                job: Some(id),
                frame,
                ..Default::default()
            },
            StructureSpec::Assemble(a) => StructureSource {
                assemble: Some(a),
                ..Default::default()
            },
        }
    }
}

/// An uploaded file: `{"upload": "<id>"}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct UploadRef {
    pub upload: String,
}

/// The force fields compiled in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(rename_all = "lowercase")]
pub enum ForceFieldName {
    /// CHARMM36 lipids (DMPC) with CHARMM TIP3P water, from OpenMM 8.6.1's charmm36.xml.
    #[default]
    Charmm36,
    /// The same with the WCA silica of thesis Table 3.1 (Cruz-Chu, Aksimentiev & Schulten
    /// 2006): the residues of silica.anneal's slab (Si–O bonds from its CONECT records).
    #[serde(rename = "charmm36-wca-silica")]
    Charmm36WcaSilica,
}

/// Where the parameters come from: `{"force_field": "charmm36"}` or `"charmm36-wca-silica"`
/// (residue templates matched to the structure) or `{"system_xml": {"upload": "<id>"}}` (an OpenMM System XML uploaded with
/// `format=openmm-system-xml`, atoms in the structure's order).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum ParametersSpec {
    ForceField(ForceFieldName),
    SystemXml(UploadRef),
}

impl Default for ParametersSpec {
    fn default() -> Self {
        Self::ForceField(ForceFieldName::Charmm36)
    }
}

/// How the Lennard-Jones energy is brought to zero at the cutoff.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema, Default)]
#[serde(rename_all = "lowercase")]
pub enum SwitchKind {
    /// OpenMM's potential switch S(x) = 1 − 10x³ + 15x⁴ − 6x⁵.
    #[default]
    Potential,
    /// NAMD's (CHARMM's) switch in r².
    Namd,
    /// Plain truncation.
    None,
}

fn cutoff() -> f64 {
    12.0
}
fn switch_distance() -> f64 {
    10.0
}
fn spacing() -> f64 {
    1.0
}
fn order() -> usize {
    4
}
fn tolerance() -> f64 {
    1e-6
}
fn buffer() -> f64 {
    1.0
}

/// Arithmetic of the cutoff pair sum (LJ + real-space Coulomb).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum PrecisionSpec {
    /// f64 everywhere: OpenMM's Reference platform to 1e-8 kJ/mol (md.energy's default).
    Double,
    /// f32 SIMD pair arithmetic with f64 accumulation, about 10x faster: 0.06 kJ/mol of the FS
    /// bilayer's 4e5 kJ/mol real-space energy, forces within 1e-5 of their RMS (md.run's default).
    Mixed,
}

/// Smooth PME: the grid from a spacing (or given), B-spline order, Ewald tolerance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PmeSpec {
    /// Largest grid spacing, Å (default 1, the thesis's); the grid is the smallest with factors
    /// 2, 3, 5, 7 that reaches it. Ignored when `grid` is given.
    #[serde(default = "spacing")]
    pub spacing_angstrom: f64,
    /// Grid points per axis, overriding the spacing.
    #[serde(default)]
    pub grid: Option<[usize; 3]>,
    /// B-spline interpolation order, 3–8 (default 4; OpenMM's is 5).
    #[serde(default = "order")]
    pub order: usize,
    /// erfc(α r_c) = tolerance fixes the Ewald α (NAMD's PMETolerance; default 1e-6).
    #[serde(default = "tolerance")]
    pub ewald_tolerance: f64,
}

impl Default for PmeSpec {
    fn default() -> Self {
        Self {
            spacing_angstrom: spacing(),
            grid: None,
            order: order(),
            ewald_tolerance: tolerance(),
        }
    }
}

/// Nonbonded settings, thesis defaults (section 3.2.1): 12 Å cutoff, switch from 10 Å, PME.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct NonbondedSpec {
    #[serde(default = "cutoff")]
    pub cutoff_angstrom: f64,
    #[serde(default = "switch_distance")]
    pub switch_angstrom: f64,
    #[serde(default)]
    pub switch: SwitchKind,
    #[serde(default)]
    pub pme: PmeSpec,
    /// Verlet buffer of the pair list, Å (default 1).
    #[serde(default = "buffer")]
    pub pair_buffer_angstrom: f64,
    /// `double` or `mixed`; the default is the kind's (md.energy double, md.run mixed).
    #[serde(default)]
    pub precision: Option<PrecisionSpec>,
    /// md.run only, mixed precision: the energy drift tolerated from pairs the list misses,
    /// kJ/mol/ps per atom (GROMACS's `verlet-buffer-tolerance`, whose default is 0.005). The run
    /// then builds its list on a schedule with dynamic pruning chosen by GROMACS's Verlet-buffer
    /// estimate (reported in the summary's `pair_list`), and `pair_buffer_angstrom` is unused.
    /// Absent (the default): the exact list, rebuilt once an atom has moved half the buffer.
    #[serde(default)]
    pub verlet_buffer_tolerance: Option<f64>,
}

impl Default for NonbondedSpec {
    fn default() -> Self {
        Self {
            cutoff_angstrom: cutoff(),
            switch_angstrom: switch_distance(),
            switch: SwitchKind::default(),
            pme: PmeSpec::default(),
            pair_buffer_angstrom: buffer(),
            precision: None,
            verlet_buffer_tolerance: None,
        }
    }
}

impl NonbondedSpec {
    pub fn validate(&self, path: &str) -> Result<(), FieldError> {
        check(
            &format!("{path}.cutoff_angstrom"),
            self.cutoff_angstrom,
            4.0,
            30.0,
        )?;
        if self.switch != SwitchKind::None {
            check(
                &format!("{path}.switch_angstrom"),
                self.switch_angstrom,
                1.0,
                self.cutoff_angstrom - 0.1,
            )?;
        }
        check(
            &format!("{path}.pair_buffer_angstrom"),
            self.pair_buffer_angstrom,
            0.0,
            5.0,
        )?;
        if let Some(tolerance) = self.verlet_buffer_tolerance {
            check(
                &format!("{path}.verlet_buffer_tolerance"),
                tolerance,
                1e-6,
                1.0,
            )?;
        }
        let pme = &self.pme;
        check(
            &format!("{path}.pme.spacing_angstrom"),
            pme.spacing_angstrom,
            0.2,
            5.0,
        )?;
        check_count(&format!("{path}.pme.order"), pme.order, 3, 8)?;
        check(
            &format!("{path}.pme.ewald_tolerance"),
            pme.ewald_tolerance,
            1e-14,
            1e-2,
        )?;
        if let Some(grid) = pme.grid {
            for (a, &n) in grid.iter().enumerate() {
                check_count(&format!("{path}.pme.grid[{a}]"), n, 2 * pme.order, 1024)?;
            }
        }
        Ok(())
    }

    /// The engine's settings for a box, with `default_precision` unless the spec names one.
    pub fn settings(&self, box_nm: [f64; 3], default_precision: PrecisionSpec) -> ForceSettings {
        let switch_nm = self.switch_angstrom * NM_PER_ANGSTROM;
        ForceSettings {
            cutoff_nm: self.cutoff_angstrom * NM_PER_ANGSTROM,
            switch: match self.switch {
                SwitchKind::Potential => LennardJonesSwitch::Potential { switch_nm },
                SwitchKind::Namd => LennardJonesSwitch::Namd { switch_nm },
                SwitchKind::None => LennardJonesSwitch::None,
            },
            pair_buffer_nm: self.pair_buffer_angstrom * NM_PER_ANGSTROM,
            electrostatics: Electrostatics::Pme {
                grid: self.pme.grid.unwrap_or_else(|| {
                    md::pme::grid_for_spacing(box_nm, self.pme.spacing_angstrom * NM_PER_ANGSTROM)
                }),
                order: self.pme.order,
                ewald_tolerance: self.pme.ewald_tolerance,
            },
            precision: match self.precision.unwrap_or(default_precision) {
                PrecisionSpec::Double => md::evaluator::Precision::Double,
                PrecisionSpec::Mixed => md::evaluator::Precision::Mixed,
            },
        }
    }
}

fn yes() -> bool {
    true
}

/// Holonomic constraints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ConstraintsSpec {
    /// Rigid TIP3P water by SETTLE (default true, as CHARMM TIP3P is parameterised).
    #[serde(default = "yes")]
    pub rigid_water: bool,
    /// Constrain bonds to hydrogen by SHAKE/RATTLE (needed for 2 fs steps; default false, the
    /// thesis's 1 fs scheme).
    #[serde(default)]
    pub hydrogen_bonds: bool,
}

impl Default for ConstraintsSpec {
    fn default() -> Self {
        Self {
            rigid_water: true,
            hydrogen_bonds: false,
        }
    }
}

impl ConstraintsSpec {
    pub fn build_options(&self) -> BuildOptions {
        BuildOptions {
            rigid_water: self.rigid_water,
            constrain_bonds_to_hydrogen: self.hydrogen_bonds,
        }
    }
}
