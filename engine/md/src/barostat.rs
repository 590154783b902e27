//! Monte Carlo barostats: constant pressure by trial box changes, as OpenMM's
//! `MonteCarloBarostat` (isotropic), `MonteCarloMembraneBarostat` (x = y coupled, z separate,
//! with a surface tension) and `MonteCarloAnisotropicBarostat` with only z scaled (constant
//! lateral area, NPAT) do it (openmmapi/src/MonteCarloBarostatImpl.cpp,
//! MonteCarloMembraneBarostatImpl.cpp; the method: Chow & Ferguson, Comput. Phys. Commun. 91,
//! 283 (1995); Åqvist, Wennerström, Nervall, Bjelic & Brandsdal, Chem. Phys. Lett. 384, 288
//! (2004)).
//!
//! Every `interval_steps` steps a trial changes the volume by ΔV, uniform in
//! [−ΔV_max, ΔV_max], along the edges a [`BoxMove`] scales, and moves the **centre of every
//! molecule** (the unweighted mean of its atoms, OpenMM's `ReferenceMonteCarloBarostat`) by the
//! edges' scale factors, each molecule translated rigidly so that its bonds and constraints are
//! unchanged. The trial is accepted with probability min(1, e^{−w/kT}),
//!
//! w = ΔU + P ΔV − γ ΔA − N_mol kT ln(V′/V),
//!
//! ΔU the change of the whole potential energy, P the pressure, γ the surface tension (membrane
//! coupling only; ΔA the change of the x–y area), N_mol the number of molecules (the scaled
//! centres: the Jacobian of scaling them is (V′/V)^N_mol). A rejected trial puts positions and
//! box back as they were; velocities are never scaled (OpenMM's choice too).
//!
//! The largest ΔV of each move adapts as OpenMM's does: it starts at 1 % of the volume, and
//! after every 10 trials of that move it shrinks by 1.1 when fewer than 25 % were accepted and
//! grows by 1.1 (to at most 30 % of the volume) when more than 75 % were.
//!
//! The three uniform deviates of the trial at step n (the move, ΔV, the acceptance) are the
//! first three of the counter-based stream (seed, [`BAROSTAT_STREAM`], n), so runs are bitwise
//! the same on any thread count and after a resume.
//!
//! Position restraints keep their reference positions fixed in space (see
//! [`crate::restraints`]): a trial moves the atoms, not the references.

use serde::{Deserialize, Serialize};

use crate::integrator::BAR_PER_KJ_MOL_NM3;
use crate::pairlist::minimum_image;
use crate::system::System;
use crate::vector::Vec3;

/// The "particle" of the barostat's noise stream, beyond every atom index.
pub const BAROSTAT_STREAM: u64 = u64::MAX;

/// Which box edges the barostat couples to the pressure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PressureCoupling {
    /// All three edges scaled together (a water box): OpenMM's `MonteCarloBarostat`.
    Isotropic,
    /// x and y scaled together, z separately (a bilayer, NPT): OpenMM's
    /// `MonteCarloMembraneBarostat` with `XYIsotropic` and `ZFree`.
    SemiIsotropic,
    /// z alone, the lateral area fixed (NPAT): OpenMM's `MonteCarloAnisotropicBarostat` scaling
    /// z only.
    ConstantArea,
}

impl PressureCoupling {
    /// The move of a trial from a uniform deviate u in [0, 1). Semi-isotropic coupling draws as
    /// OpenMM's membrane barostat: one of its axes x, y, z with equal chance, x and y being the
    /// same move, so the lateral move comes twice as often as the normal one.
    pub fn choose_move(self, u: f64) -> BoxMove {
        match self {
            Self::Isotropic => BoxMove::Isotropic,
            Self::SemiIsotropic if 3.0 * u < 2.0 => BoxMove::Lateral,
            Self::SemiIsotropic | Self::ConstantArea => BoxMove::Normal,
        }
    }
}

/// One kind of trial box change, each with its own adaptive step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BoxMove {
    /// x, y, z by (V′/V)^(1/3).
    Isotropic,
    /// x and y by (V′/V)^(1/2).
    Lateral,
    /// z by V′/V.
    Normal,
}

impl BoxMove {
    /// The index of the move's step and counters in [`BarostatState`].
    pub fn index(self) -> usize {
        match self {
            Self::Isotropic => 0,
            Self::Lateral => 1,
            Self::Normal => 2,
        }
    }

    /// The scale factor of each box edge for a volume ratio V′/V.
    pub fn edge_scale(self, volume_ratio: f64) -> Vec3 {
        match self {
            Self::Isotropic => [volume_ratio.cbrt(); 3],
            Self::Lateral => {
                let s = volume_ratio.sqrt();
                [s, s, 1.0]
            }
            Self::Normal => [1.0, 1.0, volume_ratio],
        }
    }
}

/// The barostat's parameters.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BarostatSettings {
    /// Target pressure, bar.
    pub pressure_bar: f64,
    pub coupling: PressureCoupling,
    /// Steps between trials (OpenMM's frequency; 25 is its default).
    pub interval_steps: u64,
    /// Surface tension γ of the membrane coupling, bar·nm (OpenMM's unit; 0 = tensionless);
    /// 1 bar·nm = 0.1 mN/m.
    pub surface_tension_bar_nm: f64,
}

impl BarostatSettings {
    pub fn validate(&self) -> Result<(), String> {
        if !self.pressure_bar.is_finite() {
            return Err(format!("pressure {} bar is not finite", self.pressure_bar));
        }
        if self.interval_steps == 0 {
            return Err("the barostat interval must be at least one step".into());
        }
        if !self.surface_tension_bar_nm.is_finite() {
            return Err(format!(
                "surface tension {} bar nm is not finite",
                self.surface_tension_bar_nm
            ));
        }
        Ok(())
    }
}

/// What a barostat carries from trial to trial (and a checkpoint stores): the adaptive steps
/// and the acceptance counters of each move, indexed by [`BoxMove::index`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BarostatState {
    /// The largest volume change of a trial (OpenMM's `volumeScale`), nm³.
    pub volume_step_nm3: [f64; 3],
    /// Trials and acceptances since the step was last adjusted.
    pub attempted_since_adjustment: [u32; 3],
    pub accepted_since_adjustment: [u32; 3],
    /// Trials and acceptances of the whole run.
    pub attempted: [u64; 3],
    pub accepted: [u64; 3],
}

impl BarostatState {
    /// The state of a barostat starting on a box of `volume_nm3`: every step 1 % of it.
    pub fn new(volume_nm3: f64) -> Self {
        Self {
            volume_step_nm3: [0.01 * volume_nm3; 3],
            attempted_since_adjustment: [0; 3],
            accepted_since_adjustment: [0; 3],
            attempted: [0; 3],
            accepted: [0; 3],
        }
    }

    /// Counts a trial of `box_move` and adapts its step (OpenMM's rule, module documentation);
    /// `volume_nm3` is the volume before the trial.
    pub fn record(&mut self, box_move: BoxMove, accepted: bool, volume_nm3: f64) {
        let m = box_move.index();
        self.attempted[m] += 1;
        self.attempted_since_adjustment[m] += 1;
        if accepted {
            self.accepted[m] += 1;
            self.accepted_since_adjustment[m] += 1;
        }
        let tried = f64::from(self.attempted_since_adjustment[m]);
        let took = f64::from(self.accepted_since_adjustment[m]);
        if tried >= 10.0 {
            if took < 0.25 * tried {
                self.volume_step_nm3[m] /= 1.1;
            } else if took > 0.75 * tried {
                self.volume_step_nm3[m] = (self.volume_step_nm3[m] * 1.1).min(0.3 * volume_nm3);
            } else {
                return;
            }
            self.attempted_since_adjustment[m] = 0;
            self.accepted_since_adjustment[m] = 0;
        }
    }
}

/// A proposed box change.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trial {
    pub box_move: BoxMove,
    pub old_box_nm: Vec3,
    pub new_box_nm: Vec3,
    /// The scale factor of each edge (and of the molecule centres' coordinates).
    pub edge_scale: Vec3,
    /// The uniform deviate the acceptance is decided with.
    pub acceptance_deviate: f64,
}

impl Trial {
    pub fn volume_nm3(box_nm: Vec3) -> f64 {
        box_nm[0] * box_nm[1] * box_nm[2]
    }

    /// The work w of the acceptance rule (module documentation), kJ/mol, for a potential
    /// energy change `delta_energy_kj`.
    pub fn work_kj(
        &self,
        settings: &BarostatSettings,
        delta_energy_kj: f64,
        molecules: usize,
        kt_kj: f64,
    ) -> f64 {
        let (old, new) = (self.old_box_nm, self.new_box_nm);
        let (v_old, v_new) = (Self::volume_nm3(old), Self::volume_nm3(new));
        let delta_area_nm2 = new[0] * new[1] - old[0] * old[1];
        let pressure_kj_mol_nm3 = settings.pressure_bar / BAR_PER_KJ_MOL_NM3;
        let tension_kj_mol_nm2 = match settings.coupling {
            PressureCoupling::SemiIsotropic => settings.surface_tension_bar_nm / BAR_PER_KJ_MOL_NM3,
            PressureCoupling::Isotropic | PressureCoupling::ConstantArea => 0.0,
        };
        delta_energy_kj + pressure_kj_mol_nm3 * (v_new - v_old)
            - tension_kj_mol_nm2 * delta_area_nm2
            - molecules as f64 * kt_kj * (v_new / v_old).ln()
    }

    /// Whether the trial is accepted for work `w_kj`: always for w ≤ 0, otherwise when the
    /// deviate is at most e^{−w/kT} (OpenMM rejects when w > 0 and u > e^{−w/kT}). A work that
    /// is not a number (an overlap, a failed evaluation) rejects.
    pub fn accepts(&self, w_kj: f64, kt_kj: f64) -> bool {
        !w_kj.is_nan() && (w_kj <= 0.0 || self.acceptance_deviate <= (-w_kj / kt_kj).exp())
    }
}

/// The molecules of a system: the atoms connected by bonds, Urey–Bradley terms, constraints
/// or exclusions (OpenMM's `ContextImpl::getMolecules` joins the particles of bonded terms and
/// constraints the same way). Stored as one list of atoms, molecule by molecule.
#[derive(Clone, Debug, PartialEq)]
pub struct Molecules {
    atoms: Vec<usize>,
    /// Molecule k is `atoms[start[k]..start[k + 1]]`.
    start: Vec<usize>,
}

impl Molecules {
    pub fn of(system: &System) -> Self {
        let n = system.n_atoms();
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        let links = (system.bonds.iter().chain(&system.urey_bradley))
            .map(|b| b.atoms)
            .chain(system.constraints.iter().map(|c| c.atoms))
            .chain(system.exclusions.iter().copied());
        for [i, j] in links {
            let (a, b) = (root(&mut parent, i), root(&mut parent, j));
            // The smaller index becomes the root, so molecules come in the order of their
            // first atoms.
            parent[a.max(b)] = a.min(b);
        }
        let mut molecule_of_root = vec![usize::MAX; n];
        let mut members: Vec<Vec<usize>> = Vec::new();
        for i in 0..n {
            let r = root(&mut parent, i);
            if molecule_of_root[r] == usize::MAX {
                molecule_of_root[r] = members.len();
                members.push(Vec::new());
            }
            members[molecule_of_root[r]].push(i);
        }
        let mut start = vec![0];
        let mut atoms = Vec::with_capacity(n);
        for m in members {
            atoms.extend(m);
            start.push(atoms.len());
        }
        Self { atoms, start }
    }

    pub fn len(&self) -> usize {
        self.start.len() - 1
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The atoms of molecule k.
    pub fn atoms(&self, k: usize) -> &[usize] {
        &self.atoms[self.start[k]..self.start[k + 1]]
    }

    /// Moves every molecule rigidly so that its centre r_c goes to s ⊙ r_c (s the edge scale
    /// factors). The centre is the mean of the atoms' minimum images about the first atom (in
    /// `box_nm`, the box before the change), so a molecule stored across a periodic boundary is
    /// centred where it is whole. Scaling the absolute centre maps images onto images:
    /// s(r + k ⊙ L) = s r + k ⊙ L′.
    pub fn scale_centres(&self, positions: &mut [Vec3], box_nm: Vec3, edge_scale: Vec3) {
        for k in 0..self.len() {
            let atoms = self.atoms(k);
            let first = positions[atoms[0]];
            let mut mean_offset = [0.0; 3];
            for &i in &atoms[1..] {
                let d = minimum_image(crate::vector::sub(positions[i], first), box_nm);
                for a in 0..3 {
                    mean_offset[a] += d[a];
                }
            }
            let count = atoms.len() as f64;
            let shift: Vec3 = std::array::from_fn(|a| {
                let centre = first[a] + mean_offset[a] / count;
                centre * (edge_scale[a] - 1.0)
            });
            for &i in atoms {
                for a in 0..3 {
                    positions[i][a] += shift[a];
                }
            }
        }
    }
}

/// A Monte Carlo barostat on a system: its settings, the system's molecules and its state.
#[derive(Clone, Debug, PartialEq)]
pub struct MonteCarloBarostat {
    pub settings: BarostatSettings,
    pub molecules: Molecules,
    pub state: BarostatState,
}

impl MonteCarloBarostat {
    /// A barostat on `system`, continuing `state` (a checkpoint's) or starting afresh on the
    /// system's box.
    pub fn new(
        settings: BarostatSettings,
        system: &System,
        state: Option<BarostatState>,
    ) -> Result<Self, String> {
        settings.validate()?;
        let molecules = Molecules::of(system);
        if molecules.is_empty() {
            return Err("a barostat needs at least one molecule".into());
        }
        Ok(Self {
            settings,
            state: state.unwrap_or_else(|| BarostatState::new(Trial::volume_nm3(system.box_nm))),
            molecules,
        })
    }

    /// Whether a trial follows step `step`.
    pub fn is_due(&self, step: u64) -> bool {
        step.is_multiple_of(self.settings.interval_steps)
    }

    /// The trial after step `step` from the box `box_nm`: the move, then ΔV, uniform in
    /// [−ΔV_max, ΔV_max] (OpenMM: volumeScale·2·(u − ½)), then the acceptance deviate.
    pub fn propose(&self, box_nm: Vec3, seed: u64, step: u64) -> Trial {
        let mut noise = counter_noise::NoiseStream::new(seed, BAROSTAT_STREAM, step);
        let box_move = self.settings.coupling.choose_move(noise.uniform());
        let volume = Trial::volume_nm3(box_nm);
        let delta_volume =
            self.state.volume_step_nm3[box_move.index()] * 2.0 * (noise.uniform() - 0.5);
        let edge_scale = box_move.edge_scale((volume + delta_volume) / volume);
        Trial {
            box_move,
            old_box_nm: box_nm,
            new_box_nm: std::array::from_fn(|a| box_nm[a] * edge_scale[a]),
            edge_scale,
            acceptance_deviate: noise.uniform(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_move_changes_the_volume_by_the_ratio() {
        for m in [BoxMove::Isotropic, BoxMove::Lateral, BoxMove::Normal] {
            let s = m.edge_scale(1.03);
            assert!((s[0] * s[1] * s[2] - 1.03).abs() < 1e-14, "{m:?}");
        }
        assert_eq!(BoxMove::Lateral.edge_scale(1.1)[2], 1.0);
        let s = BoxMove::Lateral.edge_scale(1.1);
        assert_eq!(s[0], s[1]);
        assert_eq!(BoxMove::Normal.edge_scale(1.1)[..2], [1.0, 1.0]);
    }

    #[test]
    fn semi_isotropic_coupling_tries_the_area_twice_as_often() {
        let c = PressureCoupling::SemiIsotropic;
        assert_eq!(c.choose_move(0.0), BoxMove::Lateral);
        assert_eq!(c.choose_move(0.66), BoxMove::Lateral);
        assert_eq!(c.choose_move(0.67), BoxMove::Normal);
        assert_eq!(
            PressureCoupling::ConstantArea.choose_move(0.1),
            BoxMove::Normal
        );
    }

    #[test]
    fn the_step_adapts_as_openmm_does() {
        let mut state = BarostatState::new(100.0);
        assert_eq!(state.volume_step_nm3, [1.0; 3]);
        for _ in 0..10 {
            state.record(BoxMove::Normal, false, 100.0);
        }
        assert_eq!(state.volume_step_nm3[2], 1.0 / 1.1);
        assert_eq!(state.attempted_since_adjustment[2], 0);
        assert_eq!(state.attempted[2], 10);
        for _ in 0..10 {
            state.record(BoxMove::Isotropic, true, 100.0);
        }
        assert_eq!(state.volume_step_nm3[0], 1.1);
        // Half accepted: unchanged, the counters keep counting.
        for k in 0..10 {
            state.record(BoxMove::Lateral, k % 2 == 0, 100.0);
        }
        assert_eq!(state.volume_step_nm3[1], 1.0);
        assert_eq!(state.attempted_since_adjustment[1], 10);
        // Capped at 30 % of the volume.
        let mut big = BarostatState::new(100.0);
        big.volume_step_nm3[0] = 29.0;
        for _ in 0..10 {
            big.record(BoxMove::Isotropic, true, 100.0);
        }
        assert_eq!(big.volume_step_nm3[0], 30.0);
    }

    #[test]
    fn molecules_are_the_connected_atoms_and_move_rigidly_about_their_whole_centre() {
        use crate::system::{DistanceConstraint, HarmonicBond};
        let l = 3.0;
        let mut system = System::point_charges([l; 3], vec![1.0; 5], vec![0.0; 5]);
        // 0–1 bonded across the x boundary, 2–3 constrained, 4 alone.
        system.bonds.push(HarmonicBond {
            atoms: [0, 1],
            length_nm: 0.1,
            k_kj_per_mol_nm2: 1.0,
        });
        system.constraints.push(DistanceConstraint {
            atoms: [3, 2],
            distance_nm: 0.1,
        });
        let molecules = Molecules::of(&system);
        assert_eq!(molecules.len(), 3);
        assert_eq!(
            (0..3)
                .map(|k| molecules.atoms(k).to_vec())
                .collect::<Vec<_>>(),
            [vec![0, 1], vec![2, 3], vec![4]]
        );
        let mut positions = vec![
            [0.05, 1.0, 1.0],
            [l - 0.05, 1.0, 1.0],
            [1.0, 2.0, 2.0],
            [1.1, 2.0, 2.0],
            [2.0, 2.0, 2.0],
        ];
        let before = positions.clone();
        molecules.scale_centres(&mut positions, [l; 3], [1.1, 1.0, 1.0]);
        // The first molecule is whole about x = 0: its centre does not move in x.
        for i in [0, 1] {
            assert!((positions[i][0] - before[i][0]).abs() < 1e-12);
        }
        // The second moves by its centre's 0.1 · 1.05 in x, both atoms alike.
        for i in [2, 3] {
            assert!((positions[i][0] - before[i][0] - 0.105).abs() < 1e-12);
            assert_eq!(positions[i][1..], before[i][1..]);
        }
        assert!((positions[4][0] - 2.2).abs() < 1e-12);
    }

    #[test]
    fn the_work_has_each_term_of_the_rule() {
        let settings = BarostatSettings {
            pressure_bar: BAR_PER_KJ_MOL_NM3,
            coupling: PressureCoupling::SemiIsotropic,
            interval_steps: 25,
            surface_tension_bar_nm: 2.0 * BAR_PER_KJ_MOL_NM3,
        };
        let trial = Trial {
            box_move: BoxMove::Lateral,
            old_box_nm: [2.0, 2.0, 5.0],
            new_box_nm: [2.1, 2.1, 5.0],
            edge_scale: [1.05, 1.05, 1.0],
            acceptance_deviate: 0.5,
        };
        let (dv, da) = (2.1 * 2.1 * 5.0 - 20.0, 2.1 * 2.1 - 4.0);
        let ratio: f64 = 2.1 * 2.1 / 4.0;
        let w = trial.work_kj(&settings, 3.0, 10, 2.5);
        let expected = 3.0 + dv - 2.0 * da - 10.0 * 2.5 * ratio.ln();
        assert!((w - expected).abs() < 1e-12, "{w} {expected}");
        assert!(trial.accepts(-1.0, 2.5));
        assert!(trial.accepts(2.5 * 0.5, 2.5), "e^-0.5 = 0.61 > 0.5");
        assert!(!trial.accepts(2.5 * 1.0, 2.5), "e^-1 = 0.37 < 0.5");
        assert!(!trial.accepts(f64::NAN, 2.5));
    }
}
