//! The parameterised system: every atom's mass, charge and Lennard-Jones type, and every bonded term,
//! exclusion, 1-4 pair and constraint. Both input routes (an OpenMM ForceField XML applied to a PDB
//! topology, or an OpenMM System XML) produce this one type, so they can be compared term by term.
//!
//! Units are those of [`crate::units`]: nm, kJ/mol, rad, amu, e.

/// A harmonic spring between two atoms, used for bonds and for CHARMM's Urey–Bradley 1-3 term:
/// E = ½ k (r − r0)², with k in kJ/mol/nm² (OpenMM's `HarmonicBondForce` convention, so CHARMM's
/// K_b in kcal/mol/Å² becomes 2 · 418.4 · K_b).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HarmonicBond {
    pub atoms: [usize; 2],
    pub length_nm: f64,
    pub k_kj_per_mol_nm2: f64,
}

/// A harmonic angle i–j–k (j the vertex): E = ½ k (θ − θ0)², k in kJ/mol/rad².
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HarmonicAngle {
    pub atoms: [usize; 3],
    pub angle_rad: f64,
    pub k_kj_per_mol_rad2: f64,
}

/// One term of a proper dihedral i–j–k–l: E = k (1 + cos(n φ − φ0)), k in kJ/mol. CHARMM's
/// multi-term dihedrals are several of these on the same four atoms. φ is the IUPAC dihedral
/// angle (0 for cis, sign by the right-hand rule about j→k), the convention OpenMM uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PeriodicTorsion {
    pub atoms: [usize; 4],
    pub periodicity: u32,
    pub phase_rad: f64,
    pub k_kj_per_mol: f64,
}

/// A CHARMM harmonic improper i–j–k–l (i the central atom): E = k (ψ − ψ0)², with ψ the dihedral
/// angle of the four atoms and ψ − ψ0 wrapped into (−π, π]. Note there is no ½: this is CHARMM's
/// convention, kept by OpenMM's charmm36.xml. k in kJ/mol/rad².
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HarmonicImproper {
    pub atoms: [usize; 4],
    pub angle_rad: f64,
    pub k_kj_per_mol_rad2: f64,
}

/// A 1-4 pair, computed in full outside the cutoff scheme (no switch, no PME):
/// E = C q_i q_j / r + 4 ε ((σ/r)¹² − (σ/r)⁶). CHARMM36 scales neither term (its 1-4 Lennard-Jones
/// uses the special 1-4 ε and σ of the atom types, combined by Lorentz–Berthelot).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pair14 {
    pub atoms: [usize; 2],
    pub charge_product_e2: f64,
    pub sigma_nm: f64,
    pub epsilon_kj_per_mol: f64,
}

/// A holonomic distance constraint (rigid water, bonds to hydrogen).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DistanceConstraint {
    pub atoms: [usize; 2],
    pub distance_nm: f64,
}

/// Lennard-Jones parameters by atom type: E = A_ab / r¹² − B_ab / r⁶ for atoms of types a and b,
/// with A in kJ·nm¹²/mol and B in kJ·nm⁶/mol. A table (rather than per-atom σ, ε) carries both the
/// Lorentz–Berthelot combination and any pair-specific value exactly as OpenMM's CHARMM route does.
#[derive(Clone, Debug, PartialEq)]
pub struct LennardJonesTable {
    pub type_of_atom: Vec<u16>,
    pub n_types: usize,
    /// Row-major `n_types × n_types`, symmetric.
    pub a_kj_nm12: Vec<f64>,
    /// Row-major `n_types × n_types`, symmetric.
    pub b_kj_nm6: Vec<f64>,
}

impl LennardJonesTable {
    /// The table for per-type σ and ε combined by Lorentz–Berthelot: σ_ab = (σ_a + σ_b)/2,
    /// ε_ab = √(ε_a ε_b), A = 4 ε σ¹², B = 4 ε σ⁶.
    pub fn lorentz_berthelot(type_of_atom: Vec<u16>, sigma_nm: &[f64], epsilon_kj: &[f64]) -> Self {
        let n = sigma_nm.len();
        let mut a = vec![0.0; n * n];
        let mut b = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..n {
                let sigma = 0.5 * (sigma_nm[i] + sigma_nm[j]);
                let epsilon = (epsilon_kj[i] * epsilon_kj[j]).sqrt();
                let s6 = sigma.powi(6);
                a[i * n + j] = 4.0 * epsilon * s6 * s6;
                b[i * n + j] = 4.0 * epsilon * s6;
            }
        }
        Self {
            type_of_atom,
            n_types: n,
            a_kj_nm12: a,
            b_kj_nm6: b,
        }
    }

    /// (A, B) for a pair of atoms.
    #[inline]
    pub fn pair(&self, i: usize, j: usize) -> (f64, f64) {
        let index = self.type_of_atom[i] as usize * self.n_types + self.type_of_atom[j] as usize;
        (self.a_kj_nm12[index], self.b_kj_nm6[index])
    }
}

/// A fully parameterised system in an orthorhombic periodic box.
#[derive(Clone, Debug, PartialEq)]
pub struct System {
    pub box_nm: [f64; 3],
    pub masses_amu: Vec<f64>,
    pub charges_e: Vec<f64>,
    pub lennard_jones: LennardJonesTable,
    pub bonds: Vec<HarmonicBond>,
    pub urey_bradley: Vec<HarmonicBond>,
    pub angles: Vec<HarmonicAngle>,
    pub torsions: Vec<PeriodicTorsion>,
    pub impropers: Vec<HarmonicImproper>,
    pub pairs14: Vec<Pair14>,
    /// Pairs (i < j, sorted) left out of the cutoff Lennard-Jones and real-space Coulomb sums:
    /// every 1-2, 1-3 and 1-4 pair. PME's excluded-pair correction runs over exactly these.
    pub exclusions: Vec<[usize; 2]>,
    pub constraints: Vec<DistanceConstraint>,
}

impl System {
    /// Point charges and masses with no other term (no Lennard-Jones, no bonded terms, no
    /// exclusions): what the PME of a non-CHARMM model (BKS silica) evaluates.
    pub fn point_charges(box_nm: [f64; 3], masses_amu: Vec<f64>, charges_e: Vec<f64>) -> Self {
        let n = masses_amu.len();
        Self {
            box_nm,
            masses_amu,
            charges_e,
            lennard_jones: LennardJonesTable {
                type_of_atom: vec![0; n],
                n_types: 1,
                a_kj_nm12: vec![0.0],
                b_kj_nm6: vec![0.0],
            },
            bonds: Vec::new(),
            urey_bradley: Vec::new(),
            angles: Vec::new(),
            torsions: Vec::new(),
            impropers: Vec::new(),
            pairs14: Vec::new(),
            exclusions: Vec::new(),
            constraints: Vec::new(),
        }
    }

    pub fn n_atoms(&self) -> usize {
        self.masses_amu.len()
    }
}
