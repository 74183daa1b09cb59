//! Self-intersections of a mesh: pairs of faces that share no vertex and cross each other.
//!
//! What no per-face count sees: an arm pushed through the torso or an ear folded into the head
//! keeps every face's orientation ([`crate::flipped_faces`] counts none of it), but its faces
//! cross the faces they pass through.
//!
//! Inputs and outputs:
//! - `V  #V by 3` positions, `F  #F by 3` faces (a [`TriMesh`]);
//! - [`SelfIntersections`]: the crossing face pairs and the faces in at least one, of the mesh
//!   ([`self_intersections`]) or only those that do not cross in its template at rest
//!   ([`new_self_intersections`]: what the pose did, not the modeller; real meshes often cross
//!   at rest, in the mouth, the eyes, between fingers).
//!
//! Pairs that share a vertex are never tested: they meet at that vertex by construction, and a
//! fold between neighbours is what the flip counts are for. The narrow phase is the interval
//! test of Möller (1997, "A fast triangle-triangle intersection test") in f64, with plane
//! distances below `1e-12` of the pair's extent read as 0 (touching counts as crossing); the
//! broad phase is a uniform grid of cubes the size of the mean face's bounding box, each pair
//! tested once, in the cell holding the low corner of the overlap of its boxes.

use std::collections::{HashMap, HashSet};

use glam::DVec3;
use npr_geom::TriMesh;
use serde::{Deserialize, Serialize};

use crate::Result;

/// Self-intersections of one mesh (or, summed, of many).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SelfIntersections {
    /// Face pairs that share no vertex and intersect.
    pub pairs: usize,
    /// Faces in at least one such pair.
    pub faces: usize,
}

/// The self-intersections of `mesh` (see the module documentation).
pub fn self_intersections(mesh: &TriMesh) -> SelfIntersections {
    summarize(&crossing_pairs(mesh), mesh.face_count())
}

/// The self-intersections of `pose` that its `template` (same vertex count and face list) does
/// not have: the pairs crossing in the pose and not at rest. For many poses of one template,
/// [`SelfIntersectionCounter`] finds the template's pairs once.
///
/// Fails with [`crate::EvalError::Connectivity`] when the face lists differ.
pub fn new_self_intersections(pose: &TriMesh, template: &TriMesh) -> Result<SelfIntersections> {
    SelfIntersectionCounter::new(template).count(pose)
}

/// [`new_self_intersections`] against one template, its crossing pairs at rest found once.
#[derive(Clone, Debug)]
pub struct SelfIntersectionCounter {
    template: TriMesh,
    at_rest: HashSet<(u32, u32)>,
}

impl SelfIntersectionCounter {
    /// The counter of `template`'s poses.
    pub fn new(template: &TriMesh) -> Self {
        Self {
            template: template.clone(),
            at_rest: crossing_pairs(template).into_iter().collect(),
        }
    }

    /// The pairs crossing in `pose` (the template's vertex count and face list) and not at
    /// rest. Fails with [`crate::EvalError::Connectivity`] when the face lists differ.
    pub fn count(&self, pose: &TriMesh) -> Result<SelfIntersections> {
        crate::error::check_same_connectivity(pose, &self.template)?;
        let new: Vec<(u32, u32)> = crossing_pairs(pose)
            .into_iter()
            .filter(|p| !self.at_rest.contains(p))
            .collect();
        Ok(summarize(&new, pose.face_count()))
    }
}

/// The pairs' count and the faces in at least one, of `faces` faces.
fn summarize(pairs: &[(u32, u32)], faces: usize) -> SelfIntersections {
    let mut hit = vec![false; faces];
    for &(i, j) in pairs {
        hit[i as usize] = true;
        hit[j as usize] = true;
    }
    SelfIntersections {
        pairs: pairs.len(),
        faces: hit.iter().filter(|&&h| h).count(),
    }
}

/// The crossing face pairs `(i, j)`, `i < j`, of `mesh`.
fn crossing_pairs(mesh: &TriMesh) -> Vec<(u32, u32)> {
    let (v, f) = (mesh.positions(), mesh.faces());
    if f.len() < 2 {
        return Vec::new();
    }
    let corners = |i: usize| f[i].map(|c| v[c as usize]);
    let boxes: Vec<(DVec3, DVec3)> = (0..f.len())
        .map(|i| {
            let [a, b, c] = corners(i);
            (a.min(b).min(c), a.max(b).max(c))
        })
        .collect();
    let mean_size = boxes
        .iter()
        .map(|(lo, hi)| (*hi - *lo).max_element())
        .sum::<f64>()
        / f.len() as f64;
    let origin = boxes.iter().fold(DVec3::INFINITY, |m, (lo, _)| m.min(*lo));
    let cell = if mean_size > 0.0 { mean_size } else { 1.0 };
    let key = |p: DVec3| {
        let q = ((p - origin) / cell).floor();
        (q.x as i64, q.y as i64, q.z as i64)
    };
    let mut grid: HashMap<(i64, i64, i64), Vec<u32>> = HashMap::new();
    for (i, (lo, hi)) in boxes.iter().enumerate() {
        let (a, b) = (key(*lo), key(*hi));
        for x in a.0..=b.0 {
            for y in a.1..=b.1 {
                for z in a.2..=b.2 {
                    grid.entry((x, y, z)).or_default().push(i as u32);
                }
            }
        }
    }
    let mut pairs = Vec::new();
    for (&cell_key, members) in &grid {
        for (n, &i) in members.iter().enumerate() {
            let (i, (lo_i, hi_i)) = (i as usize, boxes[i as usize]);
            for &j in &members[n + 1..] {
                let (j, (lo_j, hi_j)) = (j as usize, boxes[j as usize]);
                let (lo, hi) = (lo_i.max(lo_j), hi_i.min(hi_j));
                if lo.cmpgt(hi).any() || key(lo) != cell_key {
                    continue;
                }
                if f[i].iter().any(|c| f[j].contains(c)) {
                    continue;
                }
                if triangles_intersect(corners(i), corners(j)) {
                    pairs.push((i.min(j) as u32, i.max(j) as u32));
                }
            }
        }
    }
    pairs
}

/// Whether triangles `a` and `b` share a point (Möller's interval test; coplanar pairs by their
/// 2D overlap).
pub fn triangles_intersect(a: [DVec3; 3], b: [DVec3; 3]) -> bool {
    let extent = a
        .iter()
        .chain(&b)
        .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let eps = 1e-12 * (extent.1 - extent.0).max_element();
    // Signed distances of one triangle's corners to the other's plane, 0 when within eps.
    let distances = |t: &[DVec3; 3], of: &[DVec3; 3]| -> Option<(DVec3, [f64; 3])> {
        let n = (of[1] - of[0]).cross(of[2] - of[0]).try_normalize()?;
        let d = t.map(|p| {
            let d = n.dot(p - of[0]);
            if d.abs() < eps { 0.0 } else { d }
        });
        Some((n, d))
    };
    // A degenerate triangle has no plane: it is not a face anything can pass through.
    let (Some((nb, da)), Some((na, db))) = (distances(&a, &b), distances(&b, &a)) else {
        return false;
    };
    let same_side = |d: [f64; 3]| {
        (d[0] > 0.0 && d[1] > 0.0 && d[2] > 0.0) || (d[0] < 0.0 && d[1] < 0.0 && d[2] < 0.0)
    };
    if same_side(da) || same_side(db) {
        return false;
    }
    if da == [0.0; 3] {
        return coplanar_overlap(a, b, na);
    }
    // Both triangles cross the line where their planes meet: compare their intervals on it,
    // projected onto the line direction's largest axis.
    let axis = na.cross(nb).abs().max_position();
    let (ia, ib) = (
        interval(a.map(|p| p[axis]), da),
        interval(b.map(|p| p[axis]), db),
    );
    ia.0.max(ib.0) <= ia.1.min(ib.1)
}

/// The interval a triangle covers on its planes' intersection line: its corners projected `p`
/// and their distances `d` to the other plane (not all of one sign, not all 0).
fn interval(p: [f64; 3], d: [f64; 3]) -> (f64, f64) {
    // The corner alone on its side (or on the plane) first.
    let [lone, x, y] = if d[0] * d[1] > 0.0 {
        [2, 0, 1]
    } else if d[0] * d[2] > 0.0 {
        [1, 0, 2]
    } else if d[1] * d[2] > 0.0 || d[0] != 0.0 {
        [0, 1, 2]
    } else if d[1] != 0.0 {
        [1, 0, 2]
    } else {
        [2, 0, 1]
    };
    let at = |other: usize| p[lone] + (p[other] - p[lone]) * d[lone] / (d[lone] - d[other]);
    let (s, t) = (at(x), at(y));
    (s.min(t), s.max(t))
}

/// Whether coplanar triangles `a` and `b` (normal `n`) overlap: an edge of one crosses an edge
/// of the other, or one holds a corner of the other.
fn coplanar_overlap(a: [DVec3; 3], b: [DVec3; 3], n: DVec3) -> bool {
    // Drop the normal's largest axis.
    let (i, j) = match n.abs().max_position() {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let flat = |t: [DVec3; 3]| t.map(|p| [p[i], p[j]]);
    let (a, b) = (flat(a), flat(b));
    let cross = |o: [f64; 2], p: [f64; 2], q: [f64; 2]| {
        (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0])
    };
    let segments_cross = |p: [f64; 2], q: [f64; 2], r: [f64; 2], s: [f64; 2]| {
        let (d1, d2) = (cross(r, s, p), cross(r, s, q));
        let (d3, d4) = (cross(p, q, r), cross(p, q, s));
        d1 * d2 <= 0.0 && d3 * d4 <= 0.0 && (d1 != d2 || d1 != 0.0) && (d3 != d4 || d3 != 0.0)
    };
    let inside = |p: [f64; 2], t: [[f64; 2]; 3]| {
        let s = [
            cross(t[0], t[1], p),
            cross(t[1], t[2], p),
            cross(t[2], t[0], p),
        ];
        s.iter().all(|&x| x >= 0.0) || s.iter().all(|&x| x <= 0.0)
    };
    for e in 0..3 {
        for g in 0..3 {
            if segments_cross(a[e], a[(e + 1) % 3], b[g], b[(g + 1) % 3]) {
                return true;
            }
        }
    }
    inside(a[0], b) || inside(b[0], a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::EvalError;
    use npr_geom::primitives::torus;
    use proptest::prelude::*;

    fn tri(p: [[f64; 3]; 3]) -> [DVec3; 3] {
        p.map(DVec3::from_array)
    }

    #[test]
    fn crossing_touching_and_apart_triangles() {
        let a = tri([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]);
        // Pierces a's interior.
        let piercing = tri([[0.2, 0.2, -1.0], [0.3, 0.2, 1.0], [0.2, 0.3, 1.0]]);
        assert!(triangles_intersect(a, piercing));
        // Crosses a's plane beside it.
        let beside = tri([[2.0, 2.0, -1.0], [2.1, 2.0, 1.0], [2.0, 2.1, 1.0]]);
        assert!(!triangles_intersect(a, beside));
        // Parallel, above.
        let above = a.map(|p| p + DVec3::Z * 0.1);
        assert!(!triangles_intersect(a, above));
        // A corner on a's interior.
        let touching = tri([[0.2, 0.2, 0.0], [0.3, 0.2, 1.0], [0.2, 0.3, 1.0]]);
        assert!(triangles_intersect(a, touching));
        // Coplanar: overlapping and apart.
        let overlapping = tri([[0.5, 0.1, 0.0], [1.5, 0.1, 0.0], [0.5, 1.1, 0.0]]);
        assert!(triangles_intersect(a, overlapping));
        let apart = tri([[1.5, 1.5, 0.0], [2.5, 1.5, 0.0], [1.5, 2.5, 0.0]]);
        assert!(!triangles_intersect(a, apart));
        // Coplanar, one inside the other.
        let inner = tri([[0.1, 0.1, 0.0], [0.2, 0.1, 0.0], [0.1, 0.2, 0.0]]);
        assert!(triangles_intersect(a, inner) && triangles_intersect(inner, a));
        // Degenerate: a segment has no plane.
        let segment = tri([[0.2, 0.2, -1.0], [0.2, 0.2, 0.0], [0.2, 0.2, 1.0]]);
        assert!(!triangles_intersect(a, segment));
    }

    #[test]
    fn a_torus_has_none_and_two_crossing_tori_have_some() {
        let t = torus(24, 12, 1.0, 0.3, 0.0, 0).unwrap();
        assert_eq!(self_intersections(&t), SelfIntersections::default());
        // One mesh of two tori, the second moved along x by 1.2 or by 3: their tubes cross
        // twice in the first case, never in the second.
        let two = |shift: f64| {
            let n = t.vertex_count() as u32;
            let mut positions = t.positions().to_vec();
            positions.extend(t.positions().iter().map(|p| *p + DVec3::X * shift));
            let mut faces = t.faces().to_vec();
            faces.extend(t.faces().iter().map(|f| f.map(|c| c + n)));
            TriMesh::new("two tori", positions, faces).unwrap()
        };
        let crossing = self_intersections(&two(1.2));
        assert!(
            crossing.pairs >= 8 && crossing.faces <= 2 * crossing.pairs,
            "{crossing:?}"
        );
        assert_eq!(self_intersections(&two(3.0)), SelfIntersections::default());
        // Against the crossing pair at rest, the crossing pose adds nothing and the apart one
        // nothing either; against the apart pair, the crossing one adds all its pairs.
        let (crossed, apart) = (two(1.2), two(3.0));
        let none = SelfIntersections::default();
        assert_eq!(new_self_intersections(&crossed, &crossed).unwrap(), none);
        assert_eq!(new_self_intersections(&apart, &crossed).unwrap(), none);
        assert_eq!(new_self_intersections(&crossed, &apart).unwrap(), crossing);
        assert!(matches!(
            new_self_intersections(&t, &crossed),
            Err(EvalError::Connectivity { .. })
        ));
    }

    /// The grid finds the pairs an all-pairs loop finds, on tori crumpled by large jitter.
    #[test]
    fn grid_finds_what_all_pairs_find() {
        for seed in 0..4 {
            let t = torus(16, 8, 1.0, 0.4, 1.5, seed).unwrap();
            let (v, f) = (t.positions(), t.faces());
            let corners = |i: usize| f[i].map(|c| v[c as usize]);
            let mut pairs = 0;
            for i in 0..f.len() {
                for j in i + 1..f.len() {
                    if !f[i].iter().any(|c| f[j].contains(c))
                        && triangles_intersect(corners(i), corners(j))
                    {
                        pairs += 1;
                    }
                }
            }
            assert!(
                pairs > 0,
                "seed {seed}: jitter this large crumples the torus"
            );
            assert_eq!(self_intersections(&t).pairs, pairs, "seed {seed}");
        }
    }

    fn corner() -> impl Strategy<Value = [f64; 3]> {
        [-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0]
    }

    proptest! {
        /// The test is symmetric and ignores corner order, translation and uniform scale.
        #[test]
        fn intersection_is_symmetric_and_invariant(
            a in [corner(), corner(), corner()],
            b in [corner(), corner(), corner()],
            shift in corner(),
            scale in 0.1f64..10.0,
        ) {
            let (a, b) = (tri(a), tri(b));
            let hit = triangles_intersect(a, b);
            prop_assert_eq!(hit, triangles_intersect(b, a));
            prop_assert_eq!(hit, triangles_intersect([a[1], a[2], a[0]], [b[2], b[1], b[0]]));
            let moved = |t: [DVec3; 3]| t.map(|p| (p + DVec3::from_array(shift)) * scale);
            prop_assert_eq!(hit, triangles_intersect(moved(a), moved(b)));
        }

        /// Triangles whose bounding boxes are apart never intersect.
        #[test]
        fn separated_boxes_never_intersect(
            a in [corner(), corner(), corner()],
            b in [corner(), corner(), corner()],
            gap in 0.01f64..1.0,
        ) {
            let b = tri(b).map(|p| p + DVec3::X * (2.0 + gap));
            prop_assert!(!triangles_intersect(tri(a), b));
        }
    }
}
