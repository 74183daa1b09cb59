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
//!
//! The same hierarchy answers ray queries ([`ClosestPointIndex::first_hit`]: the first face a
//! ray crosses within a distance, as [`crate::sampling::opposite_points`] needs).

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

    /// The first face the ray `origin + t·direction`, `0 < t ≤ max_t`, crosses, among the faces
    /// `skip` does not exclude: that face, the barycentric coordinates of the crossing and its
    /// `t` in [`ClosestPoint::distance`] (a distance when `direction` has unit length). Of
    /// crossings at the same `t`, the face with the smallest index. `None` when the ray crosses
    /// no face within `max_t`. The crossing test is Möller–Trumbore's in f64; a ray in a face's
    /// plane does not cross it.
    pub fn first_hit(
        &self,
        origin: DVec3,
        direction: DVec3,
        max_t: f64,
        skip: impl Fn(u32) -> bool,
    ) -> Option<ClosestPoint> {
        let mut best: Option<ClosestPoint> = None;
        let mut best_t = max_t;
        let nodes = &self.bvh.nodes;
        let mut stack: Vec<u32> = vec![0];
        while let Some(index) = stack.pop() {
            let node = &nodes[index as usize];
            match ray_box_entry(&node.aabb, origin, direction) {
                Some(entry) if entry <= best_t => {}
                _ => continue,
            }
            if node.is_leaf() {
                let first = node.first_index as usize;
                for &face in &self.bvh.primitive_indices[first..first + node.prim_count as usize] {
                    if skip(face) {
                        continue;
                    }
                    let Some((t, b)) =
                        ray_triangle(origin, direction, &self.triangles[face as usize])
                    else {
                        continue;
                    };
                    let better = match best {
                        None => t <= best_t,
                        Some(hit) => t < best_t || (t == best_t && face < hit.face),
                    };
                    if better {
                        best_t = t;
                        best = Some(ClosestPoint {
                            face,
                            barycentric: b,
                            distance: t,
                        });
                    }
                }
            } else {
                stack.push(node.first_index);
                stack.push(node.first_index + 1);
            }
        }
        best
    }
}

/// Where the ray `o + t·d`, `t ≥ 0`, enters the box (0 from inside), by the slab test in f64;
/// `None` when it misses.
fn ray_box_entry(b: &BvhBox, o: DVec3, d: DVec3) -> Option<f64> {
    let lo = [f64::from(b.min.x), f64::from(b.min.y), f64::from(b.min.z)];
    let hi = [f64::from(b.max.x), f64::from(b.max.y), f64::from(b.max.z)];
    let (o, d) = (o.to_array(), d.to_array());
    let (mut enter, mut exit) = (0.0f64, f64::INFINITY);
    for axis in 0..3 {
        if d[axis] == 0.0 {
            if o[axis] < lo[axis] || o[axis] > hi[axis] {
                return None;
            }
            continue;
        }
        let (t0, t1) = (
            (lo[axis] - o[axis]) / d[axis],
            (hi[axis] - o[axis]) / d[axis],
        );
        enter = enter.max(t0.min(t1));
        exit = exit.min(t0.max(t1));
        if enter > exit {
            return None;
        }
    }
    Some(enter)
}

/// Möller–Trumbore: the `t > 0` and barycentric coordinates where `o + t·d` crosses the
/// triangle, or `None` (a ray in the triangle's plane never crosses it).
fn ray_triangle(o: DVec3, d: DVec3, t: &[DVec3; 3]) -> Option<(f64, [f64; 3])> {
    let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det == 0.0 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - t[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let along = e2.dot(q) * inv;
    (along > 0.0).then_some((along, [1.0 - u - v, u, v]))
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

    #[test]
    fn the_first_hit_matches_every_face_tried() {
        let mesh = torus(24, 12, 1.0, 0.3, 0.1, 4).unwrap();
        let index = ClosestPointIndex::new(&mesh);
        let triangles: Vec<[DVec3; 3]> = (0..mesh.face_count()).map(|f| mesh.triangle(f)).collect();
        let mut hits = 0;
        for i in 0..300 {
            let t = i as f64 * 0.61;
            let origin = DVec3::new(1.5 * t.cos(), 1.5 * (1.7 * t).sin(), 0.5 * (0.3 * t).cos());
            let direction =
                DVec3::new((2.3 * t).sin(), (1.1 * t).cos(), (0.9 * t).sin()).normalize();
            let max_t = 0.5 + (i % 7) as f64 * 0.4;
            // Skipping every fifth face, as callers skip the faces around a vertex.
            let skip = |f: u32| f % 5 == (i % 5) as u32;
            let want = (0..triangles.len() as u32)
                .filter(|&f| !skip(f))
                .filter_map(|f| {
                    ray_triangle(origin, direction, &triangles[f as usize]).map(|(t, b)| (t, f, b))
                })
                .filter(|&(t, _, _)| t <= max_t)
                .min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let got = index.first_hit(origin, direction, max_t, skip);
            match (got, want) {
                (None, None) => {}
                (Some(g), Some((t, f, b))) => {
                    hits += 1;
                    assert_eq!((g.face, g.distance, g.barycentric), (f, t, b), "ray {i}");
                    let p = b[0] * triangles[f as usize][0]
                        + b[1] * triangles[f as usize][1]
                        + b[2] * triangles[f as usize][2];
                    assert!(p.distance(origin + t * direction) < 1e-12);
                }
                (g, w) => panic!("ray {i}: hierarchy {g:?}, every face {w:?}"),
            }
        }
        assert!(
            hits > 50 && hits < 300,
            "{hits} of 300 rays hit: the test must see both"
        );
    }
}
