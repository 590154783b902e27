//! Slabs along z, measured from the origin of the profiles' frame (the bilayer centre, or a
//! supported bilayer's silica): bin k covers [k w, (k + 1) w), so z = 0 is a bin edge and, from
//! the bilayer centre, the bins of the two leaflets mirror each other. The range grows as frames
//! with taller boxes arrive (NPT), so no range has to be guessed in advance.

use crate::error::AnalysisError;
use serde::{Deserialize, Serialize};

/// Per-slab accumulators of type `T`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ZBins<T: Clone> {
    width_nm: f64,
    /// The bin index k of `values[0]`.
    first: i64,
    values: Vec<T>,
    empty: T,
}

impl<T: Clone> ZBins<T> {
    /// Bins of `width_nm`, each starting as `empty`.
    pub fn new(width_nm: f64, empty: T) -> Result<Self, AnalysisError> {
        if !(width_nm.is_finite() && width_nm > 0.0) {
            return Err(AnalysisError::Parameter(format!(
                "bin width {width_nm} nm must be positive and finite"
            )));
        }
        Ok(Self {
            width_nm,
            first: 0,
            values: Vec::new(),
            empty,
        })
    }

    pub fn width_nm(&self) -> f64 {
        self.width_nm
    }

    /// The index of the bin holding z.
    #[inline]
    pub fn index(&self, z_nm: f64) -> i64 {
        (z_nm / self.width_nm).floor() as i64
    }

    /// The bin indices the window [low, high) of z overlaps (a box's height in the profiles'
    /// frame, [`crate::frame::BilayerFrame::profile_window_nm`]).
    pub fn indices_in(&self, (low, high): (f64, f64)) -> std::ops::RangeInclusive<i64> {
        self.index(low)..=((high / self.width_nm).ceil() as i64 - 1)
    }

    /// The length of bin k inside the window [low, high).
    pub fn overlap_nm(&self, k: i64, (low, high): (f64, f64)) -> f64 {
        let from = (k as f64 * self.width_nm).max(low);
        let to = ((k + 1) as f64 * self.width_nm).min(high);
        (to - from).max(0.0)
    }

    /// Extends the bins to cover the window [low, high).
    pub fn cover(&mut self, window: (f64, f64)) {
        let range = self.indices_in(window);
        self.cover_indices(*range.start(), *range.end());
    }

    fn cover_indices(&mut self, low: i64, high: i64) {
        if self.values.is_empty() {
            self.first = low;
            self.values = vec![self.empty.clone(); (high - low + 1) as usize];
            return;
        }
        if low < self.first {
            let mut grown = vec![self.empty.clone(); (self.first - low) as usize];
            grown.append(&mut self.values);
            self.values = grown;
            self.first = low;
        }
        let last = self.first + self.values.len() as i64 - 1;
        if high > last {
            self.values
                .resize((high - self.first + 1) as usize, self.empty.clone());
        }
    }

    /// The accumulator of bin k, growing the bins if needed.
    #[inline]
    pub fn at_mut(&mut self, k: i64) -> &mut T {
        if self.values.is_empty() || k < self.first || k >= self.first + self.values.len() as i64 {
            self.cover_indices(k, k);
        }
        &mut self.values[(k - self.first) as usize]
    }

    /// The accumulator of the bin holding z.
    #[inline]
    pub fn at_z_mut(&mut self, z_nm: f64) -> &mut T {
        self.at_mut(self.index(z_nm))
    }

    /// The bins in order of z, each with its centre (nm).
    pub fn iter(&self) -> impl Iterator<Item = (f64, &T)> {
        self.values.iter().enumerate().map(|(i, v)| {
            (
                (self.first + i as i64) as f64 * self.width_nm + 0.5 * self.width_nm,
                v,
            )
        })
    }

    /// The bin centres, nm.
    pub fn centres_nm(&self) -> Vec<f64> {
        self.iter().map(|(z, _)| z).collect()
    }

    /// The bins' values mapped by `f`, in order of z.
    pub fn map<U>(&self, f: impl FnMut(&T) -> U) -> Vec<U> {
        self.values.iter().map(f).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_cover_windows_and_grow() {
        let mut bins = ZBins::new(0.1, 0u32).unwrap();
        bins.cover((-0.5, 0.5));
        assert_eq!(bins.centres_nm().len(), 10);
        assert!((bins.centres_nm()[0] + 0.45).abs() < 1e-12);
        *bins.at_z_mut(0.05) += 1;
        bins.cover((-0.625, 0.625));
        let centres = bins.centres_nm();
        assert_eq!(centres.len(), 14);
        assert!((centres[0] + 0.65).abs() < 1e-12);
        assert!((bins.overlap_nm(-7, (-0.625, 0.625)) - 0.025).abs() < 1e-12);
        // A window off the origin (a supported bilayer's frame).
        bins.cover((0.3, 1.55));
        assert!((bins.centres_nm().last().unwrap() - 1.55).abs() < 1e-12);
        assert!((bins.overlap_nm(3, (0.32, 1.55)) - 0.08).abs() < 1e-12);
        assert_eq!(bins.map(|&v| v).iter().sum::<u32>(), 1);
        assert_eq!(*bins.at_z_mut(0.05), 1);
        assert!(ZBins::new(0.0, 0u32).is_err());
        assert!(ZBins::new(f64::NAN, 0u32).is_err());
    }
}
