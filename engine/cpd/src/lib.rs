//! # cpd — Cellular Particle Dynamics
//!
//! Thesis chapter 2, section 2.2: every cell is ten cellular particles (CPs) moving by overdamped
//! Langevin dynamics (Eq. 2.2) under the intercellular and intracellular potentials of Eq. 2.1 with
//! the parameters of Table 2.1; or, as an option, by inertial Langevin dynamics ([`baoab`]).
//!
//! ## Units
//! CPD reduced units (Eq. 2.3): length σ_intra (the CP diameter), time T = σ_intra²/D, energy
//! E_T = μD; σ_intra = D = μ = 1. Inertial dynamics add the CP mass m (units μT) and the
//! damping time τ_d (T).

/// The version of the bits this engine produces: bumped by every change that alters any bit of
/// a trajectory (kernels, summation order, noise, scene builders, integrator). Caches of
/// equilibrated aggregates are keyed on it; `tests/trajectory_bits.rs` holds the fingerprint
/// of a short run of this version and fails when the bits change without a bump.
pub const TRAJECTORY_BITS_VERSION: u32 = 2;

pub mod baoab;
pub mod cross_section;
pub mod forces;
pub mod integrator;
pub mod lammps_export;
pub mod neighbor;
pub mod params;
pub mod potential;
pub mod run;
pub mod scene;
pub mod shape;
mod simd;
pub mod system;
pub mod tube;
