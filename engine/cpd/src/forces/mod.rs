//! Forces of Eq. 2.1 on every particle: the 45 intracellular pairs of each cell and the
//! intercellular pairs of the Verlet list within r_c.
//!
//! Parallel over fixed chunks of whole cells, so each chunk writes only its own particles' forces:
//! no atomics, no reductions across threads.
//!
//! - **Intracellular**: per cell, the 45 pairs in one fixed order (Newton's third law: each pair
//!   once), evaluated in batches of [`LANES`], then added to both particles in pair order.
//! - **Intercellular**: per particle over its full list; the pairs within r_c are first compacted
//!   without branches (each candidate is written, the count advances only when it is in range),
//!   then evaluated in batches of [`LANES`]. Only in-range pairs take lanes, so the lane and order
//!   of every pair — and so every bit of the sum — do not depend on which out-of-range pairs the
//!   list happens to hold (a list rebuilt at another step, e.g. after a checkpoint resume, holds
//!   others).
//!
//! The batches are plain loops over fixed-size arrays that the compiler vectorises; the same body
//! is compiled for AVX-512, AVX2 and the portable baseline, chosen at run time. Lane partial sums
//! are reduced in one fixed order, division and square root are exact IEEE operations, and Rust
//! never contracts a multiply-add, so all three give the same bits on any number of threads.
//!
//! Two precisions ([`Precision`]): double everywhere, or single-precision pair arithmetic with
//! the per-particle sums converted to double (the speed-against-error benchmark reports what it
//! costs in accuracy).

#[cfg(target_arch = "x86_64")]
mod avx512;
mod kernel;
mod real;

use crate::neighbor::{CHUNK, VerletList};
use crate::potential::Potentials;
use crate::system::ParticleState;
use kernel::{Constants, Inputs, Outputs, chunk_kernel};
use rayon::prelude::*;
use real::Real;
use serde::{Deserialize, Serialize};

/// Arithmetic of the pair kernels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// f64 throughout (the reference).
    #[default]
    Double,
    /// f32 distances and pair terms, f64 per-particle totals and energies.
    Single,
}

/// Forces (SoA) of the last evaluation.
#[derive(Debug, Default, Clone)]
pub struct ForceField {
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    pub fz: Vec<f64>,
    /// Positions in the list's memory slots, in double and rounded to single precision.
    slot_double: [Vec<f64>; 3],
    slot_single: [Vec<f32>; 3],
    /// Forces and energy shares in slot order: half of each particle's intercellular energy,
    /// and each cell's intracellular energy on its first slot.
    slot_force: [Vec<f64>; 3],
    slot_energy: [Vec<f64>; 2],
    chunk_energy: Vec<[f64; 2]>,
}

/// `out[k] = convert(values[index[k]])`, in parallel over fixed chunks.
fn gather<A: Copy + Sync, B: Send>(
    out: &mut Vec<B>,
    values: &[A],
    index: &[u32],
    convert: impl Fn(A) -> B + Sync,
) {
    out.clear();
    out.par_extend(
        index
            .par_iter()
            .with_min_len(CHUNK)
            .map(|&i| convert(values[i as usize])),
    );
}

/// Potential energy split (each pair counted once).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Energies {
    pub intercellular: f64,
    pub intracellular: f64,
}

/// The instruction sets the kernel is compiled for.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Isa {
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Isa {
    fn best() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
            {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Portable
    }
}

macro_rules! compiled_for {
    ($name:ident, $features:literal, $wide:literal) => {
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        fn $name<T: Real, const PERIODIC: bool>(inp: &Inputs<T>, start: usize, out: Outputs) {
            chunk_kernel::<T, PERIODIC, $wide>(inp, start, out)
        }
    };
}

compiled_for!(chunk_avx2, "avx2", false);
compiled_for!(chunk_avx512, "avx512f,avx512vl", true);

fn chunk<T: Real, const PERIODIC: bool>(isa: Isa, inp: &Inputs<T>, start: usize, out: Outputs) {
    match isa {
        Isa::Portable => chunk_kernel::<T, PERIODIC, false>(inp, start, out),
        // SAFETY: `Isa::best` chose these only where the CPU has the features.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { chunk_avx2::<T, PERIODIC>(inp, start, out) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { chunk_avx512::<T, PERIODIC>(inp, start, out) },
    }
}

impl ForceField {
    /// Evaluates all forces in double precision with the best kernel for this CPU.
    pub fn compute(
        &mut self,
        state: &ParticleState,
        list: &VerletList,
        pot: &Potentials,
    ) -> Energies {
        self.compute_with(state, list, pot, Precision::Double)
    }

    /// Evaluates all forces in the given precision with the best kernel for this CPU.
    pub fn compute_with(
        &mut self,
        state: &ParticleState,
        list: &VerletList,
        pot: &Potentials,
        precision: Precision,
    ) -> Energies {
        self.evaluate(state, list, pot, precision, Isa::best())
    }

    /// The portable kernel alone (for the test that every kernel gives the same bits).
    pub fn compute_portable(
        &mut self,
        state: &ParticleState,
        list: &VerletList,
        pot: &Potentials,
        precision: Precision,
    ) -> Energies {
        self.evaluate(state, list, pot, precision, Isa::Portable)
    }

    fn evaluate(
        &mut self,
        state: &ParticleState,
        list: &VerletList,
        pot: &Potentials,
        precision: Precision,
        isa: Isa,
    ) -> Energies {
        let n = state.len();
        for v in self.slot_force.iter_mut().chain(&mut self.slot_energy) {
            v.resize(n, 0.0);
        }
        match precision {
            Precision::Double => {
                let mut slots = std::mem::take(&mut self.slot_double);
                self.run_in_slots(&mut slots, state, list, pot, isa);
                self.slot_double = slots;
            }
            Precision::Single => {
                let mut slots = std::mem::take(&mut self.slot_single);
                self.run_in_slots(&mut slots, state, list, pot, isa);
                self.slot_single = slots;
            }
        }
        // Back to particle order; energies summed in particle order (fixed chunks, then the
        // chunks in order), so that no bit depends on the slots or the thread count either.
        for (out, slot) in [&mut self.fx, &mut self.fy, &mut self.fz]
            .into_iter()
            .zip(&self.slot_force)
        {
            gather(out, slot, &list.slot_of, |v| v);
        }
        let energy = &self.slot_energy;
        self.chunk_energy.clear();
        self.chunk_energy
            .par_extend(list.slot_of.par_chunks(CHUNK).map(|slots| {
                slots.iter().fold([0.0; 2], |e, &s| {
                    [e[0] + energy[0][s as usize], e[1] + energy[1][s as usize]]
                })
            }));
        let mut total = Energies::default();
        for e in &self.chunk_energy {
            total.intercellular += e[0];
            total.intracellular += e[1];
        }
        total
    }

    /// The kernels in precision T on the positions copied into `slots` (the list's slot order).
    fn run_in_slots<T: Real + Send + Sync>(
        &mut self,
        slots: &mut [Vec<T>; 3],
        state: &ParticleState,
        list: &VerletList,
        pot: &Potentials,
        isa: Isa,
    ) {
        for (slot, wide) in slots.iter_mut().zip([&state.x, &state.y, &state.z]) {
            gather(slot, wide, &list.particle_at, T::of);
        }
        let [x, y, z] = slots;
        let inputs = Inputs {
            x,
            y,
            z,
            offsets: &list.offsets,
            neighbors: &list.neighbors,
            constants: Constants::<T>::new(pot, &state.bounds),
        };
        self.run_chunks(&inputs, isa, state.bounds.periodic.iter().any(|&p| p));
    }

    fn run_chunks<T: Real + Sync>(&mut self, inputs: &Inputs<T>, isa: Isa, periodic: bool) {
        let kernel = |c: usize, out: Outputs| {
            if periodic {
                chunk::<T, true>(isa, inputs, c * CHUNK, out)
            } else {
                chunk::<T, false>(isa, inputs, c * CHUNK, out)
            }
        };
        let [fx, fy, fz] = &mut self.slot_force;
        let [inter, intra] = &mut self.slot_energy;
        let outputs = fx
            .par_chunks_mut(CHUNK)
            .zip(fy.par_chunks_mut(CHUNK))
            .zip(fz.par_chunks_mut(CHUNK))
            .zip(inter.par_chunks_mut(CHUNK))
            .zip(intra.par_chunks_mut(CHUNK))
            .map(|((((fx, fy), fz), inter), intra)| Outputs {
                force: [fx, fy, fz],
                inter,
                intra,
            })
            .enumerate();
        outputs.for_each(|(c, out)| kernel(c, out));
    }
}
