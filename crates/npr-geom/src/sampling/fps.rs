//! Farthest point sampling.
//!
//! Inputs:
//! - `P  #P by 3` points
//! - `k` number of samples (`k ≤ #P`)
//! - `start` index of the first sample (deterministic; the paper's code starts at 0)
//!
//! Output:
//! - `I  k` distinct indices into `P`, `I[0] = start`, each next one the point farthest from all
//!   earlier ones (ties go to the smallest index)
//! - `D  k` the distance of each sample to the earlier ones at the time it was chosen
//!   (`D[0] = ∞`); non-increasing
//!
//! The classic O(k·#P) algorithm on a structure-of-arrays copy of the points; for large inputs
//! each step's distance update and arg-max run on fixed chunks in parallel, and the chunked
//! reduction keeps the smallest-index tie rule, so the result does not depend on the thread count.

use glam::DVec3;
use rayon::prelude::*;

use crate::{GeomError, Result};

/// Chunk of points one task updates per step; large enough to amortize task overhead.
const CHUNK: usize = 8192;
/// Below this many points the sequential loop is faster than spawning tasks.
const PARALLEL_MIN_POINTS: usize = 3 * CHUNK;

/// The result of [`farthest_point_sampling`].
#[derive(Clone, Debug, PartialEq)]
pub struct FpsSample {
    /// `k` distinct point indices in the order chosen.
    pub indices: Vec<u32>,
    /// `k` distances to the previously chosen set at the time of choice (first is ∞).
    pub distances: Vec<f64>,
}

/// Chooses `k` points by farthest point sampling from `start`; see the module documentation.
pub fn farthest_point_sampling(points: &[DVec3], k: usize, start: usize) -> Result<FpsSample> {
    if k > points.len() {
        return Err(GeomError::InvalidArgument {
            name: "k",
            message: format!("cannot sample {k} distinct points from {}", points.len()),
        });
    }
    if k == 0 {
        return Ok(FpsSample {
            indices: vec![],
            distances: vec![],
        });
    }
    if start >= points.len() {
        return Err(GeomError::InvalidArgument {
            name: "start",
            message: format!(
                "start index {start} is out of range for {} points",
                points.len()
            ),
        });
    }
    let soa: [Vec<f64>; 3] = std::array::from_fn(|a| points.iter().map(|p| p[a]).collect());
    // Squared distance of every point to the chosen set; chosen points hold −∞ so that they are
    // never chosen again, even when every remaining point coincides with a chosen one.
    let mut min_d2 = vec![f64::INFINITY; points.len()];
    let mut indices = Vec::with_capacity(k);
    let mut distances = Vec::with_capacity(k);
    let mut current = start;
    let mut current_d2 = f64::INFINITY;
    for _ in 0..k {
        indices.push(current as u32);
        distances.push(current_d2.sqrt());
        min_d2[current] = f64::NEG_INFINITY;
        let c = points[current];
        let best = if points.len() >= PARALLEL_MIN_POINTS {
            min_d2
                .par_chunks_mut(CHUNK)
                .enumerate()
                .map(|(i, d)| {
                    let o = i * CHUNK;
                    update_chunk(c, &soa[0][o..], &soa[1][o..], &soa[2][o..], d, o)
                })
                .reduce(|| (f64::NEG_INFINITY, usize::MAX), better)
        } else {
            update_chunk(c, &soa[0], &soa[1], &soa[2], &mut min_d2, 0)
        };
        (current_d2, current) = best;
    }
    Ok(FpsSample { indices, distances })
}

/// Lowers `d` with the squared distances to `c` and returns the (max, index) of the chunk.
fn update_chunk(
    c: DVec3,
    xs: &[f64],
    ys: &[f64],
    zs: &[f64],
    d: &mut [f64],
    offset: usize,
) -> (f64, usize) {
    let mut best = (f64::NEG_INFINITY, usize::MAX);
    for (i, (((&x, &y), &z), di)) in xs.iter().zip(ys).zip(zs).zip(d.iter_mut()).enumerate() {
        let (dx, dy, dz) = (x - c.x, y - c.y, z - c.z);
        let d2 = dx * dx + dy * dy + dz * dz;
        if d2 < *di {
            *di = d2;
        }
        if *di > best.0 {
            best = (*di, offset + i);
        }
    }
    best
}

/// The larger distance; on a tie the smaller index.
fn better(a: (f64, usize), b: (f64, usize)) -> (f64, usize) {
    if b.0 > a.0 || (b.0 == a.0 && b.1 < a.1) {
        b
    } else {
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn picks_extremes_of_a_line() {
        let p: Vec<DVec3> = (0..11).map(|i| DVec3::X * i as f64).collect();
        let s = farthest_point_sampling(&p, 3, 0).unwrap();
        assert_eq!(s.indices, vec![0, 10, 5]);
        assert_eq!(s.distances[1..], [10.0, 5.0]);
    }

    #[test]
    fn parallel_matches_sequential() {
        // A grid has many exact ties: the smallest-index rule must survive chunking.
        let p: Vec<DVec3> = (0..40_000)
            .map(|i| DVec3::new((i % 200) as f64, (i / 200) as f64, 0.0))
            .collect();
        let par = farthest_point_sampling(&p, 64, 7).unwrap();
        let mut d = vec![f64::INFINITY; p.len()];
        let mut seq = vec![7usize];
        d[7] = f64::NEG_INFINITY;
        let soa: [Vec<f64>; 3] = std::array::from_fn(|a| p.iter().map(|q| q[a]).collect());
        for _ in 1..64 {
            let c = p[*seq.last().unwrap()];
            let (_, i) = update_chunk(c, &soa[0], &soa[1], &soa[2], &mut d, 0);
            d[i] = f64::NEG_INFINITY;
            seq.push(i);
        }
        assert_eq!(
            par.indices,
            seq.iter().map(|&i| i as u32).collect::<Vec<_>>()
        );
    }

    #[test]
    fn duplicates_still_give_distinct_indices() {
        let p = vec![DVec3::ZERO; 5];
        let s = farthest_point_sampling(&p, 5, 2).unwrap();
        assert_eq!(s.indices, vec![2, 0, 1, 3, 4]);
        assert!(farthest_point_sampling(&p, 6, 0).is_err());
        assert!(farthest_point_sampling(&p, 1, 5).is_err());
    }
}
