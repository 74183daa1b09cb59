//! k-nearest-neighbour queries on a k-d tree.
//!
//! Inputs:
//! - `P  #P by 3` indexed points (built once into a [`KnnIndex`])
//! - `Q  #Q by 3` query points, `k ≤ #P`
//!
//! Output ([`Neighbours`]):
//! - `I  #Q by k` indices into `P`, row-major, each row sorted by increasing distance
//! - `D  #Q by k` the matching Euclidean distances
//!
//! Queries run in parallel over the query points; nothing of size `#Q × #P` is ever built.

use std::num::NonZeroUsize;

use glam::DVec3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

use crate::{GeomError, Result};

/// A k-d tree over a fixed point set.
pub struct KnnIndex {
    tree: ImmutableKdTree<f64, 3>,
    len: usize,
}

impl std::fmt::Debug for KnnIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KnnIndex")
            .field("len", &self.len)
            .finish_non_exhaustive()
    }
}

/// The result of [`KnnIndex::query`]: `#Q by k` indices and distances, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Neighbours {
    /// Neighbours per query.
    pub k: usize,
    /// `#Q·k` indices into the indexed points.
    pub indices: Vec<u32>,
    /// `#Q·k` Euclidean distances, ascending within each row.
    pub distances: Vec<f64>,
}

impl Neighbours {
    /// Number of queries.
    pub fn query_count(&self) -> usize {
        self.indices.len().checked_div(self.k).unwrap_or(0)
    }

    /// Indices of the neighbours of query `q`.
    pub fn of(&self, q: usize) -> &[u32] {
        &self.indices[q * self.k..(q + 1) * self.k]
    }
}

impl KnnIndex {
    /// Builds the index; fails on an empty or non-finite point set.
    pub fn new(points: &[DVec3]) -> Result<Self> {
        if points.is_empty() {
            return Err(GeomError::InvalidArgument {
                name: "points",
                message: "cannot build a nearest-neighbour index over no points".into(),
            });
        }
        if let Some(i) = points.iter().position(|p| !p.is_finite()) {
            return Err(GeomError::InvalidArgument {
                name: "points",
                message: format!("point {i} is not finite: {}", points[i]),
            });
        }
        let coords: Vec<[f64; 3]> = points.iter().map(|p| p.to_array()).collect();
        Ok(Self {
            tree: ImmutableKdTree::new_from_slice(&coords),
            len: points.len(),
        })
    }

    /// Number of indexed points.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the index is empty (never: construction rejects empty sets).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The `k` nearest indexed points of every query point.
    pub fn query(&self, queries: &[DVec3], k: usize) -> Result<Neighbours> {
        let qty = NonZeroUsize::new(k)
            .filter(|_| k <= self.len)
            .ok_or_else(|| GeomError::InvalidArgument {
                name: "k",
                message: format!(
                    "k = {k} neighbours requested from {} points; need 1 ≤ k ≤ {}",
                    self.len, self.len
                ),
            })?;
        if let Some(i) = queries.iter().position(|p| !p.is_finite()) {
            return Err(GeomError::InvalidArgument {
                name: "queries",
                message: format!("query {i} is not finite: {}", queries[i]),
            });
        }
        let mut indices = vec![0u32; queries.len() * k];
        let mut distances = vec![0f64; queries.len() * k];
        indices
            .par_chunks_mut(k)
            .zip(distances.par_chunks_mut(k))
            .zip(queries.par_iter())
            .with_min_len(256)
            .for_each(|((idx, dist), q)| {
                let found = self.tree.nearest_n::<SquaredEuclidean>(&q.to_array(), qty);
                for ((i, d), n) in idx.iter_mut().zip(dist.iter_mut()).zip(found) {
                    *i = n.item as u32;
                    *d = n.distance.sqrt();
                }
            });
        Ok(Neighbours {
            k,
            indices,
            distances,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_neighbours_on_a_line() {
        let p: Vec<DVec3> = (0..10).map(|i| DVec3::X * i as f64).collect();
        let idx = KnnIndex::new(&p).unwrap();
        let n = idx.query(&[DVec3::X * 3.2], 3).unwrap();
        assert_eq!(n.of(0), &[3, 4, 2]);
        assert!((n.distances[0] - 0.2).abs() < 1e-12);
        assert!(idx.query(&[DVec3::ZERO], 11).is_err());
        assert!(idx.query(&[DVec3::ZERO], 0).is_err());
        assert!(KnnIndex::new(&[]).is_err());
    }
}
