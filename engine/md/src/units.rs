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

/// Coulomb's constant 1/(4πε0) in kJ·nm/(mol·e²), the value OpenMM uses.
pub const COULOMB_KJ_NM_PER_MOL_E2: f64 = 138.935456;
/// Boltzmann's constant times Avogadro's number, kJ/(mol·K).
pub const BOLTZMANN_KJ_PER_MOL_K: f64 = 0.008314462618;
/// kJ per kcal (thermochemical calorie).
pub const KJ_PER_KCAL: f64 = 4.184;
/// nm per Å.
pub const NM_PER_ANGSTROM: f64 = 0.1;
