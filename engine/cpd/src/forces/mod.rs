//! Forces of Eq. 2.1 on every particle: the 45 intracellular pairs of each cell and the
//! intercellular pairs of the Verlet list within r_c.
//!
//! Parallel over fixed chunks of whole cells: each chunk writes its own cells' intracellular
//! forces, and each thread adds the intercellular pair forces into its own fixed-point copy of the
//! slot sums, which the next pass adds up as integers; no atomics, no locks contended. That pass
//! is either [`ForceField::update_slots`] (a step of the integrator: each chunk's totals go
//! straight to its Euler step, on the positions the force field keeps in slot order while a run
//! goes) or, for [`ForceField::compute_with`], the totals followed by a copy into particle order.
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
use crate::simd::{Isa, for_each_isa};
use crate::system::{ParticleState, SimulationBox};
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
    /// Positions in the list's memory slots, in double and rounded to single precision (the
    /// copy the single-precision kernel reads).
    slot_double: [Vec<f64>; 3],
    slot_single: [Vec<f32>; 3],
    /// Per slot: the intracellular force written by the kernel, the total once the totals pass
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
pub(crate) fn gather3<A: Copy + Sync, B: Copy + Default + Send>(
    out: [&mut Vec<B>; 3],
    values: [&[A]; 3],
    index: &[u32],
    convert: impl Fn(A) -> B + Sync,
) {
    let [ox, oy, oz] = out;
    for v in [&mut *ox, &mut *oy, &mut *oz] {
        v.resize(index.len(), B::default());
    }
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

/// The fixed point of one evaluation's intercellular sums, from
/// [`ForceField::evaluate_loaded`] to [`ForceField::update_slots`].
#[derive(Clone, Copy)]
pub struct Fixed(FixedPoint);

/// Potential energy split (each pair counted once).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Energies {
    pub intercellular: f64,
    pub intracellular: f64,
}

/// The positions of one chunk of slots, as a fused pass updates them (see
/// [`ForceField::update_slots`]).
pub struct SlotPositions<'a> {
    pub double: [&'a mut [f64]; 3],
    /// The single-precision copy, to be kept equal to the rounded double positions when the
    /// kernels run in single precision (unused in double).
    pub single: [&'a mut [f32]; 3],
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

compiled_for!(chunk_avx2, "avx2,popcnt", false);
compiled_for!(chunk_avx512, "avx512f,avx512vl,avx512dq,popcnt", true);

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

/// `force += first + last` of one chunk of slots, the sums added as integers and converted
/// once; clears them.
#[inline(always)]
fn add_slot_sums_body(
    fixed: FixedPoint,
    first: &mut [[i64; 4]],
    last: Option<&mut [[i64; 4]]>,
    force: [&mut [f64]; 3],
) {
    if let Some(last) = last {
        for (t, q) in first.iter_mut().zip(last) {
            add_lanes(t, std::mem::take(q));
        }
    }
    let [x, y, z] = force;
    for (k, t) in first.iter_mut().enumerate() {
        let t = std::mem::take(t);
        x[k] += fixed.value(t[0]);
        y[k] += fixed.value(t[1]);
        z[k] += fixed.value(t[2]);
    }
}

for_each_isa! {
    fn add_slot_sums(
        fixed: FixedPoint,
        first: &mut [[i64; 4]],
        last: Option<&mut [[i64; 4]]>,
        force: [&mut [f64]; 3],
    ) = add_slot_sums_body;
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
        match precision {
            Precision::Double => gather3(
                self.slot_double.each_mut(),
                [&state.x, &state.y, &state.z],
                &list.particle_at,
                f64::of,
            ),
            Precision::Single => gather3(
                self.slot_single.each_mut(),
                [&state.x, &state.y, &state.z],
                &list.particle_at,
                f32::of,
            ),
        }
        let fixed = self.run_kernels(&state.bounds, list, pot, precision, isa);
        let chunks = list.particle_at.len().div_ceil(CHUNK);
        self.total_forces(
            fixed,
            rayon::iter::repeat_n((), chunks),
            |_, _, _, _| (),
            &mut Vec::new(),
        );
        self.copy_to_particle_order(list);
        Energies {
            intercellular: fixed.value(
                self.chunk_inter
                    .iter()
                    .fold(0i64, |a, &e| a.wrapping_add(e)),
            ),
            intracellular: self.chunk_intra.iter().sum(),
        }
    }

    /// Copies the positions into the list's slot order (both precisions for single-precision
    /// kernels), for [`ForceField::evaluate_loaded`] and [`ForceField::update_slots`].
    pub fn load(&mut self, state: &ParticleState, list: &VerletList, precision: Precision) {
        let positions = [&state.x[..], &state.y[..], &state.z[..]];
        gather3(
            self.slot_double.each_mut(),
            positions,
            &list.particle_at,
            f64::of,
        );
        if precision == Precision::Single {
            gather3(
                self.slot_single.each_mut(),
                positions,
                &list.particle_at,
                f32::of,
            );
        }
    }

    /// Writes the loaded slot positions back into particle order.
    pub fn store(&self, list: &VerletList, state: &mut ParticleState) {
        let slots = &self.slot_double;
        let slot_of = &list.slot_of;
        gather3(
            [&mut state.x, &mut state.y, &mut state.z],
            [&slots[0], &slots[1], &slots[2]],
            slot_of,
            |v| v,
        );
    }

    /// The kernels on the loaded slot positions in the box `bounds`; returns the fixed point
    /// of the intercellular sums, which [`ForceField::update_slots`] takes.
    pub fn evaluate_loaded(
        &mut self,
        bounds: &SimulationBox,
        list: &VerletList,
        pot: &Potentials,
        precision: Precision,
    ) -> Fixed {
        Fixed(self.run_kernels(bounds, list, pot, precision, Isa::best()))
    }

    /// One parallel pass over the fixed chunks of slots after [`ForceField::evaluate_loaded`]:
    /// each slot's total force (its intracellular force plus the threads' intercellular sums,
    /// which it clears) is handed to `update(chunk, force, positions, item)` with the chunk's
    /// loaded positions and the chunk's item of `items` (one per chunk), its results collected
    /// per chunk into `out`.
    pub fn update_slots<I: IndexedParallelIterator, R: Send>(
        &mut self,
        fixed: Fixed,
        items: I,
        update: impl Fn(usize, [&[f64]; 3], SlotPositions, I::Item) -> R + Sync,
        out: &mut Vec<R>,
    ) {
        self.total_forces(fixed.0, items, update, out);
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

    /// The intracellular forces and the threads' intercellular sums of the loaded slot
    /// positions in `precision`; returns the fixed point of the sums.
    fn run_kernels(
        &mut self,
        bounds: &SimulationBox,
        list: &VerletList,
        pot: &Potentials,
        precision: Precision,
        isa: Isa,
    ) -> FixedPoint {
        let n = list.particle_at.len();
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
        match precision {
            Precision::Double => {
                let slots = std::mem::take(&mut self.slot_double);
                let constants = self.run_in_slots(&slots, bounds, list, pot, isa);
                self.slot_double = slots;
                constants.fixed
            }
            Precision::Single => {
                let slots = std::mem::take(&mut self.slot_single);
                let constants = self.run_in_slots(&slots, bounds, list, pot, isa);
                self.slot_single = slots;
                constants.fixed
            }
        }
    }

    /// The pass of [`ForceField::update_slots`], preceded, with a third thread's sums and
    /// beyond, by a pass of its own for each of them that adds them into the first thread's.
    /// Each slot's sums are added as integers (associative: no bit depends on the slots or the
    /// thread count), converted once and added to the intracellular force in `slot_force`;
    /// contiguous reads, so the copy a thread on the other core wrote streams in instead of
    /// arriving line by line.
    fn total_forces<I: IndexedParallelIterator, R: Send>(
        &mut self,
        fixed: FixedPoint,
        items: I,
        update: impl Fn(usize, [&[f64]; 3], SlotPositions, I::Item) -> R + Sync,
        out: &mut Vec<R>,
    ) {
        let isa = Isa::best();
        let n = self.slot_force[0].len();
        for v in &mut self.slot_double {
            v.resize(n, 0.0);
        }
        for v in &mut self.slot_single {
            v.resize(n, 0.0);
        }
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
        let [px, py, pz] = &mut self.slot_double;
        let [qx, qy, qz] = &mut self.slot_single;
        (
            first.par_chunks_mut(CHUNK),
            last_parts,
            sx.par_chunks_mut(CHUNK),
            sy.par_chunks_mut(CHUNK),
            sz.par_chunks_mut(CHUNK),
            px.par_chunks_mut(CHUNK),
            py.par_chunks_mut(CHUNK),
            pz.par_chunks_mut(CHUNK),
            qx.par_chunks_mut(CHUNK),
            qy.par_chunks_mut(CHUNK),
            qz.par_chunks_mut(CHUNK),
            items,
        )
            .into_par_iter()
            .enumerate()
            .map(
                |(c, (total, last, x, y, z, px, py, pz, qx, qy, qz, item))| {
                    add_slot_sums(isa, fixed, total, last, [&mut *x, &mut *y, &mut *z]);
                    let positions = SlotPositions {
                        double: [px, py, pz],
                        single: [qx, qy, qz],
                    };
                    update(c, [x, y, z], positions, item)
                },
            )
            .collect_into_vec(out);
    }

    /// The total forces in particle order, and each chunk's intracellular energy summed in
    /// particle order.
    fn copy_to_particle_order(&mut self, list: &VerletList) {
        let n = list.slot_of.len();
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

    /// The kernels in precision T on the slot positions `slots`; returns the constants they ran
    /// with.
    fn run_in_slots<T: Real + Sync>(
        &mut self,
        slots: &[Vec<T>; 3],
        bounds: &SimulationBox,
        list: &VerletList,
        pot: &Potentials,
        isa: Isa,
    ) -> Constants<T> {
        let [x, y, z] = slots;
        let inputs = Inputs {
            x,
            y,
            z,
            offsets: &list.offsets,
            neighbors: &list.neighbors,
            shell_end: &list.shell_end,
            reach: list.reach(),
            constants: Constants::<T>::new(pot, bounds, self.fixed_point(pot)),
        };
        self.run_chunks(&inputs, isa, bounds.periodic.iter().any(|&p| p));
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
