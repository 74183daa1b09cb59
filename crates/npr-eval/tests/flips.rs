//! Inverted and flipped faces: zero on rigid motions, exact counts on constructed fold-overs,
//! zero inverted faces on a large bend, clear errors on bad input.

use std::f64::consts::TAU;

use glam::{DMat3, DQuat};
use npr_eval::{EvalError, FlipCounter, FlipCounts, FlipReport, FlipSummary, flipped_faces};
use npr_geom::primitives::{grid, torus};
use npr_geom::{DVec3, TriMesh};
use proptest::prelude::*;

/// `mesh` moved by `x ↦ s R x + t`.
fn rigid(mesh: &TriMesh, r: DMat3, s: f64, t: DVec3) -> TriMesh {
    let moved = mesh.positions().iter().map(|&p| s * (r * p) + t).collect();
    mesh.with_positions(format!("{} moved", mesh.name()), moved)
        .unwrap()
}

fn counts(template: &TriMesh, posed: &TriMesh) -> FlipCounts {
    flipped_faces(template, posed).unwrap().counts
}

/// A random rotation, scale and translation.
fn motion() -> impl Strategy<Value = (DMat3, f64, DVec3)> {
    (
        prop::array::uniform3(-1.0f64..1.0)
            .prop_filter("axis", |a| DVec3::from_array(*a).length() > 0.1),
        0.0..TAU,
        0.01f64..100.0,
        prop::array::uniform3(-10.0f64..10.0),
    )
        .prop_map(|(axis, angle, s, t)| {
            let q = DQuat::from_axis_angle(DVec3::from_array(axis).normalize(), angle);
            (DMat3::from_quat(q), s, DVec3::from_array(t))
        })
}

/// Grid vertices `(i, j)` moved to `(i + 1.5, j + 0.6)` in grid units: in the triangulation of
/// `npr_geom::primitives::{grid, torus}` this carries the vertex across the opposite edge of
/// exactly one of its six faces, `[(i, j), (i + 1, j), (i + 1, j + 1)]`, and no other face
/// changes orientation. The moved vertices are far enough apart that no face's neighbourhood
/// holds two of them.
const FOLDED: [(usize, usize); 5] = [(4, 4), (4, 14), (14, 4), (14, 14), (22, 9)];

fn fold(i: usize, j: usize) -> Option<(f64, f64)> {
    FOLDED
        .contains(&(i, j))
        .then_some((i as f64 + 1.5, j as f64 + 0.6))
}

/// `grid(nx, ny)` with the [`FOLDED`] vertices moved in its plane.
fn folded_grid(nx: usize, ny: usize) -> (TriMesh, TriMesh) {
    let g = grid(nx, ny).unwrap();
    let (sx, sy) = ((nx - 1) as f64, (ny - 1) as f64);
    let posed = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .map(|(i, j)| {
            let (u, v) = fold(i, j).unwrap_or((i as f64, j as f64));
            DVec3::new(u / sx, v / sy, 0.0)
        })
        .collect();
    let p = g.with_positions("folded grid", posed).unwrap();
    (g, p)
}

/// The unjittered `torus(major, minor, 1, 0.3)` and a pose with the [`FOLDED`] vertices moved on
/// the surface (in its parameter grid).
fn folded_torus(major: usize, minor: usize) -> (TriMesh, TriMesh) {
    let t = torus(major, minor, 1.0, 0.3, 0.0, 0).unwrap();
    let at = |i: f64, j: f64| {
        let (u, v) = (TAU * i / major as f64, TAU * j / minor as f64);
        let ring = 1.0 + 0.3 * v.cos();
        DVec3::new(ring * u.cos(), ring * u.sin(), 0.3 * v.sin())
    };
    let posed = (0..major)
        .flat_map(|i| (0..minor).map(move |j| (i, j)))
        .map(|(i, j)| {
            let (u, v) = fold(i, j).unwrap_or((i as f64, j as f64));
            at(u, v)
        })
        .collect();
    let p = t.with_positions("folded torus", posed).unwrap();
    (t, p)
}

/// An open tube along z: `around × along` vertices, radius `r`, length `len`, faces
/// counter-clockwise seen from outside.
fn tube(around: usize, along: usize, r: f64, len: f64) -> TriMesh {
    let positions = (0..along)
        .flat_map(|j| {
            (0..around).map(move |i| {
                let a = TAU * i as f64 / around as f64;
                DVec3::new(
                    r * a.cos(),
                    r * a.sin(),
                    len * j as f64 / (along - 1) as f64,
                )
            })
        })
        .collect();
    let index = |i: usize, j: usize| (j * around + i % around) as u32;
    let faces = (0..along - 1)
        .flat_map(|j| {
            (0..around).flat_map(move |i| {
                [
                    [index(i, j), index(i + 1, j), index(i + 1, j + 1)],
                    [index(i, j), index(i + 1, j + 1), index(i, j + 1)],
                ]
            })
        })
        .collect();
    TriMesh::new("tube", positions, faces).unwrap()
}

#[test]
fn the_template_itself_has_no_flips() {
    for t in [
        torus(40, 24, 1.0, 0.3, 0.15, 3).unwrap(),
        grid(9, 7).unwrap(),
    ] {
        let c = counts(&t, &t);
        assert_eq!(
            c,
            FlipCounts {
                faces: t.face_count(),
                ..FlipCounts::default()
            }
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn rigid_motions_and_scaling_flip_nothing((r, s, t) in motion()) {
        for template in [torus(30, 18, 1.0, 0.3, 0.15, 11).unwrap(), grid(8, 6).unwrap()] {
            let c = counts(&template, &rigid(&template, r, s, t));
            prop_assert_eq!((c.inverted, c.against_rigid, c.undetermined), (0, 0, 0));
        }
    }

    #[test]
    fn counts_do_not_depend_on_where_either_mesh_stands(
        (r, s, t) in motion(),
        (r2, s2, t2) in motion(),
    ) {
        let (g, p) = folded_grid(30, 20);
        let want = counts(&g, &p);
        prop_assert_eq!(counts(&g, &rigid(&p, r, s, t)), want);
        prop_assert_eq!(counts(&rigid(&g, r2, s2, t2), &rigid(&p, r, s, t)), want);
    }

    #[test]
    fn summary_merge_equals_one_pass(
        reports in prop::collection::vec((1usize..50, 0usize..50, 0usize..50), 0..20),
        split in 0usize..20,
    ) {
        let reports: Vec<FlipReport> = reports
            .into_iter()
            .enumerate()
            .map(|(k, (faces, inverted, against))| FlipReport {
                mesh: format!("pose {k}"),
                counts: FlipCounts {
                    faces,
                    inverted: inverted % (faces + 1),
                    against_rigid: against % (faces + 1),
                    undetermined: 0,
                },
            })
            .collect();
        let split = split.min(reports.len());
        let all: FlipSummary = reports.iter().cloned().collect();
        let mut left: FlipSummary = reports[..split].iter().cloned().collect();
        left.merge(&reports[split..].iter().cloned().collect());
        prop_assert_eq!(left, all);
    }
}

#[test]
fn a_vertex_carried_across_an_edge_inverts_exactly_one_face() {
    let (g, p) = folded_grid(30, 20);
    let c = counts(&g, &p);
    // Ground truth in the plane: the faces whose signed area turned negative.
    let negative = (0..p.face_count())
        .filter(|&f| {
            let [a, b, c] = p.triangle(f);
            (b - a).cross(c - a).z < 0.0
        })
        .count();
    assert_eq!(negative, FOLDED.len());
    assert_eq!(
        c,
        FlipCounts {
            faces: g.face_count(),
            inverted: FOLDED.len(),
            against_rigid: FOLDED.len(),
            undetermined: 0
        }
    );
    // The same folds on a closed, curved surface.
    let (t, p) = folded_torus(48, 24);
    let c = counts(&t, &p);
    assert_eq!(
        (c.inverted, c.against_rigid, c.undetermined),
        (FOLDED.len(), FOLDED.len(), 0)
    );
}

#[test]
fn a_patch_reflected_through_its_tangent_plane_is_a_dent_not_an_inversion() {
    // A grid with a smooth bump, and the bump reflected through the grid's plane (its tangent
    // plane far from the bump): a dent, whose faces still face up. Where the bump's walls are
    // steeper than 45°, their normals and the dent's differ by more than 90°: legitimate, and
    // exactly what the global count (whose alignment is the identity here) reports.
    let g = grid(41, 41).unwrap();
    let height = |p: DVec3, sign: f64| {
        let r2 = (p - DVec3::new(0.5, 0.5, 0.0)).length_squared();
        p + DVec3::Z * (sign * 0.2 * (-r2 / 0.02).exp())
    };
    let bump = g
        .with_positions(
            "bump",
            g.positions().iter().map(|&p| height(p, 1.0)).collect(),
        )
        .unwrap();
    let dent = g
        .with_positions(
            "dent",
            g.positions().iter().map(|&p| height(p, -1.0)).collect(),
        )
        .unwrap();
    let c = counts(&bump, &dent);
    let normal = |m: &TriMesh, f: usize| {
        let [a, b, c] = m.triangle(f);
        (b - a).cross(c - a)
    };
    let steep = (0..g.face_count())
        .filter(|&f| normal(&bump, f).dot(normal(&dent, f)) < 0.0)
        .count();
    assert!(steep > 0);
    assert_eq!(
        (c.inverted, c.against_rigid, c.undetermined),
        (0, steep, 0),
        "{c:?}"
    );
}

#[test]
fn bending_a_tube_by_150_degrees_inverts_nothing() {
    // The upper half of the tube bent about the y axis by up to 150° (an arm raised overhead):
    // x' = ρ − (ρ − x) cos θ, z' = z₀ + (ρ − x) sin θ, θ = (z − z₀)/ρ.
    let (len, z0) = (4.0, 2.0);
    let t = tube(48, 96, 0.2, len);
    let rho = (len - z0) / 150f64.to_radians();
    let bent = t
        .positions()
        .iter()
        .map(|&p| {
            if p.z <= z0 {
                return p;
            }
            let theta = (p.z - z0) / rho;
            let arm = rho - p.x;
            DVec3::new(rho - arm * theta.cos(), p.y, z0 + arm * theta.sin())
        })
        .collect();
    let b = t.with_positions("bent tube", bent).unwrap();
    let c = counts(&t, &b);
    assert_eq!((c.inverted, c.undetermined), (0, 0), "{c:?}");
    // The global count does see the faces of the bent part that turned by more than 90° from the
    // best alignment.
    assert!(c.against_rigid > 0, "{c:?}");
}

#[test]
fn a_mirror_image_is_seen_by_the_global_count_only() {
    // x ↦ −x keeps the face list, so every face of the mirror image faces inwards: locally that
    // is a rotation (a blind spot of the neighbourhood test), globally it is not.
    let t = torus(48, 24, 1.0, 0.3, 0.1, 5).unwrap();
    let m = t
        .with_positions(
            "mirrored",
            t.positions()
                .iter()
                .map(|p| DVec3::new(-p.x, p.y, p.z))
                .collect(),
        )
        .unwrap();
    let c = counts(&t, &m);
    assert_eq!(c.inverted, 0, "{c:?}");
    assert!(c.against_rigid > t.face_count() / 3, "{c:?}");
}

#[test]
fn degenerate_faces_are_undetermined_not_nan() {
    // Vertex (10, 10) of the grid moved onto the opposite edge of face [(10,10), (11,10),
    // (11,11)]: that face has zero area in the pose.
    let g = grid(21, 21).unwrap();
    let mut v = g.positions().to_vec();
    v[10 * 21 + 10] = DVec3::new(0.55, 0.525, 0.0);
    let p = g.with_positions("collapsed face", v).unwrap();
    let c = counts(&g, &p);
    assert_eq!((c.inverted, c.against_rigid, c.undetermined), (0, 0, 1));
    // The same in the template: its degenerate face is undetermined against any pose.
    assert_eq!(counts(&p, &g).undetermined, 1);
    // A pose collapsed to one point: every face undetermined, no error.
    let point = g
        .with_positions("point", vec![DVec3::ONE; g.vertex_count()])
        .unwrap();
    let c = counts(&g, &point);
    assert_eq!(c.undetermined, g.face_count());
    assert_eq!(c.inverted_fraction(), 0.0);
}

#[test]
fn mismatched_meshes_are_rejected_with_what_differs() {
    let g = grid(5, 4).unwrap();
    let other = grid(5, 5).unwrap();
    let err = flipped_faces(&g, &other).unwrap_err();
    assert!(
        matches!(&err, EvalError::Connectivity { detail, .. } if detail.contains("vertices")),
        "{err}"
    );
    let msg = err.to_string();
    assert!(
        msg.contains("grid 5x5") && msg.contains("grid 5x4"),
        "{msg}"
    );
    // Same vertices, one face fewer.
    let fewer = TriMesh::new("fewer", g.positions().to_vec(), g.faces()[1..].to_vec()).unwrap();
    let err = flipped_faces(&g, &fewer).unwrap_err();
    assert!(err.to_string().contains("faces instead of"), "{err}");
    // Same counts, one face with its corners reversed.
    let mut faces = g.faces().to_vec();
    faces[3].reverse();
    let reversed = TriMesh::new("reversed", g.positions().to_vec(), faces).unwrap();
    let err = flipped_faces(&g, &reversed).unwrap_err();
    assert!(err.to_string().contains("face 3"), "{err}");
}

#[test]
fn a_pose_unrelated_to_its_template_has_no_alignment() {
    // On the 3 × 3 grid the coordinates (xy, x² − ⅔, y² − ⅔) of the centred grid are orthogonal
    // to 1, x and y, so their cross-covariance with the template is zero.
    let g = grid(3, 3).unwrap();
    let posed = g
        .positions()
        .iter()
        .map(|p| {
            let (x, y) = (2.0 * p.x - 1.0, 2.0 * p.y - 1.0);
            DVec3::new(x * y, x * x - 2.0 / 3.0, y * y - 2.0 / 3.0)
        })
        .collect();
    let p = g.with_positions("scrambled", posed).unwrap();
    let err = flipped_faces(&g, &p).unwrap_err();
    assert!(matches!(err, EvalError::NoAlignment { .. }), "{err}");
    assert!(err.to_string().contains("vertex order"), "{err}");
}

#[test]
fn one_counter_serves_many_poses() {
    let (g, p) = folded_grid(30, 20);
    let counter = FlipCounter::new(&g);
    let reports: Vec<FlipReport> = [&g, &p]
        .iter()
        .map(|m| counter.report(m).unwrap())
        .collect();
    assert_eq!(reports[1], flipped_faces(&g, &p).unwrap());
    let s: FlipSummary = reports.into_iter().collect();
    assert_eq!((s.meshes, s.total.inverted), (2, FOLDED.len()));
    assert_eq!(s.worst.as_ref().unwrap().mesh, "folded grid");
    let shown = s.to_string();
    assert!(shown.contains("most inverted: folded grid"), "{shown}");
}
