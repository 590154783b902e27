//! # cpd — Cellular Particle Dynamics
//!
//! Thesis chapter 2, section 2.2: every cell is ten cellular particles (CPs) moving by overdamped
//! Langevin dynamics (Eq. 2.2) under the intercellular and intracellular potentials of Eq. 2.1 with
//! the parameters of Table 2.1.
//!
//! ## Units
//! CPD reduced units (Eq. 2.3): length σ_intra (the CP diameter), time T = σ_intra²/D, energy
//! E_T = μD; σ_intra = D = μ = 1.

pub mod cross_section;
pub mod forces;
pub mod integrator;
pub mod neighbor;
pub mod params;
pub mod potential;
pub mod scene;
pub mod shape;
mod simd;
pub mod system;
pub mod tube;
