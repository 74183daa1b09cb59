//! Full 3×3 deformation gradient of every face from a rest mesh to a posed copy (Sumner &
//! Popović, "Deformation Transfer for Triangle Meshes", SIGGRAPH 2004, Sec. 3).
//!
//! Inputs:
//! - `R  #V by 3` rest positions, `F  #F by 3` faces (no degenerate face)
//! - `P  #V by 3` posed positions on the same faces
//!
//! Output:
//! - `D  #F by 3 by 3` per face, row-major (`D[f][r][c]`, the layout of [`super::Jacobian`]):
//!   the linear map taking the rest face's frame `[v₁ − v₀, v₂ − v₀, n̂]` to the posed face's,
//!   `D = E_P · E_R⁻¹`, where `n̂ = (v₁ − v₀) × (v₂ − v₀) / √‖(v₁ − v₀) × (v₂ − v₀)‖` is the
//!   fourth vertex's offset, scaled so that a face's normal direction stretches with the square
//!   root of its area, as the paper prescribes.
//!
//! Unlike [`super::FaceJacobians`] (the tangential gradient `G · V`, which is blind to the
//! normal direction), `D` is defined off the rest face's plane too, so it can be applied to the
//! faces of *another* rest shape: solving the Poisson system of a second template with `D` as
//! the right-hand side transfers the pose to it (deformation transfer with the identity
//! correspondence).

use glam::{DMat3, DVec3};
use rayon::prelude::*;

use super::Jacobian;
use crate::{GeomError, Result, TriMesh};

/// `D  #F by 3 by 3`: the deformation gradient of every face from `rest` to `posed`.
///
/// Fails when the two meshes do not share their faces ([`GeomError::ConnectivityMismatch`]) or
/// when a rest face is degenerate ([`GeomError::ZeroAreaFace`]: its frame has no inverse).
/// A degenerate *posed* face is allowed: its gradient is singular, which is what it is.
pub fn deformation_gradients(rest: &TriMesh, posed: &TriMesh) -> Result<Vec<Jacobian>> {
    rest.check_same_connectivity(posed)?;
    super::reject_degenerate_faces(rest)?;
    let frame = |[a, b, c]: [DVec3; 3]| {
        let (e1, e2) = (b - a, c - a);
        let n = e1.cross(e2);
        let len = n.length();
        let n = if len > 0.0 { n / len.sqrt() } else { n };
        DMat3::from_cols(e1, e2, n)
    };
    (0..rest.face_count())
        .into_par_iter()
        .with_min_len(4096)
        .map(|f| {
            let rest_frame = frame(rest.triangle(f));
            let det = rest_frame.determinant();
            if !(det.is_finite() && det != 0.0) {
                return Err(GeomError::ZeroAreaFace {
                    mesh: rest.name().to_string(),
                    face: f,
                    vertices: rest.faces()[f],
                    double_area: rest_frame.col(2).length_squared(),
                });
            }
            let d = frame(posed.triangle(f)) * rest_frame.inverse();
            Ok(std::array::from_fn(|r| {
                std::array::from_fn(|c| d.col(c)[r])
            }))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::{FaceGradients, FaceJacobians};

    fn tetrahedron() -> TriMesh {
        TriMesh::new(
            "tet",
            vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::new(0.3, 0.2, 1.0)],
            vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]],
        )
        .unwrap()
    }

    fn mapped(m: &TriMesh, f: impl Fn(DVec3) -> DVec3) -> TriMesh {
        m.with_positions("p", m.positions().iter().map(|&p| f(p)).collect())
            .unwrap()
    }

    fn close(d: &Jacobian, a: DMat3, tol: f64) -> bool {
        (0..3).all(|r| (0..3).all(|c| (d[r][c] - a.col(c)[r]).abs() < tol))
    }

    #[test]
    fn rest_itself_is_the_identity() {
        let m = tetrahedron();
        for d in deformation_gradients(&m, &m).unwrap() {
            assert!(close(&d, DMat3::IDENTITY, 1e-14));
        }
    }

    #[test]
    fn a_rotation_is_recovered_exactly_and_translation_is_ignored() {
        let m = tetrahedron();
        let r = DMat3::from_axis_angle(DVec3::new(1.0, 2.0, 0.5).normalize(), 0.9);
        let posed = mapped(&m, |p| r * p + DVec3::new(3.0, -1.0, 2.0));
        for d in deformation_gradients(&m, &posed).unwrap() {
            assert!(close(&d, r, 1e-12));
        }
    }

    #[test]
    fn a_uniform_scale_scales_the_normal_by_its_square_root_times_the_scale() {
        // Edges scale by s, so the scaled normal √‖e₁ × e₂‖ scales by s as well: D = s·I.
        let m = tetrahedron();
        let posed = mapped(&m, |p| 2.5 * p);
        for d in deformation_gradients(&m, &posed).unwrap() {
            assert!(close(&d, DMat3::from_diagonal(DVec3::splat(2.5)), 1e-12));
        }
    }

    #[test]
    fn in_plane_part_matches_the_tangential_jacobian() {
        // On the rest face's plane D agrees with the gradient G·V: D·P_T = J for the projector
        // P_T = I − n nᵀ.
        let m = tetrahedron();
        let a = DMat3::from_cols_array(&[1.0, 0.2, -0.3, 0.5, 1.5, 0.1, 0.0, -0.4, 0.8]);
        let posed = mapped(&m, |p| a * p);
        let d = deformation_gradients(&m, &posed).unwrap();
        let j = FaceJacobians::of_pose(&FaceGradients::new(&m).unwrap(), &posed).unwrap();
        let normals = crate::ops::face_normals(&m).unwrap();
        for ((d, j), n) in d.iter().zip(j.per_face()).zip(normals) {
            let dm = DMat3::from_cols_array_2d(d).transpose();
            let projector = DMat3::IDENTITY - DMat3::from_cols(n * n.x, n * n.y, n * n.z);
            let dp = dm * projector;
            for (r, row) in j.iter().enumerate() {
                for (c, &entry) in row.iter().enumerate() {
                    assert!((dp.col(c)[r] - entry).abs() < 1e-12, "{r} {c}");
                }
            }
        }
    }

    #[test]
    fn a_degenerate_rest_face_and_other_faces_are_refused() {
        let flat = TriMesh::new(
            "flat",
            vec![DVec3::ZERO, DVec3::X, DVec3::X * 2.0],
            vec![[0, 1, 2]],
        )
        .unwrap();
        let err = deformation_gradients(&flat, &flat).unwrap_err();
        assert!(
            matches!(err, GeomError::ZeroAreaFace { face: 0, .. }),
            "{err}"
        );
        let other = TriMesh::new(
            "one",
            vec![DVec3::ZERO, DVec3::X, DVec3::Y],
            vec![[0, 2, 1]],
        )
        .unwrap();
        let tri = TriMesh::new(
            "two",
            vec![DVec3::ZERO, DVec3::X, DVec3::Y],
            vec![[0, 1, 2]],
        )
        .unwrap();
        assert!(deformation_gradients(&tri, &other).is_err());
    }
}
