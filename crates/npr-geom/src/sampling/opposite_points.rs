//! Points across the thin parts of a mesh: for each vertex, where the ray from it into the
//! mesh first meets the other side within a distance (the other sheet of an ear, a flap, a fin).
//!
//! Inputs:
//! - `V  #V by 3`, `F  #F by 3` the mesh, faces counter-clockwise seen from outside (so the
//!   area-weighted vertex normal points out)
//! - `max_thickness` how thin a part counts, a length in the mesh's frame
//!
//! Output: one [`OppositePoint`] per vertex that has one, in vertex order: the first crossing
//! of the ray `V_i − t·n_i`, `0 < t ≤ max_thickness` (`n_i` the unit area-weighted normal), with
//! a face that does not touch vertex `i`, kept only when that face's unit normal points along
//! the ray within 60° (cosine ≥ [`FACING`]: the inside of the opposite sheet, seen from within).
//! A vertex whose first crossing faces back towards it (a fold, another part in the way) or
//! meets a face at a grazing angle, or whose normal is zero, has none.
//!
//! The pairs are what a pose must not invert: the signed distance from `V_i` to the opposite
//! face's plane along that face's normal is the part's local thickness, positive at rest; a
//! pose in which it turns negative has pushed one sheet through the other, which no per-face
//! measure (edge lengths, inverted normals) sees.

use glam::DVec3;
use rayon::prelude::*;

use super::ClosestPointIndex;
use crate::TriMesh;

/// How thin a part counts for the project (the α thickness term, the thin-part counts of the
/// evaluation), as a unit-cube length: the Sumner & Popović elephant's ears are about
/// 0.01–0.02 thick in its unit cube, its legs and trunk more than 0.05.
pub const THIN_PART: f64 = 0.03;

/// The least cosine between a vertex's inward ray and the normal of the face it meets: a face
/// met at a grazing angle is not the other side of the part.
pub const FACING: f64 = 0.5;

/// A vertex and the point of the opposite sheet its inward ray meets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OppositePoint {
    /// The vertex.
    pub vertex: u32,
    /// The face of the opposite sheet.
    pub face: u32,
    /// The crossing's barycentric coordinates on that face's corners, in the face's order.
    pub barycentric: [f64; 3],
    /// The distance along the ray: the part's thickness at the vertex.
    pub thickness: f64,
}

impl OppositePoint {
    /// The pair's signed thickness at `positions` (`#V by 3`, the mesh's face list `faces`):
    /// the distance from the vertex to the opposite face's plane along that face's unit normal,
    /// positive at rest, ≤ 0 once the vertex has gone through the opposite sheet (0 for a
    /// collapsed face, whose normal is undefined).
    pub fn signed_thickness(&self, positions: &[DVec3], faces: &[[u32; 3]]) -> f64 {
        let [a, b, c] = faces[self.face as usize].map(|i| positions[i as usize]);
        let across = self.barycentric[0] * a + self.barycentric[1] * b + self.barycentric[2] * c;
        (across - positions[self.vertex as usize]).dot((b - a).cross(c - a).normalize_or_zero())
    }
}

/// The opposite points of every vertex of `mesh` within `max_thickness` (see the module
/// documentation), through a BVH over its faces; vertices in parallel.
pub fn opposite_points(mesh: &TriMesh, max_thickness: f64) -> Vec<OppositePoint> {
    let index = ClosestPointIndex::new(mesh);
    let (v, f) = (mesh.positions(), mesh.faces());
    let face_normal = |face: &[u32; 3]| {
        let [a, b, c] = face.map(|i| v[i as usize]);
        (b - a).cross(c - a)
    };
    let mut normals = vec![DVec3::ZERO; v.len()];
    for face in f {
        let n = face_normal(face);
        for &corner in face {
            normals[corner as usize] += n;
        }
    }
    (0..v.len())
        .into_par_iter()
        .filter_map(|i| {
            let direction = -normals[i].try_normalize()?;
            let me = i as u32;
            let hit = index.first_hit(v[i], direction, max_thickness, |face| {
                f[face as usize].contains(&me)
            })?;
            let facing = face_normal(&f[hit.face as usize])
                .normalize_or_zero()
                .dot(direction);
            (facing >= FACING).then_some(OppositePoint {
                vertex: me,
                face: hit.face,
                barycentric: hit.barycentric,
                thickness: hit.distance,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::primitives::slab;

    #[test]
    fn every_inner_vertex_of_a_thin_slab_sees_the_other_side_at_its_thickness() {
        let (n, thickness) = (8, 0.05);
        let mesh = slab(n, 1.0, thickness).unwrap();
        let pairs = opposite_points(&mesh, 0.2);
        let v = mesh.positions();
        let inner = |p: DVec3| p.x > 1e-9 && p.x < 1.0 - 1e-9 && p.y > 1e-9 && p.y < 1.0 - 1e-9;
        let inner_count = v.iter().filter(|p| inner(**p)).count();
        let found: Vec<&OppositePoint> = pairs
            .iter()
            .filter(|p| inner(v[p.vertex as usize]))
            .collect();
        assert_eq!(found.len(), inner_count);
        for p in found {
            assert!((p.thickness - thickness).abs() < 1e-12, "{p:?}");
            let [a, b, c] = mesh.triangle(p.face as usize);
            let q = p.barycentric[0] * a + p.barycentric[1] * b + p.barycentric[2] * c;
            let me = v[p.vertex as usize];
            // Straight across, on the other layer.
            assert!((q - me).truncate().length() < 1e-12 && (q.z - me.z).abs() > 0.9 * thickness);
        }
        // Thicker than the limit: nothing is thin.
        assert!(opposite_points(&slab(n, 1.0, 0.3).unwrap(), 0.2).is_empty());
    }

    #[test]
    fn a_mesh_turned_inside_out_has_no_opposite_points() {
        let mesh = slab(6, 1.0, 0.05).unwrap();
        let flipped: Vec<[u32; 3]> = mesh.faces().iter().map(|f| [f[0], f[2], f[1]]).collect();
        let inside_out = TriMesh::new("inside out", mesh.positions().to_vec(), flipped).unwrap();
        // Its normals point in, so the rays leave the slab and meet nothing.
        assert!(opposite_points(&inside_out, 0.2).is_empty());
    }
}
