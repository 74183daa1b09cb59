//! Linear blend skinning with sparse per-vertex weights.
//!
//! - `V  #V by 3` rest positions
//! - [`SkinWeights`]: for each vertex a list of `(bone, weight)` (compressed rows), `#V` rows
//! - `T  #B` affine bone transforms ([`DAffine3`], rest → posed, column-vector convention)
//!
//! `v'_i = Σ_b w_ib · T_b(v_i)`.

use npr_geom::DVec3;

pub use glam::DAffine3;

use npr_geom::{GeomError, Result};

/// Per-vertex skinning weights in compressed-row form.
#[derive(Clone, Debug, PartialEq)]
pub struct SkinWeights {
    bones: usize,
    /// `#V + 1` offsets into `entries`.
    offsets: Vec<usize>,
    /// `(bone, weight)` pairs, rows concatenated.
    entries: Vec<(u32, f64)>,
}

impl SkinWeights {
    /// Builds the weights from one `(bone, weight)` list per vertex; zero weights are dropped.
    /// Fails when a bone index is `>= bones` or a weight is negative or not finite.
    pub fn from_rows(bones: usize, rows: Vec<Vec<(u32, f64)>>) -> Result<Self> {
        let mut offsets = Vec::with_capacity(rows.len() + 1);
        let mut entries = Vec::new();
        offsets.push(0);
        for (v, row) in rows.into_iter().enumerate() {
            for (b, w) in row {
                if b as usize >= bones || !w.is_finite() || w < 0.0 {
                    return Err(GeomError::InvalidArgument {
                        name: "weights",
                        message: format!(
                            "vertex {v}: weight {w} for bone {b} (there are {bones} bones; \
                             weights must be finite and non-negative)"
                        ),
                    });
                }
                if w > 0.0 {
                    entries.push((b, w));
                }
            }
            offsets.push(entries.len());
        }
        Ok(Self {
            bones,
            offsets,
            entries,
        })
    }

    /// Builds the weights from a dense `#V by #B` row-major matrix.
    pub fn from_dense(vertices: usize, bones: usize, dense: &[f64]) -> Result<Self> {
        if dense.len() != vertices * bones {
            return Err(GeomError::InvalidArgument {
                name: "dense",
                message: format!("{} values for a {vertices} by {bones} matrix", dense.len()),
            });
        }
        let rows = dense
            .chunks_exact(bones.max(1))
            .take(vertices)
            .map(|row| {
                row.iter()
                    .enumerate()
                    .map(|(b, &w)| (b as u32, w))
                    .collect()
            })
            .collect();
        Self::from_rows(bones, rows)
    }

    /// Number of vertices `#V`.
    pub fn vertex_count(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Number of bones `#B`.
    pub fn bone_count(&self) -> usize {
        self.bones
    }

    /// The non-zero `(bone, weight)` pairs of vertex `v`.
    pub fn row(&self, v: usize) -> &[(u32, f64)] {
        &self.entries[self.offsets[v]..self.offsets[v + 1]]
    }

    /// The weight sum of every vertex (`#V` values; 1 for normalized weights).
    pub fn row_sums(&self) -> Vec<f64> {
        (0..self.vertex_count())
            .map(|v| self.row(v).iter().map(|&(_, w)| w).sum())
            .collect()
    }

    /// Largest `|Σ_b w_b − 1|` over the vertices.
    pub fn max_sum_error(&self) -> f64 {
        self.row_sums()
            .into_iter()
            .map(|s| (s - 1.0).abs())
            .fold(0.0, f64::max)
    }

    /// Each row divided by its sum (rows that sum to zero are left empty).
    pub fn normalized(&self) -> Self {
        let mut out = self.clone();
        for v in 0..self.vertex_count() {
            let s: f64 = self.row(v).iter().map(|&(_, w)| w).sum();
            if s > 0.0 {
                for e in &mut out.entries[self.offsets[v]..self.offsets[v + 1]] {
                    e.1 /= s;
                }
            }
        }
        out
    }
}

/// `v'_i = Σ_b w_ib · T_b(v_i)`: `#V by 3` posed positions.
///
/// Fails when `rest` and `weights` disagree on `#V` or `transforms` has fewer than `#B` entries.
pub fn linear_blend_skinning(
    rest: &[DVec3],
    weights: &SkinWeights,
    transforms: &[DAffine3],
) -> Result<Vec<DVec3>> {
    if rest.len() != weights.vertex_count() || transforms.len() < weights.bone_count() {
        return Err(GeomError::InvalidArgument {
            name: "transforms",
            message: format!(
                "{} rest vertices, {} weighted vertices, {} transforms for {} bones",
                rest.len(),
                weights.vertex_count(),
                transforms.len(),
                weights.bone_count()
            ),
        });
    }
    Ok(rest
        .iter()
        .enumerate()
        .map(|(v, &p)| {
            weights
                .row(v)
                .iter()
                .map(|&(b, w)| w * transforms[b as usize].transform_point3(p))
                .sum()
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blends_two_bones() {
        let w = SkinWeights::from_rows(2, vec![vec![(0, 1.0)], vec![(0, 0.5), (1, 0.5)]]).unwrap();
        let t = [
            DAffine3::IDENTITY,
            DAffine3::from_translation(DVec3::new(2.0, 0.0, 0.0)),
        ];
        let out = linear_blend_skinning(&[DVec3::ZERO, DVec3::Y], &w, &t).unwrap();
        assert_eq!(out, [DVec3::ZERO, DVec3::new(1.0, 1.0, 0.0)]);
        assert_eq!(w.max_sum_error(), 0.0);
        assert!(SkinWeights::from_rows(1, vec![vec![(1, 1.0)]]).is_err());
    }
}
