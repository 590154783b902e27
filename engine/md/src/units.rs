//! Units of the MD engine: OpenMM's convention, stated once.
//!
//! | quantity | unit |
//! |---|---|
//! | length | nm |
//! | time | ps |
//! | mass | amu (g/mol) |
//! | charge | e |
//! | energy | kJ/mol |
//! | force | kJ/mol/nm |
//! | angle | rad |
//! | temperature | K |
//!
//! PDB files (Å) and kcal/mol reports are converted at the edges with the constants below.

/// Coulomb's constant 1/(4πε0) in kJ·nm/(mol·e²) from the exact SI values of e and N_A and
/// CODATA 2018 ε0 = 8.8541878128e-12 F/m, as OpenMM's C++ platforms compute it. The rounded
/// 138.935456 (OpenMM's Python `unit` module, quoted in the reference README) is 1.2e-8 smaller,
/// which moves the FS system's 1.5e6 kJ/mol direct Coulomb energy by 0.018 kJ/mol.
pub const COULOMB_KJ_NM_PER_MOL_E2: f64 = 138.935_457_644_381_98;
/// Boltzmann's constant times Avogadro's number (exact SI values), kJ/(mol·K).
pub const BOLTZMANN_KJ_PER_MOL_K: f64 = 1.380649e-23 * 6.02214076e23 / 1000.0;
/// kJ per kcal (thermochemical calorie).
pub const KJ_PER_KCAL: f64 = 4.184;
/// nm per Å.
pub const NM_PER_ANGSTROM: f64 = 0.1;
