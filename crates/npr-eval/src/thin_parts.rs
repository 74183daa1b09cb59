//! Thin parts pushed through themselves: the vertices of an ear, a flap or a fin whose two
//! sheets a pose has made pass through each other.
//!
//! Neither [`crate::flipped_faces`] nor [`crate::new_self_intersections`] says how much of a thin
//! part is turned inside out: a flap whose sheets have crossed keeps every face's orientation,
//! and its crossing face pairs lie only along the intersection curves. Here every vertex of a
//! part thinner than [`THIN_PART`] in the template is paired at rest with the point of the
//! opposite sheet its inward ray meets ([`opposite_points`]: a face and barycentric
//! coordinates); in a pose, the pair is crossed when the vertex has gone past that face's plane,
//! its [`OppositePoint::signed_thickness`] `(β_a V_a + β_b V_b + β_c V_c − V_i) · n_f ≤ 0`, where
//! at rest it is positive. The count is of crossed pairs, one per paired vertex.
//!
//! Inputs: the template `V̄  #V by 3`, `F  #F by 3`, in the frame [`THIN_PART`] is meant for
//! (the unit cube); poses `V  #V by 3` with its face list. Output: crossed vertices per pose.

use npr_geom::TriMesh;
use npr_geom::sampling::{OppositePoint, THIN_PART, opposite_points};

use crate::Result;

/// The pairs across one template's thin parts, found once for all its poses.
#[derive(Clone, Debug)]
pub struct ThinPartCounter {
    template: TriMesh,
    pairs: Vec<OppositePoint>,
}

impl ThinPartCounter {
    /// The counter of `template`'s poses.
    pub fn new(template: &TriMesh) -> Self {
        Self {
            template: template.clone(),
            pairs: opposite_points(template, THIN_PART),
        }
    }

    /// How many vertices of the template lie on thin parts (are paired).
    pub fn pair_count(&self) -> usize {
        self.pairs.len()
    }

    /// The paired vertices of `pose` (the template's vertex count and face list) that have
    /// gone through the opposite sheet. Fails with [`crate::EvalError::Connectivity`] when the
    /// face lists differ.
    pub fn count(&self, pose: &TriMesh) -> Result<usize> {
        crate::error::check_same_connectivity(pose, &self.template)?;
        Ok(self
            .pairs
            .iter()
            .filter(|p| p.signed_thickness(pose.positions(), pose.faces()) <= 0.0)
            .count())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use npr_geom::DVec3;
    use npr_geom::primitives::{slab, torus};

    /// `mesh` with its top sheet (z > 0) moved down by `by`.
    fn lowered(mesh: &TriMesh, by: f64) -> TriMesh {
        let p = mesh
            .positions()
            .iter()
            .map(|p| if p.z > 0.0 { *p - DVec3::Z * by } else { *p })
            .collect();
        mesh.with_positions("lowered", p).unwrap()
    }

    #[test]
    fn counts_the_vertices_of_a_flap_pushed_through_itself() {
        let flap = slab(8, 0.5, 0.02).unwrap();
        let counter = ThinPartCounter::new(&flap);
        assert_eq!(counter.pair_count(), 2 * 9 * 9);
        assert_eq!(counter.count(&flap).unwrap(), 0);
        // Thinner but not crossed: none; crossed: every pair (each sheet past the other).
        assert_eq!(counter.count(&lowered(&flap, 0.015)).unwrap(), 0);
        assert_eq!(counter.count(&lowered(&flap, 0.03)).unwrap(), 2 * 9 * 9);
    }

    #[test]
    fn a_thick_body_has_no_thin_part_and_other_faces_are_refused() {
        let body = torus(24, 12, 0.4, 0.15, 0.0, 0).unwrap();
        let counter = ThinPartCounter::new(&body);
        assert_eq!(counter.pair_count(), 0);
        assert_eq!(counter.count(&body).unwrap(), 0);
        let other = torus(12, 6, 0.4, 0.15, 0.0, 0).unwrap();
        assert!(counter.count(&other).is_err());
    }
}
