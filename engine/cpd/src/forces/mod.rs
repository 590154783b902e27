//! Forces of Eq. 2.1 on every particle: the 45 intracellular pairs of each cell and the
//! intercellular pairs of the Verlet list within r_c.
//!
//! Parallel over fixed chunks of whole cells, so each chunk writes only its own particles' forces:
//! no atomics, no reductions across threads.
//!
//! - **Intracellular**: per cell, the 45 pairs in one fixed order (Newton's third law: each pair
//!   once), evaluated in batches of [`LANES`], then added to both particles in pair order.
//! - **Intercellular**: per particle over its half list (each pair once, Newton's third law); the
//!   pairs within r_c are first compacted without branches (each candidate is written, the count
//!   advances only when it is in range), then evaluated in batches of [`LANES`]. Each pair's force
//!   and energy are summed in 64-bit fixed point (`fixed`) into the particle's lanes and the
//!   partner's slot of the thread's [`SlotSums`]; integer sums do not depend on the order, so no
//!   bit depends on the list (a list rebuilt at another step, e.g. after a checkpoint resume,
//!   holds other out-of-range pairs and other slots), on which side of a pair computes it, or on
//!   the threads.
//!
//! The batches are plain loops over fixed-size arrays that the compiler vectorises; the same body
//! is compiled for AVX-512, AVX2 and the portable baseline, chosen at run time. Division and
//! square root are exact IEEE operations, Rust never contracts a multiply-add, and the
//! intracellular sums run in one fixed order, so all three give the same bits on any number of
//! threads.
//!
//! Two precisions ([`Precision`]): double everywhere, or single-precision pair arithmetic with
//! the per-particle sums converted to double (the speed-against-error benchmark reports what it
//! costs in accuracy).

#[cfg(target_arch = "x86_64")]
mod avx512;
mod fixed;
mod kernel;
mod real;

use crate::neighbor::{CHUNK, VerletList};
use crate::potential::Potentials;
use crate::system::ParticleState;
use fixed::FixedPoint;
use kernel::{Constants, Inputs, Outputs, SlotSums, chunk_kernel};
use rayon::prelude::*;
use real::Real;
use serde::{Deserialize, Serialize};
use std::sync::Mutex;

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
#[derive(Debug, Default)]
pub struct ForceField {
    pub fx: Vec<f64>,
    pub fy: Vec<f64>,
    pub fz: Vec<f64>,
    /// Positions in the list's memory slots, in double and rounded to single precision.
    slot_double: [Vec<f64>; 3],
    slot_single: [Vec<f32>; 3],
    /// Intracellular forces and each cell's intracellular energy (on its first slot), in slot
    /// order.
    slot_force: [Vec<f64>; 3],
    slot_intra: Vec<f64>,
    /// Fixed-point intercellular forces, one copy per thread, and the count of evaluations.
    thread_sums: Vec<Mutex<SlotSums>>,
    evaluations: u64,
    /// The fixed-point scale of the potentials last used.
    fixed: Option<(Potentials, FixedPoint)>,
    /// Per chunk: fixed-point intercellular energy; intracellular energy summed in particle order.
    chunk_inter: Vec<i64>,
    chunk_intra: Vec<f64>,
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
                && std::arch::is_x86_feature_detected!("avx512dq")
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
        fn $name<T: Real, const PERIODIC: bool>(
            inp: &Inputs<T>,
            start: usize,
            out: Outputs,
            sums: &mut SlotSums,
        ) -> i64 {
            chunk_kernel::<T, PERIODIC, $wide>(inp, start, out, sums)
        }
    };
}

compiled_for!(chunk_avx2, "avx2", false);
compiled_for!(chunk_avx512, "avx512f,avx512vl,avx512dq", true);

fn chunk<T: Real, const PERIODIC: bool>(
    isa: Isa,
    inp: &Inputs<T>,
    start: usize,
    out: Outputs,
    sums: &mut SlotSums,
) -> i64 {
    match isa {
        Isa::Portable => chunk_kernel::<T, PERIODIC, false>(inp, start, out, sums),
        // SAFETY: `Isa::best` chose these only where the CPU has the features.
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => unsafe { chunk_avx2::<T, PERIODIC>(inp, start, out, sums) },
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => unsafe { chunk_avx512::<T, PERIODIC>(inp, start, out, sums) },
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
        for v in &mut self.slot_force {
            v.resize(n, 0.0);
        }
        self.slot_intra.resize(n, 0.0);
        let threads = rayon::current_num_threads();
        self.thread_sums
            .resize_with(threads, || Mutex::new(SlotSums::default()));
        self.evaluations += 1;
        let fixed = match precision {
            Precision::Double => {
                let mut slots = std::mem::take(&mut self.slot_double);
                let constants = self.run_in_slots(&mut slots, state, list, pot, isa);
                self.slot_double = slots;
                constants.fixed
            }
            Precision::Single => {
                let mut slots = std::mem::take(&mut self.slot_single);
                let constants = self.run_in_slots(&mut slots, state, list, pot, isa);
                self.slot_single = slots;
                constants.fixed
            }
        };
        self.add_thread_sums(fixed);
        // Back to particle order.
        let slot_of = &list.slot_of;
        for (out, slot) in [&mut self.fx, &mut self.fy, &mut self.fz]
            .into_iter()
            .zip(&self.slot_force)
        {
            gather(out, slot, slot_of, |v| v);
        }
        // The intracellular energies summed in particle order (fixed chunks, then the chunks in
        // order), so that no bit depends on the slots or the thread count.
        let intra = &self.slot_intra;
        self.chunk_intra.clear();
        self.chunk_intra.par_extend(
            slot_of
                .par_chunks(CHUNK)
                .map(|slots| slots.iter().fold(0.0, |e, &s| e + intra[s as usize])),
        );
        Energies {
            intercellular: fixed.value(
                self.chunk_inter
                    .iter()
                    .fold(0i64, |a, &e| a.wrapping_add(e)),
            ),
            intracellular: self.chunk_intra.iter().sum(),
        }
    }

    fn fixed_point(&mut self, pot: &Potentials) -> FixedPoint {
        match self.fixed {
            Some((cached, fixed)) if cached == *pot => fixed,
            _ => {
                let fixed = FixedPoint::new(pot);
                self.fixed = Some((*pot, fixed));
                fixed
            }
        }
    }

    /// Adds the threads' fixed-point intercellular sums (as integers, then converted once) to the
    /// intracellular forces, in slot order.
    fn add_thread_sums(&mut self, fixed: FixedPoint) {
        let (thread_sums, evaluation) = (&self.thread_sums, self.evaluations);
        let [fx, fy, fz] = &mut self.slot_force;
        fx.par_chunks_mut(CHUNK)
            .zip(fy.par_chunks_mut(CHUNK))
            .zip(fz.par_chunks_mut(CHUNK))
            .enumerate()
            .for_each(|(c, ((fx, fy), fz))| {
                let slots = c * CHUNK..c * CHUNK + fx.len();
                let mut total = [[0i64; 3]; CHUNK];
                for sums in thread_sums {
                    let sums = sums.lock().expect("no kernel panicked");
                    if sums.evaluation != evaluation {
                        continue;
                    }
                    for (t, q) in total.iter_mut().zip(&sums.force[slots.clone()]) {
                        for axis in 0..3 {
                            t[axis] = t[axis].wrapping_add(q[axis]);
                        }
                    }
                }
                for (k, t) in total[..fx.len()].iter().enumerate() {
                    fx[k] += fixed.value(t[0]);
                    fy[k] += fixed.value(t[1]);
                    fz[k] += fixed.value(t[2]);
                }
            });
    }

    /// The kernels in precision T on the positions copied into `slots` (the list's slot order);
    /// returns the constants they ran with.
    fn run_in_slots<T: Real + Send + Sync>(
        &mut self,
        slots: &mut [Vec<T>; 3],
        state: &ParticleState,
        list: &VerletList,
        pot: &Potentials,
        isa: Isa,
    ) -> Constants<T> {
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
            shell_end: &list.shell_end,
            reach: list.reach,
            constants: Constants::<T>::new(pot, &state.bounds, self.fixed_point(pot)),
        };
        self.run_chunks(&inputs, isa, state.bounds.periodic.iter().any(|&p| p));
        inputs.constants
    }

    fn run_chunks<T: Real + Sync>(&mut self, inputs: &Inputs<T>, isa: Isa, periodic: bool) {
        let (thread_sums, evaluation) = (&self.thread_sums, self.evaluations);
        let n = inputs.x.len();
        let kernel = |c: usize, out: Outputs| {
            // Each worker adds into its own copy; the lock is never contended.
            let thread = rayon::current_thread_index().unwrap_or(0) % thread_sums.len();
            let mut sums = thread_sums[thread].lock().expect("no kernel panicked");
            sums.begin(evaluation, n);
            if periodic {
                chunk::<T, true>(isa, inputs, c * CHUNK, out, &mut sums)
            } else {
                chunk::<T, false>(isa, inputs, c * CHUNK, out, &mut sums)
            }
        };
        let [fx, fy, fz] = &mut self.slot_force;
        fx.par_chunks_mut(CHUNK)
            .zip(fy.par_chunks_mut(CHUNK))
            .zip(fz.par_chunks_mut(CHUNK))
            .zip(self.slot_intra.par_chunks_mut(CHUNK))
            .map(|(((fx, fy), fz), intra)| Outputs {
                force: [fx, fy, fz],
                intra,
            })
            .enumerate()
            .map(|(c, out)| kernel(c, out))
            .collect_into_vec(&mut self.chunk_inter);
    }
}
