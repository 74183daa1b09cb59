//! Every bad input gives a precise error, never a panic or NaNs.

mod common;

use common::torus;
use npr_geom::ops::{FaceGradients, FaceJacobians};
use npr_geom::{DVec3, TriMesh};
use npr_poisson::{NullSpace, PoissonError, PoissonSolver};

/// Two tori side by side in one mesh.
fn two_tori() -> TriMesh {
    let a = torus(10, 6);
    let n = a.vertex_count() as u32;
    let mut positions = a.positions().to_vec();
    positions.extend(a.positions().iter().map(|&p| p + DVec3::new(5.0, 0.0, 0.0)));
    let mut faces = a.faces().to_vec();
    faces.extend(a.faces().iter().map(|f| f.map(|v| v + n)));
    TriMesh::new("two tori", positions, faces).unwrap()
}

#[test]
fn disconnected_mesh_is_singular_with_component_count() {
    for null_space in [NullSpace::PinVertexZero, NullSpace::soft_pin()] {
        let err = PoissonSolver::new(&two_tori(), null_space).unwrap_err();
        let msg = err.to_string();
        assert!(
            matches!(
                err,
                PoissonError::SingularSystem {
                    components: 2,
                    unreferenced_vertices: 0,
                    zero_area_faces: 0,
                    ..
                }
            ),
            "{err:?}"
        );
        assert!(
            msg.contains("two tori")
                && msg.contains("2 connected component")
                && msg.contains("npr_geom::clean"),
            "{msg}"
        );
    }
}

#[test]
fn unreferenced_vertex_is_singular() {
    let t = torus(10, 6);
    let mut positions = t.positions().to_vec();
    positions.push(DVec3::new(3.0, 3.0, 3.0));
    let mesh = TriMesh::new("stray", positions, t.faces().to_vec()).unwrap();
    let err = PoissonSolver::new(&mesh, NullSpace::PinVertexZero).unwrap_err();
    assert!(
        matches!(
            err,
            PoissonError::SingularSystem {
                components: 2,
                unreferenced_vertices: 1,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(
        err.to_string()
            .contains("vertex 60 is not used by any face"),
        "{err}"
    );
}

#[test]
fn zero_area_face_is_singular() {
    let t = torus(10, 6);
    let mut positions = t.positions().to_vec();
    // Collapse vertex 7 onto vertex 0: the two faces that hold both become degenerate.
    positions[7] = positions[0];
    let mesh = TriMesh::new("flat", positions, t.faces().to_vec()).unwrap();
    let err = PoissonSolver::new(&mesh, NullSpace::PinVertexZero).unwrap_err();
    assert!(
        matches!(
            err,
            PoissonError::SingularSystem {
                components: 1,
                zero_area_faces: 2..,
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("has zero area"), "{err}");
}

#[test]
fn invalid_soft_pin_weight_is_rejected() {
    for weight in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let err = PoissonSolver::new(&torus(8, 6), NullSpace::SoftPin { weight }).unwrap_err();
        assert!(matches!(err, PoissonError::InvalidOption { .. }), "{err:?}");
    }
}

#[test]
fn non_finite_jacobians_are_rejected_with_their_index() {
    let mesh = torus(10, 6);
    let solver = PoissonSolver::new(&mesh, NullSpace::PinVertexZero).unwrap();
    let nf = mesh.face_count();
    let mut jac = vec![0.5f32; 2 * nf * 9];
    // Pose 1, face 17, row 2, column 1.
    jac[9 * nf + 9 * 17 + 3 * 2 + 1] = f32::NAN;
    let err = solver.solve_flat_to_vec(&jac).unwrap_err();
    match &err {
        PoissonError::NonFinite { what, index, value } => {
            assert_eq!(*what, "jacobians");
            assert_eq!(index, &vec![1, 17, 2, 1]);
            assert!(value.is_nan());
        }
        other => panic!("{other:?}"),
    }
    assert!(err.to_string().contains("[1, 17, 2, 1]"), "{err}");
    let mut grads = vec![0.0f64; 3 * mesh.vertex_count()];
    grads[3 * 5 + 2] = f64::INFINITY;
    let err = solver.adjoint_flat_to_vec(&grads).unwrap_err();
    assert!(
        matches!(&err, PoissonError::NonFinite { what: "vertex gradients", index, .. } if index == &vec![0, 5, 2]),
        "{err:?}"
    );
}

#[test]
fn huge_jacobians_report_a_non_finite_solution() {
    let mesh = torus(10, 6);
    let solver = PoissonSolver::new(&mesh, NullSpace::PinVertexZero).unwrap();
    let jac = vec![1.7e308f64; 9 * mesh.face_count()];
    let err = solver.solve_flat_to_vec(&jac).unwrap_err();
    assert!(
        matches!(err, PoissonError::NonFiniteSolution { pose: 0, .. }),
        "{err:?}"
    );
}

#[test]
fn shape_mismatches_name_expected_and_actual_shapes() {
    let mesh = torus(10, 6);
    let solver = PoissonSolver::new(&mesh, NullSpace::PinVertexZero).unwrap();
    let err = solver.solve_flat_to_vec(&[0.0f64; 100]).unwrap_err();
    assert!(
        err.to_string().contains("[B, 120, 3, 3]") && err.to_string().contains("100 values"),
        "{err}"
    );
    let jac = vec![0.0f64; 2 * 9 * 120];
    let mut out = vec![0.0f64; 3 * 60];
    let err = solver.solve_flat(&jac, &mut out).unwrap_err();
    assert!(
        err.to_string().contains("[2, 60, 3]") && err.to_string().contains("180 values"),
        "{err}"
    );
    let err = solver.adjoint_flat_to_vec(&[0.0f64; 7]).unwrap_err();
    assert!(err.to_string().contains("[B, 60, 3]"), "{err}");
    let other = torus(8, 6);
    let j = FaceJacobians::of_pose(&FaceGradients::new(&other).unwrap(), &other).unwrap();
    let err = solver.solve(&[j]).unwrap_err();
    assert!(matches!(err, PoissonError::ShapeMismatch { .. }), "{err:?}");
    assert!(
        err.to_string().contains("120 faces") && err.to_string().contains("96 faces"),
        "{err}"
    );
}

#[test]
fn an_empty_batch_is_fine() {
    let mesh = torus(10, 6);
    let solver = PoissonSolver::new(&mesh, NullSpace::PinVertexZero).unwrap();
    assert!(solver.solve_flat_to_vec::<f32>(&[]).unwrap().is_empty());
    assert!(solver.solve(&[]).unwrap().is_empty());
    assert!(solver.adjoint_flat_to_vec::<f64>(&[]).unwrap().is_empty());
}
