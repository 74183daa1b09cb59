//! Pose mismatch distance and vertex distances between a prediction and its reference.

use npr_geom::{DVec3, TriMesh};
use serde::{Deserialize, Serialize};

use crate::{EvalError, Result};

/// Errors of one predicted mesh against its reference, after centring both on their own
/// bounding-box centres (so a global translation, which the Poisson solve leaves free, does not
/// count).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct VertexErrors {
    /// Mean over vertices and coordinates of the squared difference (the peer code's PMD).
    pub pmd: f64,
    /// Mean Euclidean vertex distance.
    pub mean_distance: f64,
    /// Largest Euclidean vertex distance.
    pub max_distance: f64,
}

impl VertexErrors {
    /// Compares `predicted` with `reference` vertex by vertex.
    ///
    /// Inputs: `predicted`, `reference`  `#V by 3` each, the same vertex order (their face lists
    /// are not compared: a prediction may come from another pipeline).
    pub fn between(predicted: &TriMesh, reference: &TriMesh) -> Result<Self> {
        Self::between_points(
            (predicted.name(), predicted.positions()),
            (reference.name(), reference.positions()),
        )
    }

    /// [`VertexErrors::between`] on named point lists.
    pub fn between_points(
        (p_name, predicted): (&str, &[DVec3]),
        (r_name, reference): (&str, &[DVec3]),
    ) -> Result<Self> {
        if predicted.len() != reference.len() {
            return Err(EvalError::VertexCount {
                predicted: p_name.into(),
                predicted_vertices: predicted.len(),
                reference: r_name.into(),
                reference_vertices: reference.len(),
            });
        }
        let p = bbox_centred(p_name, predicted)?;
        let r = bbox_centred(r_name, reference)?;
        let (mut squared, mut distance, mut max) = (0.0, 0.0, 0.0f64);
        for (a, b) in p.iter().zip(&r) {
            let d2 = a.distance_squared(*b);
            squared += d2;
            let d = d2.sqrt();
            distance += d;
            max = max.max(d);
        }
        let n = p.len() as f64;
        Ok(Self {
            pmd: squared / (3.0 * n),
            mean_distance: distance / n,
            max_distance: max,
        })
    }
}

/// The pose mismatch distance of `predicted` against `reference` (see [`VertexErrors::pmd`]).
pub fn pmd(predicted: &TriMesh, reference: &TriMesh) -> Result<f64> {
    Ok(VertexErrors::between(predicted, reference)?.pmd)
}

/// `points` translated so their axis-aligned bounding box is centred at the origin; rejects an
/// empty list and non-finite coordinates, naming `name` and the vertex.
pub fn bbox_centred(name: &str, points: &[DVec3]) -> Result<Vec<DVec3>> {
    if points.is_empty() {
        return Err(EvalError::Empty(name.into()));
    }
    if let Some((vertex, p)) = points.iter().enumerate().find(|(_, p)| !p.is_finite()) {
        return Err(EvalError::NonFinite {
            mesh: name.into(),
            vertex,
            value: p.to_array(),
        });
    }
    let (lo, hi) = points.iter().fold(
        (DVec3::splat(f64::INFINITY), DVec3::splat(f64::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let c = 0.5 * (lo + hi);
    Ok(points.iter().map(|p| *p - c).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pts(v: &[[f64; 3]]) -> Vec<DVec3> {
        v.iter().map(|a| DVec3::from_array(*a)).collect()
    }

    #[test]
    fn hand_computed_values() {
        // Reference centred at the origin; prediction moves one of two vertices by (0, 0, 2)
        // and the whole set by 5 in x (removed by the centring). The bounding box of the
        // prediction spans z ∈ [0, 2], so centring shifts it by −1 in z: offsets (0,0,−1) and
        // (0,0,+1), squared sum 2 over 2 vertices × 3 coordinates.
        let r = pts(&[[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]);
        let p = pts(&[[4.0, 0.0, 0.0], [6.0, 0.0, 2.0]]);
        let e = VertexErrors::between_points(("p", &p), ("r", &r)).unwrap();
        assert!((e.pmd - 2.0 / 6.0).abs() < 1e-15, "{e:?}");
        assert!((e.mean_distance - 1.0).abs() < 1e-15);
        assert!((e.max_distance - 1.0).abs() < 1e-15);
    }

    #[test]
    fn identical_meshes_have_zero_error() {
        let r = pts(&[[0.3, 1.0, -2.0], [1.0, 2.0, 3.0], [0.0, 0.5, 0.25]]);
        let e = VertexErrors::between_points(("p", &r), ("r", &r)).unwrap();
        assert_eq!((e.pmd, e.mean_distance, e.max_distance), (0.0, 0.0, 0.0));
    }

    #[test]
    fn errors_name_the_meshes() {
        let a = pts(&[[0.0; 3]]);
        let b = pts(&[[0.0; 3], [1.0; 3]]);
        let msg = VertexErrors::between_points(("pred.obj", &a), ("gt.obj", &b))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("pred.obj") && msg.contains("gt.obj"), "{msg}");
        let nan = pts(&[[0.0; 3], [f64::NAN, 0.0, 0.0]]);
        let msg = VertexErrors::between_points(("pred.obj", &nan), ("gt.obj", &b))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("vertex 1") && msg.contains("pred.obj"),
            "{msg}"
        );
        assert!(matches!(
            bbox_centred("empty", &[]),
            Err(EvalError::Empty(n)) if n == "empty"
        ));
    }
}
