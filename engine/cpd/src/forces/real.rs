//! The floating-point type of a kernel (f64 or f32), with the AVX-512 compaction of each.

use super::avx512;
use super::kernel::{Inputs, PairBuffer};
use std::ops::{Add, AddAssign, Div, Mul, Sub, SubAssign};

/// The floating-point type of a kernel.
pub(super) trait Real:
    Copy
    + PartialOrd
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + AddAssign
    + SubAssign
{
    const ZERO: Self;
    const ONE: Self;
    fn of(v: f64) -> Self;
    fn wide(self) -> f64;
    fn sqrt(self) -> Self;
    /// Round half to even (the rounding of the vector instructions).
    fn round(self) -> Self;
    /// Lanes of one AVX-512 register.
    #[cfg(target_arch = "x86_64")]
    const GROUP: usize;
    /// The AVX-512 form of the scalar compaction in `intercellular`: appends the pairs of `js`
    /// (at most `GROUP`) within r_c to `buf` at `count` and returns the new count. Writes up
    /// to `GROUP` slots past the count.
    ///
    /// # Safety
    /// The CPU must have AVX-512F and AVX-512VL, every index of `js` must be in range of the
    /// positions, and `buf` must have `GROUP` free slots at `count`.
    #[cfg(target_arch = "x86_64")]
    unsafe fn compact_avx512<const PERIODIC: bool>(
        inp: &Inputs<Self>,
        at: [Self; 3],
        js: &[u32],
        buf: &mut PairBuffer<Self>,
        count: usize,
    ) -> usize;
}

impl Real for f64 {
    const ZERO: f64 = 0.0;
    const ONE: f64 = 1.0;
    #[inline(always)]
    fn of(v: f64) -> f64 {
        v
    }
    #[inline(always)]
    fn wide(self) -> f64 {
        self
    }
    #[inline(always)]
    fn sqrt(self) -> f64 {
        f64::sqrt(self)
    }
    #[inline(always)]
    fn round(self) -> f64 {
        f64::round_ties_even(self)
    }
    #[cfg(target_arch = "x86_64")]
    const GROUP: usize = 8;
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn compact_avx512<const PERIODIC: bool>(
        inp: &Inputs<f64>,
        at: [f64; 3],
        js: &[u32],
        buf: &mut PairBuffer<f64>,
        count: usize,
    ) -> usize {
        // SAFETY: forwarded from the caller.
        unsafe { avx512::compact_f64::<PERIODIC>(inp, at, js, buf, count) }
    }
}

impl Real for f32 {
    const ZERO: f32 = 0.0;
    const ONE: f32 = 1.0;
    #[inline(always)]
    fn of(v: f64) -> f32 {
        v as f32
    }
    #[inline(always)]
    fn wide(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn sqrt(self) -> f32 {
        f32::sqrt(self)
    }
    #[inline(always)]
    fn round(self) -> f32 {
        f32::round_ties_even(self)
    }
    #[cfg(target_arch = "x86_64")]
    const GROUP: usize = 16;
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn compact_avx512<const PERIODIC: bool>(
        inp: &Inputs<f32>,
        at: [f32; 3],
        js: &[u32],
        buf: &mut PairBuffer<f32>,
        count: usize,
    ) -> usize {
        // SAFETY: forwarded from the caller.
        unsafe { avx512::compact_f32::<PERIODIC>(inp, at, js, buf, count) }
    }
}

/// `if a > b { a } else { b }`: one max instruction (no NaN special case).
#[inline(always)]
pub(super) fn above<T: Real>(a: T, b: T) -> T {
    if a > b { a } else { b }
}
