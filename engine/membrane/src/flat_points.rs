//! Serde for points of any dimension `D` (`Vec<[T; D]>`), which serde's array impls (sizes 0
//! to 32, not const generic) do not cover: each point list is written as one flat list of its
//! coordinates, the form a checkpoint of an observable's accumulators stores.

use std::collections::VecDeque;

use serde::de::Error;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

fn unflatten<T: Copy, const D: usize, E: Error>(flat: Vec<T>) -> Result<Vec<[T; D]>, E> {
    if !flat.len().is_multiple_of(D) {
        return Err(E::custom(format!(
            "{} coordinates are not a whole number of {D}-dimensional points",
            flat.len()
        )));
    }
    Ok(flat
        .chunks_exact(D)
        .map(|c| std::array::from_fn(|d| c[d]))
        .collect())
}

/// `#[serde(with = "crate::flat_points")]` on a `Vec<[T; D]>`.
pub fn serialize<S: Serializer, T: Serialize, const D: usize>(
    points: &[[T; D]],
    serializer: S,
) -> Result<S::Ok, S::Error> {
    serializer.collect_seq(points.iter().flatten())
}

pub fn deserialize<'de, De, T, const D: usize>(deserializer: De) -> Result<Vec<[T; D]>, De::Error>
where
    De: Deserializer<'de>,
    T: Deserialize<'de> + Copy,
{
    unflatten(Vec::<T>::deserialize(deserializer)?)
}

/// `#[serde(with = "crate::flat_points::frames")]` on a `VecDeque<Vec<[T; D]>>` (a window of
/// frames of points).
pub mod frames {
    use super::*;

    pub fn serialize<S: Serializer, T: Serialize, const D: usize>(
        frames: &VecDeque<Vec<[T; D]>>,
        serializer: S,
    ) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(frames.iter().map(|f| Flat(f)))
    }

    pub fn deserialize<'de, De, T, const D: usize>(
        deserializer: De,
    ) -> Result<VecDeque<Vec<[T; D]>>, De::Error>
    where
        De: Deserializer<'de>,
        T: Deserialize<'de> + Copy,
    {
        Vec::<Vec<T>>::deserialize(deserializer)?
            .into_iter()
            .map(unflatten)
            .collect()
    }
}

/// A borrowed point list that serializes flat.
struct Flat<'a, T, const D: usize>(&'a [[T; D]]);

impl<T: Serialize, const D: usize> Serialize for Flat<'_, T, D> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_seq(self.0.iter().flatten())
    }
}
