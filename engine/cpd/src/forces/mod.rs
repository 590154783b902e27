//! Forces of Eq. 2.1 on every particle: the 45 intracellular pairs of each cell and the
//! intercellular pairs of the Verlet list within r_c.
//!
//! Parallel over fixed chunks of whole cells: each chunk writes its own cells' intracellular
//! forces, and each thread adds the intercellular pair forces into its own fixed-point copy of the
//! slot sums, which a finishing pass adds up as integers; no atomics, no locks contended.
//!
//! - **Intracellular**: eight cells at a time, one cell per lane; the 45 pairs (a, b), a < b, of
//!   all eight cells go through the lanes together in one fixed order, each force added to a and
//!   subtracted from b (Newton's third law). Every lane does useful work, with no shuffles.
//! - **Intercellular**: per particle over its half list (each pair once, Newton's third law); the
//!   pairs within r_c are first compacted without branches (each candidate is written, the count
//!   advances only when it is in range), then evaluated in full batches of `LANES` (16) across the
//!   chunk's particles. Each pair's force is summed in 64-bit fixed point (`fixed`) into both of
//!   its slots in the thread's `SlotSums`, its energy into the chunk's lanes. Integer sums do
//!   not depend on the order, so no bit depends on the list (a list rebuilt at another step,
//!   e.g. after a checkpoint resume, holds other out-of-range pairs and other slots), on which
//!   side of a pair computes it, or on the threads.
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
use kernel::{Constants, Inputs, Outputs, SlotSums, add_lanes, chunk_kernel};
use rayon::iter::Either;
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
    /// Per slot: the intracellular force written by the kernel, the total once the finishing pass
    /// has added the intercellular sums; and each cell's intracellular energy (on its first slot).
    slot_force: [Vec<f64>; 3],
    slot_intra: Vec<f64>,
    /// Fixed-point intercellular forces, one copy per thread; all zero between evaluations (the
    /// pass that reads them clears them).
    thread_sums: Vec<Mutex<SlotSums>>,
    /// The fixed-point scale of the potentials last used.
    fixed: Option<(Potentials, FixedPoint)>,
    /// Per chunk: fixed-point intercellular energy; intracellular energy summed in particle order.
    chunk_inter: Vec<i64>,
    chunk_intra: Vec<f64>,
}

/// `out[axis][k] = convert(values[axis][index[k]])` for the three axes in one parallel pass
/// over fixed chunks.
fn gather3<A: Copy + Sync, B: Copy + Default + Send>(
    out: &mut [Vec<B>; 3],
    values: [&[A]; 3],
    index: &[u32],
    convert: impl Fn(A) -> B + Sync,
) {
    for v in out.iter_mut() {
        v.resize(index.len(), B::default());
    }
    let [ox, oy, oz] = out;
    ox.par_chunks_mut(CHUNK)
        .zip(oy.par_chunks_mut(CHUNK))
        .zip(oz.par_chunks_mut(CHUNK))
        .zip(index.par_chunks(CHUNK))
        .for_each(|(((ox, oy), oz), index)| {
            for (k, &i) in index.iter().enumerate() {
                let i = i as usize;
                ox[k] = convert(values[0][i]);
                oy[k] = convert(values[1][i]);
                oz[k] = convert(values[2][i]);
            }
        });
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
        for sums in &mut self.thread_sums {
            sums.get_mut().expect("no kernel panicked").ensure_len(n);
        }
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
        self.finish(fixed, list);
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

    /// Two passes over fixed chunks, neither taking a lock (`&mut self`):
    /// 1. in slot order, the threads' fixed-point sums are added as integers (a third thread's
    ///    and beyond first, each in a pass of its own), converted once, added to the
    ///    intracellular force and cleared for the next evaluation: contiguous reads, so the copy
    ///    a thread on the other core wrote streams in instead of arriving line by line;
    /// 2. in particle order, each particle takes its slot's force, and each chunk's
    ///    intracellular energy is summed in particle order.
    ///
    /// Integer addition is associative, so no bit depends on the slots or the thread count.
    fn finish(&mut self, fixed: FixedPoint, list: &VerletList) {
        let n = list.slot_of.len();
        let (first, others) = self
            .thread_sums
            .split_first_mut()
            .expect("one thread at least");
        let first = &mut first.get_mut().expect("no kernel panicked").force;
        let (last, middle) = match others.split_last_mut() {
            Some((last, middle)) => (Some(last), middle),
            None => (None, &mut [][..]),
        };
        for other in middle {
            let other = &mut other.get_mut().expect("no kernel panicked").force;
            first
                .par_chunks_mut(CHUNK)
                .zip(other.par_chunks_mut(CHUNK))
                .for_each(|(total, part)| {
                    for (t, q) in total.iter_mut().zip(part) {
                        add_lanes(t, std::mem::take(q));
                    }
                });
        }
        let last_parts = match last {
            Some(last) => Either::Left(
                last.get_mut()
                    .expect("no kernel panicked")
                    .force
                    .par_chunks_mut(CHUNK)
                    .map(Some),
            ),
            None => Either::Right((0..n.div_ceil(CHUNK)).into_par_iter().map(|_| None)),
        };
        let [sx, sy, sz] = &mut self.slot_force;
        first
            .par_chunks_mut(CHUNK)
            .zip(last_parts)
            .zip(sx.par_chunks_mut(CHUNK))
            .zip(sy.par_chunks_mut(CHUNK))
            .zip(sz.par_chunks_mut(CHUNK))
            .for_each(|((((total, mut last), x), y), z)| {
                for (k, t) in total.iter_mut().enumerate() {
                    let mut t = std::mem::take(t);
                    if let Some(last) = &mut last {
                        add_lanes(&mut t, std::mem::take(&mut last[k]));
                    }
                    x[k] += fixed.value(t[0]);
                    y[k] += fixed.value(t[1]);
                    z[k] += fixed.value(t[2]);
                }
            });
        for v in [&mut self.fx, &mut self.fy, &mut self.fz] {
            v.resize(n, 0.0);
        }
        self.chunk_intra.resize(n.div_ceil(CHUNK), 0.0);
        let (slot_force, slot_intra) = (&self.slot_force, &self.slot_intra);
        self.fx
            .par_chunks_mut(CHUNK)
            .zip(self.fy.par_chunks_mut(CHUNK))
            .zip(self.fz.par_chunks_mut(CHUNK))
            .zip(self.chunk_intra.par_iter_mut())
            .zip(list.slot_of.par_chunks(CHUNK))
            .for_each(|((((fx, fy), fz), intra), slots)| {
                *intra = 0.0;
                for (k, &s) in slots.iter().enumerate() {
                    let s = s as usize;
                    fx[k] = slot_force[0][s];
                    fy[k] = slot_force[1][s];
                    fz[k] = slot_force[2][s];
                    *intra += slot_intra[s];
                }
            });
    }

    /// The kernels in precision T on the positions copied into `slots` (the list's slot order);
    /// returns the constants they ran with.
    fn run_in_slots<T: Real + Default + Send + Sync>(
        &mut self,
        slots: &mut [Vec<T>; 3],
        state: &ParticleState,
        list: &VerletList,
        pot: &Potentials,
        isa: Isa,
    ) -> Constants<T> {
        gather3(
            slots,
            [&state.x, &state.y, &state.z],
            &list.particle_at,
            T::of,
        );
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
        let thread_sums = &self.thread_sums;
        let kernel = |c: usize, out: Outputs| {
            // Each worker adds into its own copy; the lock is never contended.
            let thread = rayon::current_thread_index().unwrap_or(0) % thread_sums.len();
            let mut sums = thread_sums[thread].lock().expect("no kernel panicked");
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
