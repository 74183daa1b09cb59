//! Property tests of the invariants the rest of npr relies on.

use npr_geom::ops::{FaceGradients, GradLayout, cotmatrix, face_normals};
use npr_geom::primitives::torus;
use npr_geom::sampling::{
    ClosestPointIndex, KnnIndex, closest_on_triangle, farthest_point_sampling,
};
use npr_geom::{CleanOptions, DVec3, TriMesh, clean};
use proptest::prelude::*;

fn point() -> impl Strategy<Value = DVec3> {
    (-10.0..10.0f64, -10.0..10.0f64, -10.0..10.0f64).prop_map(|(x, y, z)| DVec3::new(x, y, z))
}

/// Jittered tori of varied resolution: closed, manifold meshes with irregular triangles.
fn surface() -> impl Strategy<Value = TriMesh> {
    (
        3usize..14,
        3usize..12,
        0.2..0.45f64,
        0.0..0.15f64,
        any::<u64>(),
    )
        .prop_map(|(major, minor, r, jitter, seed)| {
            torus(major, minor, 1.0, r, jitter, seed).unwrap()
        })
}

/// Arbitrary (possibly broken) meshes: few distinct positions, so duplicates, degenerate and
/// repeated faces and several components all occur.
fn messy_mesh() -> impl Strategy<Value = TriMesh> {
    (4usize..24)
        .prop_flat_map(|n| {
            (
                prop::collection::vec((0u8..6, 0u8..6, 0u8..3), n),
                prop::collection::vec(prop::array::uniform3(0..n as u32), 1..40),
            )
        })
        .prop_map(|(grid, faces)| {
            let v = grid
                .into_iter()
                .map(|(x, y, z)| DVec3::new(x.into(), y.into(), z.into()))
                .collect();
            TriMesh::new("messy", v, faces).unwrap()
        })
}

fn matvec(m: &sprs::CsMat<f64>, x: &[f64]) -> Vec<f64> {
    m.outer_iterator()
        .map(|row| row.iter().map(|(c, &w)| w * x[c]).sum())
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The BVH's closest point is the closest of all faces (the same face at ties: the
    /// lowest-numbered), and lies on that face.
    #[test]
    fn closest_point_is_the_nearest_of_all_faces(
        mesh in surface(),
        queries in prop::collection::vec(point(), 1..16),
    ) {
        let index = ClosestPointIndex::new(&mesh);
        for (q, got) in queries.iter().zip(index.closest_all(&queries)) {
            let mut best = (f64::INFINITY, 0usize);
            for f in 0..mesh.face_count() {
                let t = mesh.triangle(f);
                let b = closest_on_triangle(*q, t[0], t[1], t[2]);
                let d = q.distance_squared(b[0] * t[0] + b[1] * t[1] + b[2] * t[2]);
                if d < best.0 {
                    best = (d, f);
                }
            }
            prop_assert_eq!(got.face as usize, best.1);
            prop_assert_eq!(got.distance, best.0.sqrt());
            let b = got.barycentric;
            prop_assert!(b.iter().all(|&x| (0.0..=1.0).contains(&x)));
            prop_assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn laplacian_is_symmetric_with_zero_row_sums_and_negative_semidefinite(
        mesh in surface(),
        x in prop::collection::vec(-1.0..1.0f64, 13 * 11),
    ) {
        let l = cotmatrix(&mesh).unwrap();
        let scale = l.data().iter().fold(0.0f64, |a, v| a.max(v.abs()));
        for (i, row) in l.outer_iterator().enumerate() {
            let sum: f64 = row.data().iter().sum();
            prop_assert!(sum.abs() <= 1e-12 * scale, "row {} sums to {}", i, sum);
            for (j, &v) in row.iter() {
                let t = *l.get(j, i).unwrap();
                prop_assert!((v - t).abs() <= 1e-14 * scale);
            }
        }
        let x = &x[..mesh.vertex_count()];
        let lx = matvec(&l, x);
        let quad: f64 = x.iter().zip(&lx).map(|(a, b)| a * b).sum();
        prop_assert!(quad <= 1e-12 * scale, "xᵀLx = {}", quad);
    }

    #[test]
    fn gradient_of_constant_is_zero_and_of_linear_is_tangential(
        mesh in surface(),
        a in point(),
        c in -5.0..5.0f64,
    ) {
        let g = FaceGradients::new(&mesh).unwrap().matrix(GradLayout::Interleaved);
        let normals = face_normals(&mesh).unwrap();
        let constant = vec![c; mesh.vertex_count()];
        for v in matvec(&g, &constant) {
            prop_assert!(v.abs() <= 1e-9 * c.abs().max(1.0));
        }
        let linear: Vec<f64> = mesh.positions().iter().map(|p| a.dot(*p) + c).collect();
        let gu = matvec(&g, &linear);
        for (f, n) in normals.iter().enumerate() {
            let expect = a - a.dot(*n) * *n;
            let got = DVec3::new(gu[3 * f], gu[3 * f + 1], gu[3 * f + 2]);
            prop_assert!(got.distance(expect) <= 1e-9 * a.length().max(1.0), "face {}: {} vs {}", f, got, expect);
        }
    }

    #[test]
    fn fps_gives_distinct_indices_from_start_with_non_increasing_distances(
        points in prop::collection::vec(point(), 1..300),
        k_frac in 0.0..1.0f64,
        start_frac in 0.0..1.0f64,
    ) {
        let k = 1 + ((points.len() - 1) as f64 * k_frac) as usize;
        let start = ((points.len() - 1) as f64 * start_frac) as usize;
        let s = farthest_point_sampling(&points, k, start).unwrap();
        prop_assert_eq!(s.indices.len(), k);
        prop_assert_eq!(s.indices[0] as usize, start);
        let mut seen = std::collections::HashSet::new();
        prop_assert!(s.indices.iter().all(|i| seen.insert(*i)));
        prop_assert!(s.distances.windows(2).all(|w| w[1] <= w[0]));
        // Each distance really is the distance to the nearest earlier sample.
        for (j, &i) in s.indices.iter().enumerate().skip(1) {
            let d = s.indices[..j].iter().map(|&e| points[e as usize].distance(points[i as usize])).fold(f64::INFINITY, f64::min);
            prop_assert!((d - s.distances[j]).abs() <= 1e-12 * d.max(1.0));
        }
    }

    #[test]
    fn knn_equals_brute_force(
        points in prop::collection::vec(point(), 1..400),
        queries in prop::collection::vec(point(), 1..50),
        k in 1usize..17,
    ) {
        let k = k.min(points.len());
        let index = KnnIndex::new(&points).unwrap();
        let found = index.query(&queries, k).unwrap();
        for (q, query) in queries.iter().enumerate() {
            let mut brute: Vec<f64> = points.iter().map(|p| p.distance(*query)).collect();
            brute.sort_by(f64::total_cmp);
            let row = &found.distances[q * k..(q + 1) * k];
            for (j, (&got, &want)) in row.iter().zip(&brute).enumerate() {
                prop_assert!((got - want).abs() <= 1e-12 * want.max(1.0), "query {} rank {}", q, j);
                let i = found.of(q)[j] as usize;
                prop_assert!((points[i].distance(*query) - got).abs() <= 1e-12 * got.max(1.0));
            }
        }
    }

    #[test]
    fn clean_is_idempotent(mesh in messy_mesh(), largest in any::<bool>()) {
        let options = CleanOptions { keep_largest_component: largest, ..Default::default() };
        if let Ok(once) = clean(&mesh, &options) {
            let twice = clean(&once.mesh, &options).unwrap();
            prop_assert!(twice.summary.is_unchanged(), "{}", twice.summary);
            prop_assert_eq!(twice.mesh.faces(), once.mesh.faces());
            prop_assert_eq!(twice.mesh.positions(), once.mesh.positions());
            // The map replays the cleaning on the original mesh itself.
            let replay = once.map.apply(&mesh).unwrap();
            prop_assert_eq!(replay.positions(), once.mesh.positions());
        }
    }
}
