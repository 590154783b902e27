//! A parallel map whose results keep the order of their inputs, for the terms whose sums must
//! be taken in a fixed order (the same bits on any number of threads).

use rayon::prelude::*;

/// Inputs per parallel task of [`map_in_order`].
const BLOCK: usize = 1024;

/// `f` of every item, in parallel, in the order of `items`. Collected in blocks of [`BLOCK`]:
/// one vector of every result, allocated anew at each force evaluation, cost the excluded-pair
/// correction more time than its arithmetic (`BENCHMARKS.md`, issue 18's second round).
pub fn map_in_order<T: Sync, R: Send>(
    items: &[T],
    f: impl Fn(&T) -> R + Sync + Send,
) -> impl Iterator<Item = R> {
    let blocks: Vec<Vec<R>> = items
        .par_chunks(BLOCK)
        .map(|block| block.iter().map(&f).collect())
        .collect();
    blocks.into_iter().flatten()
}
