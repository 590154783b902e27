//! Forces of Eq. 2.1 on every particle: the 45 intracellular pairs of each cell (fixed list) and
//! the intercellular pairs of the Verlet list within r_c. Parallel over fixed chunks of particles;
//! each particle sums its own force in a fixed order, so results are bitwise independent of the
//! thread count. Energies are summed per chunk and then over chunks in order.

use crate::neighbor::{CHUNK, VerletList};
use crate::params::PARTICLES_PER_CELL;
use crate::potential::Potentials;
use crate::system::ParticleState;
use rayon::prelude::*;

/// Forces (SoA) and the energy split of the last evaluation.
#[derive(Debug, Default, Clone)]
pub struct ForceField {
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    pub fz: Vec<f64>,
    chunk_energy: Vec<[f64; 2]>,
}

/// Potential energy split (each pair counted once).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Energies {
    pub intercellular: f64,
    pub intracellular: f64,
}

impl ForceField {
    /// Evaluates all forces; returns the energies.
    pub fn compute(
        &mut self,
        state: &ParticleState,
        list: &VerletList,
        pot: &Potentials,
    ) -> Energies {
        let n = state.len();
        self.fx.resize(n, 0.0);
        self.fy.resize(n, 0.0);
        self.fz.resize(n, 0.0);
        let chunks = n.div_ceil(CHUNK);
        self.chunk_energy.resize(chunks, [0.0; 2]);
        let b = state.bounds;
        let (x, y, z) = (&state.x, &state.y, &state.z);
        self.fx
            .par_chunks_mut(CHUNK)
            .zip(self.fy.par_chunks_mut(CHUNK))
            .zip(self.fz.par_chunks_mut(CHUNK))
            .zip(self.chunk_energy.par_iter_mut())
            .enumerate()
            .for_each(|(c, (((fx, fy), fz), energy))| {
                let (mut e_inter, mut e_intra) = (0.0, 0.0);
                for (k, i) in (c * CHUNK..(c * CHUNK + fx.len())).enumerate() {
                    let (xi, yi, zi) = (x[i], y[i], z[i]);
                    let (mut sx, mut sy, mut sz) = (0.0, 0.0, 0.0);
                    let first = i - i % PARTICLES_PER_CELL;
                    for j in first..first + PARTICLES_PER_CELL {
                        if j == i {
                            continue;
                        }
                        let dx = b.wrap_delta(0, xi - x[j]);
                        let dy = b.wrap_delta(1, yi - y[j]);
                        let dz = b.wrap_delta(2, zi - z[j]);
                        let term = pot.intra(dx * dx + dy * dy + dz * dz);
                        sx += term.force_over_r * dx;
                        sy += term.force_over_r * dy;
                        sz += term.force_over_r * dz;
                        e_intra += 0.5 * term.energy;
                    }
                    let neighbours =
                        &list.neighbors[list.offsets[i] as usize..list.offsets[i + 1] as usize];
                    for &j in neighbours {
                        let j = j as usize;
                        let dx = b.wrap_delta(0, xi - x[j]);
                        let dy = b.wrap_delta(1, yi - y[j]);
                        let dz = b.wrap_delta(2, zi - z[j]);
                        let r2 = dx * dx + dy * dy + dz * dz;
                        if r2 < pot.cutoff_inter_sq {
                            let term = pot.inter(r2);
                            sx += term.force_over_r * dx;
                            sy += term.force_over_r * dy;
                            sz += term.force_over_r * dz;
                            e_inter += 0.5 * term.energy;
                        }
                    }
                    fx[k] = sx;
                    fy[k] = sy;
                    fz[k] = sz;
                }
                *energy = [e_inter, e_intra];
            });
        let mut total = Energies::default();
        for e in &self.chunk_energy {
            total.intercellular += e[0];
            total.intracellular += e[1];
        }
        total
    }
}
