//! Closest points on a triangle mesh (libigl `point_mesh_squared_distance`), through a bounding
//! volume hierarchy over the faces (obvhs' PLOC-built BVH2).
//!
//! Inputs:
//! - `V  #V by 3`, `F  #F by 3` the mesh (built once into a [`ClosestPointIndex`])
//! - `P  #P by 3` query points
//!
//! Output, per query ([`ClosestPoint`]):
//! - `face` the index into `F` of a face holding the closest point: of the faces at the smallest
//!   distance, the one with the smallest index (so the answer does not depend on the tree)
//! - `barycentric` its coordinates on that face (they sum to 1, each in `[0, 1]`)
//! - `distance` the Euclidean distance from the query to it
//!
//! Exact in f64: the hierarchy's boxes are f32 (obvhs), each face's box rounded outwards so it
//! contains the f64 face, and a subtree is skipped only when its box is farther than the best
//! face found so far. Queries run in parallel.

use glam::DVec3;
use obvhs::BvhBuildParams;
use obvhs::aabb::Aabb as BvhBox;
use obvhs::bvh2::Bvh2;
use obvhs::bvh2::builder::build_bvh2;
use rayon::prelude::*;

use crate::TriMesh;

/// A closest point on a mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestPoint {
    /// The face holding it.
    pub face: u32,
    /// Its barycentric coordinates on the face's corners, in the face's order.
    pub barycentric: [f64; 3],
    /// Its distance from the query.
    pub distance: f64,
}

/// A bounding volume hierarchy over the faces of a mesh.
pub struct ClosestPointIndex {
    bvh: Bvh2,
    triangles: Vec<[DVec3; 3]>,
}

impl std::fmt::Debug for ClosestPointIndex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClosestPointIndex")
            .field("faces", &self.triangles.len())
            .field("nodes", &self.bvh.nodes.len())
            .finish_non_exhaustive()
    }
}

impl ClosestPointIndex {
    /// Builds the hierarchy over the faces of `mesh` (a [`TriMesh`] has at least one).
    pub fn new(mesh: &TriMesh) -> Self {
        let triangles: Vec<[DVec3; 3]> = (0..mesh.face_count()).map(|f| mesh.triangle(f)).collect();
        let boxes: Vec<BvhBox> = triangles.iter().map(outward_box).collect();
        let bvh = build_bvh2(
            &boxes,
            BvhBuildParams::medium_build(),
            &mut std::time::Duration::default(),
        );
        Self { bvh, triangles }
    }

    /// The closest point of the mesh to `p`.
    pub fn closest(&self, p: DVec3) -> ClosestPoint {
        let mut best = ClosestPoint {
            face: u32::MAX,
            barycentric: [1.0, 0.0, 0.0],
            distance: f64::INFINITY,
        };
        let mut best_squared = f64::INFINITY;
        let nodes = &self.bvh.nodes;
        // Depth first, the nearer child first, skipping boxes farther than the best so far.
        let mut stack: Vec<(u32, f64)> = vec![(0, box_distance_squared(&nodes[0].aabb, p))];
        while let Some((index, box_squared)) = stack.pop() {
            if box_squared > best_squared {
                continue;
            }
            let node = &nodes[index as usize];
            if node.is_leaf() {
                let first = node.first_index as usize;
                for &face in &self.bvh.primitive_indices[first..first + node.prim_count as usize] {
                    let t = &self.triangles[face as usize];
                    let b = closest_on_triangle(p, t[0], t[1], t[2]);
                    let q = b[0] * t[0] + b[1] * t[1] + b[2] * t[2];
                    let d = p.distance_squared(q);
                    if d < best_squared || (d == best_squared && face < best.face) {
                        best_squared = d;
                        best = ClosestPoint {
                            face,
                            barycentric: b,
                            distance: d.sqrt(),
                        };
                    }
                }
            } else {
                let (l, r) = (node.first_index, node.first_index + 1);
                let dl = box_distance_squared(&nodes[l as usize].aabb, p);
                let dr = box_distance_squared(&nodes[r as usize].aabb, p);
                // Pushed last, popped first: the nearer child.
                if dl <= dr {
                    stack.push((r, dr));
                    stack.push((l, dl));
                } else {
                    stack.push((l, dl));
                    stack.push((r, dr));
                }
            }
        }
        best
    }

    /// The closest point of the mesh to every query, in parallel.
    pub fn closest_all(&self, queries: &[DVec3]) -> Vec<ClosestPoint> {
        queries.par_iter().map(|&p| self.closest(p)).collect()
    }
}

/// The f32 box around a face, every bound rounded outwards, so it contains the f64 face.
fn outward_box(t: &[DVec3; 3]) -> BvhBox {
    let lo = t[0].min(t[1]).min(t[2]);
    let hi = t[0].max(t[1]).max(t[2]);
    let down = |x: f64| {
        let y = x as f32;
        if f64::from(y) > x { y.next_down() } else { y }
    };
    let up = |x: f64| {
        let y = x as f32;
        if f64::from(y) < x { y.next_up() } else { y }
    };
    BvhBox::new(
        [down(lo.x), down(lo.y), down(lo.z)].into(),
        [up(hi.x), up(hi.y), up(hi.z)].into(),
    )
}

/// Squared distance from `p` to a box (0 inside), in f64.
fn box_distance_squared(b: &BvhBox, p: DVec3) -> f64 {
    let lo = DVec3::new(f64::from(b.min.x), f64::from(b.min.y), f64::from(b.min.z));
    let hi = DVec3::new(f64::from(b.max.x), f64::from(b.max.y), f64::from(b.max.z));
    let outside = (lo - p).max(p - hi).max(DVec3::ZERO);
    outside.length_squared()
}

/// Closest point of `p` on triangle `abc`: its barycentric coordinates (Ericson, Real-Time
/// Collision Detection, 5.1.5).
pub fn closest_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> [f64; 3] {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    [1.0 - v - w, v, w]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::primitives::torus;

    /// Every face tried: the answer the hierarchy must reproduce.
    fn brute_force(mesh: &TriMesh, p: DVec3) -> ClosestPoint {
        let mut best = (f64::INFINITY, 0u32, [1.0, 0.0, 0.0]);
        for f in 0..mesh.face_count() {
            let t = mesh.triangle(f);
            let b = closest_on_triangle(p, t[0], t[1], t[2]);
            let d = p.distance_squared(b[0] * t[0] + b[1] * t[1] + b[2] * t[2]);
            if d < best.0 {
                best = (d, f as u32, b);
            }
        }
        ClosestPoint {
            face: best.1,
            barycentric: best.2,
            distance: best.0.sqrt(),
        }
    }

    #[test]
    fn matches_every_face_tried_on_and_off_the_surface() {
        let mesh = torus(24, 12, 1.0, 0.3, 0.1, 4).unwrap();
        let index = ClosestPointIndex::new(&mesh);
        let queries: Vec<DVec3> = (0..200)
            .map(|i| {
                let t = i as f64 * 0.37;
                DVec3::new(1.6 * t.cos(), 1.6 * (1.3 * t).sin(), 0.8 * (0.7 * t).cos())
            })
            .chain(mesh.positions().iter().take(40).copied())
            .collect();
        for (q, got) in queries.iter().zip(index.closest_all(&queries)) {
            let want = brute_force(&mesh, *q);
            assert_eq!(got.face, want.face, "{q}");
            assert_eq!(got.barycentric, want.barycentric);
            assert_eq!(got.distance, want.distance);
        }
    }

    #[test]
    fn a_vertex_is_its_own_closest_point_on_its_lowest_face() {
        let mesh = torus(12, 6, 1.0, 0.3, 0.0, 0).unwrap();
        let index = ClosestPointIndex::new(&mesh);
        let v = 7;
        let got = index.closest(mesh.positions()[v]);
        assert_eq!(got.distance, 0.0);
        let lowest = (0..mesh.face_count())
            .find(|&f| mesh.faces()[f].contains(&(v as u32)))
            .unwrap();
        assert_eq!(got.face as usize, lowest);
        let corner = mesh.faces()[lowest]
            .iter()
            .position(|&i| i == v as u32)
            .unwrap();
        assert_eq!(got.barycentric[corner], 1.0);
    }
}
