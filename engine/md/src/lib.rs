//! All-atom molecular dynamics of DMPC bilayers in TIP3P water (thesis chapter 3, section 3.2.1):
//! CHARMM36 terms, Lennard-Jones with a potential switch, smooth PME electrostatics.
//!
//! Units: OpenMM's nm, ps, kJ/mol, amu, e throughout (see [`units`]).

pub mod annealing;
pub mod annealing_forces;
pub mod assembly;
pub mod barostat;
pub mod bonded;
pub mod buckingham;
pub mod cell_list;
pub mod constraints;
pub mod evaluator;
pub mod ewald;
pub mod export;
pub mod forcefield;
pub mod integrator;
pub mod mass_profile;
pub mod minimize;
pub mod neighbour_list;
pub mod nonbonded;
pub mod npy;
pub mod ordered_map;
pub mod pair_kernels;
pub mod pairlist;
pub mod pdb;
pub mod pme;
pub mod pore_grid;
pub mod pressure_profile;
pub mod restraints;
pub mod run;
pub mod selection;
pub mod silica;
pub mod silica_checks;
pub mod silica_slab;
pub mod structures;
pub mod system;
pub mod system_xml;
pub mod temperature_schedule;
pub mod units;
pub mod vector;
pub mod velocities;
pub mod verlet_buffer;
