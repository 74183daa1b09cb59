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
//! The result is exactly that of the classic O(k·#P) algorithm, computed the bucket way
//! (QuickFPS, Han et al. 2023): the points are split by a k-d tree into buckets of at most
//! [`BUCKET`] points, each bucket keeps its bounding box and the largest distance-to-samples of
//! its points, and a new sample only visits the buckets whose box is closer to it than that
//! largest distance — the others cannot change. Late in the sampling almost every bucket is
//! skipped.

use glam::DVec3;

use crate::{GeomError, Result};

/// Largest bucket; at 64–256 the box tests and the per-bucket scans balance.
const BUCKET: usize = 128;

/// The result of [`farthest_point_sampling`].
#[derive(Clone, Debug, PartialEq)]
pub struct FpsSample {
    /// `k` distinct point indices in the order chosen.
    pub indices: Vec<u32>,
    /// `k` distances to the previously chosen set at the time of choice (first is ∞).
    pub distances: Vec<f64>,
}

/// A k-d tree leaf: a contiguous range of the reordered points.
struct Bucket {
    start: usize,
    end: usize,
    min: DVec3,
    max: DVec3,
    /// Largest squared distance-to-samples in the bucket and the slot holding it.
    far_d2: f64,
    far_slot: usize,
}

/// Points reordered so that every bucket is contiguous, in structure-of-arrays form.
struct Buckets {
    xyz: [Vec<f64>; 3],
    /// Original index of every slot, and the slot of every original index.
    original: Vec<u32>,
    slot_of: Vec<u32>,
    d2: Vec<f64>,
    buckets: Vec<Bucket>,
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
    if let Some(i) = points.iter().position(|p| !p.is_finite()) {
        return Err(GeomError::InvalidArgument {
            name: "points",
            message: format!("point {i} is not finite: {}", points[i]),
        });
    }
    let mut b = Buckets::new(points);
    let mut indices = Vec::with_capacity(k);
    let mut distances = Vec::with_capacity(k);
    let (mut current, mut current_d2) = (start, f64::INFINITY);
    for _ in 0..k {
        indices.push(current as u32);
        distances.push(current_d2.sqrt());
        (current_d2, current) = b.add_sample(points[current], current);
    }
    Ok(FpsSample { indices, distances })
}

impl Buckets {
    fn new(points: &[DVec3]) -> Self {
        let mut order: Vec<u32> = (0..points.len() as u32).collect();
        let mut ranges = Vec::new();
        split(points, &mut order, 0, &mut ranges);
        let xyz = std::array::from_fn(|a| order.iter().map(|&i| points[i as usize][a]).collect());
        let buckets = ranges
            .into_iter()
            .map(|(start, end)| {
                let (min, max) = order[start..end]
                    .iter()
                    .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &i| {
                        (lo.min(points[i as usize]), hi.max(points[i as usize]))
                    });
                Bucket {
                    start,
                    end,
                    min,
                    max,
                    far_d2: f64::INFINITY,
                    far_slot: start,
                }
            })
            .collect();
        let mut slot_of = vec![0u32; points.len()];
        for (slot, &o) in order.iter().enumerate() {
            slot_of[o as usize] = slot as u32;
        }
        Self {
            xyz,
            d2: vec![f64::INFINITY; points.len()],
            original: order,
            slot_of,
            buckets,
        }
    }

    /// Records `sample` (original index `index`, at position `c`) and returns the next sample:
    /// the largest remaining squared distance and its original index.
    fn add_sample(&mut self, c: DVec3, index: usize) -> (f64, usize) {
        // Chosen points hold −∞ so they are never chosen again, even when every remaining
        // point coincides with a chosen one.
        let slot = self.slot_of[index] as usize;
        self.d2[slot] = f64::NEG_INFINITY;
        let mut best = (f64::NEG_INFINITY, u32::MAX);
        for bucket in &mut self.buckets {
            let nearest = c.clamp(bucket.min, bucket.max);
            let touched = (bucket.start..bucket.end).contains(&slot);
            if touched || nearest.distance_squared(c) < bucket.far_d2 {
                let range = bucket.start..bucket.end;
                let (xs, ys, zs) = (
                    &self.xyz[0][range.clone()],
                    &self.xyz[1][range.clone()],
                    &self.xyz[2][range.clone()],
                );
                let d = &mut self.d2[range.clone()];
                for (((&x, &y), &z), di) in xs.iter().zip(ys).zip(zs).zip(d.iter_mut()) {
                    let (dx, dy, dz) = (x - c.x, y - c.y, z - c.z);
                    let d2 = dx * dx + dy * dy + dz * dz;
                    *di = if d2 < *di { d2 } else { *di };
                }
                let (mut far_d2, mut far_slot) = (f64::NEG_INFINITY, bucket.start);
                for (s, &v) in d.iter().enumerate() {
                    let s = bucket.start + s;
                    if v > far_d2 || (v == far_d2 && self.original[s] < self.original[far_slot]) {
                        (far_d2, far_slot) = (v, s);
                    }
                }
                (bucket.far_d2, bucket.far_slot) = (far_d2, far_slot);
            }
            let o = self.original[bucket.far_slot];
            if bucket.far_d2 > best.0 || (bucket.far_d2 == best.0 && o < best.1) {
                best = (bucket.far_d2, o);
            }
        }
        (best.0, best.1 as usize)
    }
}

/// Splits `order[..]` (original indices; `offset` is its position in the full order) at the
/// median of the widest axis until buckets hold at most [`BUCKET`] points.
fn split(points: &[DVec3], order: &mut [u32], offset: usize, out: &mut Vec<(usize, usize)>) {
    if order.len() <= BUCKET {
        out.push((offset, offset + order.len()));
        return;
    }
    let (lo, hi) = order
        .iter()
        .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &i| {
            (lo.min(points[i as usize]), hi.max(points[i as usize]))
        });
    let axis = (hi - lo).max_position();
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |&a, &b| {
        points[a as usize][axis]
            .total_cmp(&points[b as usize][axis])
            .then(a.cmp(&b))
    });
    let (left, right) = order.split_at_mut(mid);
    split(points, left, offset, out);
    split(points, right, offset + mid, out);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The textbook algorithm, as the reference.
    fn plain(points: &[DVec3], k: usize, start: usize) -> Vec<u32> {
        let mut d = vec![f64::INFINITY; points.len()];
        let mut out = vec![start as u32];
        d[start] = f64::NEG_INFINITY;
        while out.len() < k {
            let c = points[*out.last().unwrap() as usize];
            let mut best = (f64::NEG_INFINITY, 0);
            for (i, p) in points.iter().enumerate() {
                d[i] = d[i].min(p.distance_squared(c));
                if d[i] > best.0 {
                    best = (d[i], i);
                }
            }
            d[best.1] = f64::NEG_INFINITY;
            out.push(best.1 as u32);
        }
        out
    }

    #[test]
    fn picks_extremes_of_a_line() {
        let p: Vec<DVec3> = (0..11).map(|i| DVec3::X * i as f64).collect();
        let s = farthest_point_sampling(&p, 3, 0).unwrap();
        assert_eq!(s.indices, vec![0, 10, 5]);
        assert_eq!(s.distances[1..], [10.0, 5.0]);
    }

    #[test]
    fn buckets_match_the_plain_algorithm_including_ties() {
        // A grid has many exact ties: the smallest-index rule must survive the bucketing.
        let p: Vec<DVec3> = (0..20_000)
            .map(|i| DVec3::new((i % 200) as f64, (i / 200) as f64, ((i * 7) % 3) as f64))
            .collect();
        let s = farthest_point_sampling(&p, 300, 7).unwrap();
        assert_eq!(s.indices, plain(&p, 300, 7));
    }

    #[test]
    fn duplicates_still_give_distinct_indices() {
        let p = vec![DVec3::ZERO; 300];
        let s = farthest_point_sampling(&p, 300, 2).unwrap();
        let mut expect: Vec<u32> = (0..300).filter(|&i| i != 2).collect();
        expect.insert(0, 2);
        assert_eq!(s.indices, expect);
        assert!(farthest_point_sampling(&p, 301, 0).is_err());
        assert!(farthest_point_sampling(&p, 1, 300).is_err());
        assert!(farthest_point_sampling(&[DVec3::NAN], 1, 0).is_err());
    }
}
