//! Slabs along z and the two ways a tensor is put into them: at a point (the slab that holds an
//! atom) or along a straight segment in proportion to the segment's length in each slab (the
//! Irving–Kirkwood contour).

use serde::Serialize;

use crate::vector::Vec3;

/// `n` slabs of equal width tiling the periodic box along z: n = max(1, round(L_z / w_requested)),
/// so the actual width L_z / n is within a factor 2/3 … 2 of the request (within 1/(2n) of it
/// relatively for n ≫ 1; 3.2637 nm at 0.2 nm gives 16 slabs of 0.20398 nm). Slab k holds the
/// wrapped coordinates z − L_z ⌊z / L_z⌋ in [k w, (k + 1) w); the box origin is z = 0.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Slabs {
    pub n: usize,
    pub width_nm: f64,
    pub box_z_nm: f64,
}

impl Slabs {
    pub fn new(box_z_nm: f64, requested_width_nm: f64) -> Result<Self, String> {
        if !(box_z_nm.is_finite() && box_z_nm > 0.0) {
            return Err(format!("box z edge {box_z_nm} nm must be positive"));
        }
        if !(requested_width_nm.is_finite() && requested_width_nm > 0.0) {
            return Err(format!(
                "slab width {requested_width_nm} nm must be positive"
            ));
        }
        let n = ((box_z_nm / requested_width_nm).round() as usize).max(1);
        Ok(Self {
            n,
            width_nm: box_z_nm / n as f64,
            box_z_nm,
        })
    }

    /// Centre of slab k, nm from the box origin.
    pub fn centre_nm(&self, k: usize) -> f64 {
        (k as f64 + 0.5) * self.width_nm
    }

    /// The slab of unbounded slab coordinate `k` = ⌊z / w⌋ (periodic).
    #[inline]
    fn wrap(&self, k: i64) -> usize {
        k.rem_euclid(self.n as i64) as usize
    }

    /// The slab holding z (any z: it is wrapped into the box).
    #[inline]
    pub fn index(&self, z_nm: f64) -> usize {
        self.wrap(floor(z_nm / self.width_nm))
    }

    /// Calls `visit(k, fraction)` for each slab k that the interval [z_from, z_from + dz] of z
    /// crosses, with the fraction of the interval's length inside it; the fractions sum to 1
    /// (the last is 1 minus the others). An interval inside one slab (dz = 0 included) gives
    /// that slab with fraction 1.
    #[inline]
    pub fn overlaps(&self, z_from_nm: f64, dz_nm: f64, mut visit: impl FnMut(usize, f64)) {
        let (low, high) = if dz_nm >= 0.0 {
            (z_from_nm, z_from_nm + dz_nm)
        } else {
            (z_from_nm + dz_nm, z_from_nm)
        };
        let w = self.width_nm;
        let k_low = floor(low / w);
        let k_high = floor(high / w);
        let mut slab = self.wrap(k_low);
        if k_low == k_high {
            visit(slab, 1.0);
            return;
        }
        let length = high - low;
        let mut assigned = 0.0;
        for k in k_low..k_high {
            let overlap = ((k + 1) as f64 * w).min(high) - low.max(k as f64 * w);
            let fraction = overlap / length;
            visit(slab, fraction);
            assigned += fraction;
            slab = if slab + 1 == self.n { 0 } else { slab + 1 };
        }
        visit(slab, 1.0 - assigned);
    }
}

/// ⌊x⌋ for |x| < 2⁶³ without a libm call (`f64::floor` is one on baseline x86-64).
#[inline(always)]
fn floor(x: f64) -> i64 {
    let truncated = x as i64;
    if (truncated as f64) > x {
        truncated - 1
    } else {
        truncated
    }
}

/// The diagonal (xx, yy, zz) of a tensor summed per slab, kJ/mol.
pub type SlabDiagonals = Vec<Vec3>;

/// Adds `diagonal` to the slab holding z (a per-atom, Harasima-like assignment).
#[inline]
pub fn add_at_point(slabs: &Slabs, out: &mut [Vec3], z_nm: f64, diagonal: Vec3) {
    let slab = &mut out[slabs.index(z_nm)];
    for a in 0..3 {
        slab[a] += diagonal[a];
    }
}

/// Adds `diagonal` spread over the straight segment from z_from to z_from + dz in proportion to
/// its length in each slab (the Irving–Kirkwood contour of a pair).
#[inline]
pub fn add_along_segment(
    slabs: &Slabs,
    out: &mut [Vec3],
    z_from_nm: f64,
    dz_nm: f64,
    diagonal: Vec3,
) {
    slabs.overlaps(z_from_nm, dz_nm, |k, fraction| {
        for a in 0..3 {
            out[k][a] += fraction * diagonal[a];
        }
    });
}

/// The pair tensor diag(g ⊗ d) = (g_x d_x, g_y d_y, g_z d_z) of a force g acting across the
/// segment d = r_to − r_from, spread along that segment.
#[inline]
pub fn add_arm(slabs: &Slabs, out: &mut [Vec3], r_from: Vec3, r_to: Vec3, force: Vec3) {
    let d: Vec3 = std::array::from_fn(|a| r_to[a] - r_from[a]);
    let diagonal = std::array::from_fn(|a| force[a] * d[a]);
    add_along_segment(slabs, out, r_from[2], d[2], diagonal);
}

/// Segments shorter than this along z (nm) are split slab by slab ([`Slabs::overlaps`])
/// instead of through their end points, whose differences lose eps · w / |dz| of the tensor.
pub const SHORT_NM: f64 = 1e-6;

/// Copies of the sums that consecutive segments alternate between, so that their additions to
/// one slab need not wait for each other.
const COPIES: usize = 2;

/// Tensors of many segments, each spread along its segment by length as [`add_along_segment`]
/// does, in O(1) per segment whatever the slabs it crosses: the pair sum of a profile adds
/// millions. With C_k(z) = |(−∞, z] ∩ slab k| (w below z's slab, z − k w in it, 0 above), the
/// share of slab k of a segment from a to b is u (C_k(b) − C_k(a)) with u the tensor over
/// b − a (signed), so each end point only adds ±u (z − m w) to its own slab m and ±u w to every
/// slab below it; the second is kept as one number per end slab and summed over the slabs
/// above at the end ([`SegmentSums::add_into`]). The segments of an atom's pairs share their
/// end at the atom ([`SharedEnd`]), so that end is added once for all of them. The slabs are
/// unbounded here (a segment from an end in the box runs past its edge) and folded into the
/// box at the end.
pub struct SegmentSums<const C: usize> {
    slabs: Slabs,
    inverse_width_per_nm: f64,
    /// Unbounded slab m is box slab (m − ghost) mod n.
    ghost: usize,
    /// Unbounded slabs per copy.
    count: usize,
    /// Per copy and unbounded slab: whole tensors of short segments, and the end points'
    /// partial shares.
    within: Vec<[f64; C]>,
    /// Per copy and unbounded slab: ±u w of each end point in it, owed to every slab below.
    below: Vec<[f64; C]>,
}

/// The end, inside the box, that segments added with [`SegmentSums::add_ending_at`] share.
pub struct SharedEnd<const C: usize> {
    z_nm: f64,
    /// Its unbounded slab.
    slab: usize,
    /// Σ u of the segments so far.
    per_length: [f64; C],
}

impl<const C: usize> SegmentSums<C> {
    /// For segments no longer than `max_length_nm` along z.
    pub fn new(slabs: Slabs, max_length_nm: f64) -> Self {
        let ghost = (max_length_nm / slabs.width_nm).ceil() as usize + 1;
        let count = slabs.n + 2 * ghost;
        Self {
            slabs,
            inverse_width_per_nm: 1.0 / slabs.width_nm,
            ghost,
            count,
            within: vec![[0.0; C]; COPIES * count],
            below: vec![[0.0; C]; COPIES * count],
        }
    }

    /// The unbounded slab of z, for z within the maximum length of the box.
    #[inline]
    fn slab(&self, z_nm: f64) -> usize {
        (floor(z_nm * self.inverse_width_per_nm) + self.ghost as i64)
            .clamp(0, self.count as i64 - 1) as usize
    }

    /// An end at z (any z: it is wrapped into the box).
    #[inline]
    pub fn shared_end(&self, z_nm: f64) -> SharedEnd<C> {
        let l = self.slabs.box_z_nm;
        let z_nm = z_nm - l * floor(z_nm / l) as f64;
        SharedEnd {
            z_nm,
            slab: self.slab(z_nm),
            per_length: [0.0; C],
        }
    }

    /// Spreads `values` along the segment from end.z − dz to end.z (|dz| within the maximum
    /// length).
    #[inline(always)]
    pub fn add_ending_at(&mut self, end: &mut SharedEnd<C>, dz_nm: f64, values: [f64; C]) {
        let start = end.z_nm - dz_nm;
        if dz_nm.abs() < SHORT_NM {
            // Box slab k is unbounded slab k + ghost, which folds back to k.
            let (within, ghost) = (&mut self.within, self.ghost);
            self.slabs.overlaps(start, dz_nm, |k, fraction| {
                add_to(&mut within[k + ghost], values, fraction);
            });
            return;
        }
        self.add_per_length(end, dz_nm, values.map(|x| x / dz_nm), 0);
    }

    /// [`SegmentSums::add_ending_at`] of a segment at least [`SHORT_NM`] long, given its tensor
    /// per unit length u = values / dz, into the copy of the sums that `lane` (0, 1, …: the
    /// segment's position in a batch) picks.
    #[inline(always)]
    pub fn add_per_length(
        &mut self,
        end: &mut SharedEnd<C>,
        dz_nm: f64,
        per_length: [f64; C],
        lane: usize,
    ) {
        let start = end.z_nm - dz_nm;
        add_to(&mut end.per_length, per_length, 1.0);
        let slab = self.slab(start);
        let w = self.slabs.width_nm;
        let phi = start - (slab as f64 - self.ghost as f64) * w;
        let at = (lane % COPIES) * self.count + slab;
        add_to(&mut self.within[at], per_length, -phi);
        add_to(&mut self.below[at], per_length, -w);
    }

    /// Adds the shared end of the segments added to it.
    #[inline]
    pub fn close(&mut self, end: SharedEnd<C>) {
        let w = self.slabs.width_nm;
        let phi = end.z_nm - (end.slab as f64 - self.ghost as f64) * w;
        add_to(&mut self.within[end.slab], end.per_length, phi);
        add_to(&mut self.below[end.slab], end.per_length, w);
    }

    /// Adds the shares, folded into the box's slabs, to `outs` (C = 3 · outs.len()).
    pub fn add_into(&self, outs: &mut [&mut [Vec3]]) {
        let n = self.slabs.n;
        for copy in 0..COPIES {
            let within = &self.within[copy * self.count..(copy + 1) * self.count];
            let below = &self.below[copy * self.count..(copy + 1) * self.count];
            let mut owed = [0.0; C];
            for m in (0..self.count).rev() {
                let k = (m + n * self.ghost - self.ghost) % n;
                for c in 0..C {
                    outs[c / 3][k][c % 3] += within[m][c] + owed[c];
                }
                add_to(&mut owed, below[m], 1.0);
            }
        }
    }
}

#[inline(always)]
fn add_to<const C: usize>(sum: &mut [f64; C], values: [f64; C], factor: f64) {
    for c in 0..C {
        sum[c] += factor * values[c];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_slab_count_rounds_the_box_over_the_width() {
        let slabs = Slabs::new(3.2637, 0.2).unwrap();
        assert_eq!(slabs.n, 16);
        assert!((slabs.width_nm - 3.2637 / 16.0).abs() < 1e-15);
        assert_eq!(Slabs::new(0.05, 0.2).unwrap().n, 1);
        assert!(Slabs::new(1.0, 0.0).is_err());
    }

    #[test]
    fn points_wrap_into_the_box() {
        let slabs = Slabs::new(2.0, 0.5).unwrap();
        assert_eq!(slabs.index(0.1), 0);
        assert_eq!(slabs.index(1.9), 3);
        assert_eq!(slabs.index(-0.1), 3);
        assert_eq!(slabs.index(2.6), 1);
    }

    #[test]
    fn a_segment_is_shared_by_length_and_across_the_boundary() {
        let slabs = Slabs::new(2.0, 0.5).unwrap();
        let mut out = vec![[0.0; 3]; 4];
        // From z = 1.9 up by 0.8: 0.1 in slab 3, then 0.5 in slab 0 (wrapped), 0.2 in slab 1.
        add_along_segment(&slabs, &mut out, 1.9, 0.8, [8.0, 0.0, 1.0]);
        assert!((out[3][0] - 8.0 * 0.125).abs() < 1e-12, "{out:?}");
        assert!((out[0][0] - 8.0 * 0.625).abs() < 1e-12, "{out:?}");
        assert!((out[1][0] - 8.0 * 0.25).abs() < 1e-12, "{out:?}");
        assert_eq!(out[2], [0.0; 3]);
        // Downwards gives the same shares.
        let mut down = vec![[0.0; 3]; 4];
        add_along_segment(&slabs, &mut down, 2.7, -0.8, [8.0, 0.0, 1.0]);
        for (a, b) in out.iter().zip(&down) {
            assert!((a[0] - b[0]).abs() < 1e-12 && (a[2] - b[2]).abs() < 1e-12);
        }
        let total: f64 = out.iter().map(|t| t[2]).sum();
        assert!((total - 1.0).abs() < 1e-15);
    }

    /// Segments of every kind (inside one slab, across several, across the box edge from
    /// either end, ending far outside the box, shorter than [`SHORT_NM`] across a boundary)
    /// give through [`SegmentSums`] the shares of [`add_along_segment`].
    #[test]
    fn segment_sums_share_like_segments_one_by_one() {
        let slabs = Slabs::new(3.1, 0.2).unwrap();
        let mut one_by_one = vec![[0.0; 3]; slabs.n];
        let mut sums = SegmentSums::<3>::new(slabs, 1.2);
        let mut state = 12345u64;
        let mut uniform = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut segments = vec![
            (0.05, 0.1),
            (3.05, 0.3),
            (0.1, -0.4),
            (-7.0, 1.19),
            (12.5, -1.2),
            (0.2 - 1e-7, 2e-7),
            (0.2 + 1e-7, 2e-7),
            (0.0, 0.0),
        ];
        for _ in 0..2_000 {
            segments.push((20.0 * uniform() - 10.0, 2.4 * uniform() - 1.2));
        }
        // Segments in groups that share an end, as an atom's pairs do.
        for group in segments.chunks(3) {
            let mut end = sums.shared_end(group[0].0);
            for &(_, dz) in group {
                let values = [1.0 + uniform(), -2.0 * uniform(), 3.0];
                add_along_segment(&slabs, &mut one_by_one, group[0].0 - dz, dz, values);
                sums.add_ending_at(&mut end, dz, values);
            }
            sums.close(end);
        }
        let mut folded = vec![[0.0; 3]; slabs.n];
        sums.add_into(&mut [&mut folded]);
        for (a, b) in one_by_one.iter().zip(&folded) {
            for c in 0..3 {
                assert!((a[c] - b[c]).abs() < 1e-11, "{a:?} against {b:?}");
            }
        }
    }
}
