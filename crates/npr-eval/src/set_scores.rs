//! Set-to-set scores of generated meshes against references (the metrics of 3D shape
//! generation: COV, MMD, 1-NNA; Achlioptas et al. 2018, Yang et al. 2019), with PMD as the
//! distance between two meshes, and the mean edge-length distortion of meshes against their
//! template.
//!
//! - `generated`  `#G` meshes, `references` `#R` meshes, all of one connectivity, compared in
//!   one frame (the identity's unit-cube frame)

use npr_geom::TriMesh;
use npr_geom::ops::unique_edges;
use serde::{Deserialize, Serialize};

use crate::{EvalError, Result, pmd};

/// COV, MMD and 1-NNA of a set of meshes against references.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SetScores {
    /// Share of the references that are the nearest reference of some generated mesh (1: every
    /// reference is matched; low: the generated set collapses onto a few poses).
    pub coverage: f64,
    /// Minimum matching distance: the mean over references of the PMD to the nearest generated
    /// mesh (low: every reference has a close generated pose).
    pub mmd: f64,
    /// Leave-one-out accuracy of the 1-nearest-neighbour classifier telling the first
    /// `min(#G, #R)` generated meshes from as many references (0.5 ideal: indistinguishable; 1:
    /// told apart; below 0.5: the generated meshes copy the references).
    pub nna: f64,
}

/// Scores `generated` against `references`. Fails when either set is empty or a mesh does not
/// match the others' vertex count.
pub fn set_scores(generated: &[TriMesh], references: &[TriMesh]) -> Result<SetScores> {
    for (set, meshes) in [("generated", generated), ("references", references)] {
        if meshes.is_empty() {
            return Err(EvalError::Features {
                set: set.into(),
                detail: "no meshes; score a set of at least one mesh".into(),
            });
        }
    }
    let gr: Vec<Vec<f64>> = generated
        .iter()
        .map(|g| references.iter().map(|r| pmd(g, r)).collect())
        .collect::<Result<_>>()?;
    let mut covered = vec![false; references.len()];
    for row in &gr {
        covered[argmin(row.iter().copied())] = true;
    }
    let mmd = (0..references.len())
        .map(|j| gr.iter().map(|row| row[j]).fold(f64::INFINITY, f64::min))
        .sum::<f64>()
        / references.len() as f64;
    let n = references.len().min(generated.len());
    let all: Vec<&TriMesh> = generated[..n].iter().chain(&references[..n]).collect();
    let mut correct = 0;
    for (i, a) in all.iter().enumerate() {
        let distances = all
            .iter()
            .enumerate()
            .map(|(j, b)| if j == i { Ok(f64::INFINITY) } else { pmd(a, b) })
            .collect::<Result<Vec<_>>>()?;
        let nearest = argmin(distances.into_iter());
        correct += usize::from((nearest < n) == (i < n));
    }
    Ok(SetScores {
        coverage: covered.iter().filter(|c| **c).count() as f64 / references.len() as f64,
        mmd,
        nna: correct as f64 / (2 * n) as f64,
    })
}

/// The index of the smallest value (the first of equal ones).
fn argmin(values: impl Iterator<Item = f64>) -> usize {
    values
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |(i, _)| i)
}

/// Mean over `meshes` of the mean relative edge-length change `| |e| / |e₀| − 1 |` against
/// `rest` (the template the meshes are poses of; 0 for an empty set).
pub fn edge_distortion(meshes: &[TriMesh], rest: &TriMesh) -> f64 {
    let edges = unique_edges(rest.faces());
    let len = |m: &TriMesh, e: &[u32; 2]| {
        m.positions()[e[0] as usize].distance(m.positions()[e[1] as usize])
    };
    let total: f64 = meshes
        .iter()
        .map(|m| {
            edges
                .iter()
                .map(|e| (len(m, e) / len(rest, e).max(1e-12) - 1.0).abs())
                .sum::<f64>()
                / edges.len() as f64
        })
        .sum();
    total / meshes.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use npr_geom::DVec3;
    use npr_geom::primitives::torus;

    fn lifted(template: &TriMesh, a: f64) -> TriMesh {
        let p = template
            .positions()
            .iter()
            .map(|p| *p + DVec3::Z * (a * p.x * p.x))
            .collect();
        template.with_positions(format!("lift {a}"), p).unwrap()
    }

    #[test]
    fn references_against_themselves_are_covered_matched_and_copied() {
        let t = torus(12, 6, 1.0, 0.3, 0.0, 0).unwrap();
        let refs: Vec<TriMesh> = (1..5).map(|k| lifted(&t, 0.2 * k as f64)).collect();
        let s = set_scores(&refs, &refs).unwrap();
        assert_eq!(s.coverage, 1.0);
        assert_eq!(s.mmd, 0.0);
        // Each mesh's nearest other mesh is its copy in the other set: always wrong.
        assert_eq!(s.nna, 0.0);
    }

    #[test]
    fn a_collapsed_far_set_covers_one_reference_and_is_told_apart() {
        let t = torus(12, 6, 1.0, 0.3, 0.0, 0).unwrap();
        let refs: Vec<TriMesh> = (1..5).map(|k| lifted(&t, 0.1 * k as f64)).collect();
        let generated: Vec<TriMesh> = (0..4).map(|k| lifted(&t, 3.0 + 1e-3 * k as f64)).collect();
        let s = set_scores(&generated, &refs).unwrap();
        assert_eq!(s.coverage, 0.25, "all nearest to the most lifted reference");
        assert_eq!(s.nna, 1.0);
        let far = pmd(&generated[0], &refs[0]).unwrap();
        assert!(s.mmd > 0.0 && s.mmd <= far);
        let err = set_scores(&[], &refs).unwrap_err();
        assert!(err.to_string().contains("generated"), "{err}");
    }

    #[test]
    fn a_uniform_stretch_distorts_every_edge_by_its_factor() {
        let t = torus(12, 6, 1.0, 0.3, 0.0, 0).unwrap();
        let p = t.positions().iter().map(|p| *p * 1.1).collect();
        let stretched = t.with_positions("stretched", p).unwrap();
        let d = edge_distortion(&[stretched, t.clone()], &t);
        assert!((d - 0.05).abs() < 1e-12, "{d}");
        assert_eq!(edge_distortion(&[], &t), 0.0);
    }
}
