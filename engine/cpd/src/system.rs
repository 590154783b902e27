//! The particle state in structure-of-arrays form, and the simulation box.
//!
//! Particles of cell c are the ten consecutive indices 10c..10c+9; every cell belongs to one
//! aggregate (0, 1, … for a fusion scene). Periodic boundaries apply only on the axes that the
//! scene makes periodic (a cylinder along its axis); open axes are unbounded.

use crate::params::PARTICLES_PER_CELL;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SimulationBox {
    /// Box lengths; only meaningful on periodic axes.
    pub lengths: [f64; 3],
    pub periodic: [bool; 3],
}

impl SimulationBox {
    pub const OPEN: SimulationBox = SimulationBox {
        lengths: [0.0; 3],
        periodic: [false; 3],
    };

    /// Minimum-image displacement along one axis.
    #[inline(always)]
    pub fn wrap_delta(&self, axis: usize, d: f64) -> f64 {
        if self.periodic[axis] {
            let l = self.lengths[axis];
            d - l * (d / l).round()
        } else {
            d
        }
    }

    /// Position folded into [0, L) on periodic axes.
    #[inline(always)]
    pub fn fold(&self, axis: usize, x: f64) -> f64 {
        if self.periodic[axis] {
            let l = self.lengths[axis];
            x - l * (x / l).floor()
        } else {
            x
        }
    }
}

/// Positions (SoA), cell membership and aggregate labels, and the velocities of inertial
/// dynamics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParticleState {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    /// Aggregate id per cell.
    pub cell_aggregate: Vec<u8>,
    pub bounds: SimulationBox,
    /// Velocities of inertial (Langevin) dynamics; none for overdamped dynamics, which have
    /// none (and for states written before inertial dynamics existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub velocities: Option<Velocities>,
}

/// Velocities (SoA, σ/T) as BAOAB carries them from one step to the next: after the step's
/// A–O–A, before the half kick by the next positions' forces that closes it (that kick opens the
/// next step, so a run stopped and resumed here continues bit for bit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Velocities {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
}

impl ParticleState {
    pub fn new(positions: &[[f64; 3]], cell_aggregate: Vec<u8>, bounds: SimulationBox) -> Self {
        assert_eq!(
            positions.len(),
            cell_aggregate.len() * PARTICLES_PER_CELL,
            "ten particles per cell"
        );
        ParticleState {
            x: positions.iter().map(|p| p[0]).collect(),
            y: positions.iter().map(|p| p[1]).collect(),
            z: positions.iter().map(|p| p[2]).collect(),
            cell_aggregate,
            bounds,
            velocities: None,
        }
    }

    pub fn len(&self) -> usize {
        self.x.len()
    }

    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    pub fn cells(&self) -> usize {
        self.cell_aggregate.len()
    }

    #[inline(always)]
    pub fn cell_of(particle: usize) -> usize {
        particle / PARTICLES_PER_CELL
    }

    pub fn aggregate_of_particle(&self, particle: usize) -> u8 {
        self.cell_aggregate[Self::cell_of(particle)]
    }

    pub fn position(&self, i: usize) -> [f64; 3] {
        [self.x[i], self.y[i], self.z[i]]
    }

    pub fn positions(&self) -> Vec<[f64; 3]> {
        (0..self.len()).map(|i| self.position(i)).collect()
    }

    /// Aggregate label per particle.
    pub fn particle_aggregates(&self) -> Vec<u8> {
        (0..self.len())
            .map(|i| self.aggregate_of_particle(i))
            .collect()
    }

    /// Appends another state's cells (with its own aggregate labels), shifted by `offset`, and
    /// its velocities when both have them (else the result has none).
    pub fn append(&mut self, other: &ParticleState, offset: [f64; 3]) {
        self.x.extend(other.x.iter().map(|v| v + offset[0]));
        self.y.extend(other.y.iter().map(|v| v + offset[1]));
        self.z.extend(other.z.iter().map(|v| v + offset[2]));
        self.cell_aggregate.extend_from_slice(&other.cell_aggregate);
        self.velocities = match (self.velocities.take(), &other.velocities) {
            (Some(mut v), Some(w)) => {
                v.x.extend_from_slice(&w.x);
                v.y.extend_from_slice(&w.y);
                v.z.extend_from_slice(&w.z);
                Some(v)
            }
            _ => None,
        };
    }
}
