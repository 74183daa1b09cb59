//! Normalization to the unit cube.
//!
//! `x' = (x − c) / s` with `c` the bounding-box centre and `s` its largest extent, so the mesh fits
//! in `[−½, ½]³` touching two opposite faces of the cube. The transform is returned so results can
//! be mapped back to the mesh's own frame.

use glam::DVec3;

use crate::{GeomError, Result, TriMesh};

/// A uniform scale and translation: `x' = (x − center) / scale`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UnitCubeTransform {
    /// Bounding-box centre of the original mesh.
    pub center: DVec3,
    /// Largest bounding-box extent of the original mesh.
    pub scale: f64,
}

impl UnitCubeTransform {
    /// The transform that maps `mesh` into the unit cube; fails for a mesh of zero extent.
    pub fn of_mesh(mesh: &TriMesh) -> Result<Self> {
        let b = mesh.bounding_box();
        let scale = b.extent().max_element();
        if scale <= 0.0 || !scale.is_finite() {
            return Err(GeomError::InvalidArgument {
                name: "mesh",
                message: format!(
                    "{}: bounding box has zero extent; a mesh to normalize needs faces of positive area",
                    mesh.name()
                ),
            });
        }
        Ok(Self {
            center: b.center(),
            scale,
        })
    }

    /// Maps a point into the unit cube.
    pub fn apply(&self, p: DVec3) -> DVec3 {
        (p - self.center) / self.scale
    }

    /// Maps a point from the unit cube back to the original frame.
    pub fn invert(&self, p: DVec3) -> DVec3 {
        p * self.scale + self.center
    }

    /// `mesh` (or a pose of it) mapped into the unit cube, sharing its face list.
    pub fn apply_mesh(&self, mesh: &TriMesh) -> Result<TriMesh> {
        self.map_mesh(mesh, |p| self.apply(p))
    }

    /// `mesh` mapped from the unit cube back to the original frame, sharing its face list.
    pub fn invert_mesh(&self, mesh: &TriMesh) -> Result<TriMesh> {
        self.map_mesh(mesh, |p| self.invert(p))
    }

    // Fails only when the map overflows f64 (a scale near the subnormal range).
    fn map_mesh(&self, mesh: &TriMesh, f: impl Fn(DVec3) -> DVec3) -> Result<TriMesh> {
        mesh.with_positions(
            mesh.name(),
            mesh.positions().iter().map(|&p| f(p)).collect(),
        )
    }
}

/// `mesh` normalized to the unit cube, and the transform used.
pub fn normalize_unit_cube(mesh: &TriMesh) -> Result<(TriMesh, UnitCubeTransform)> {
    let t = UnitCubeTransform::of_mesh(mesh)?;
    Ok((t.apply_mesh(mesh)?, t))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_unit_cube_and_inverts() {
        let m = TriMesh::new(
            "t",
            vec![
                DVec3::new(1.0, 2.0, 3.0),
                DVec3::new(5.0, 2.0, 3.0),
                DVec3::new(1.0, 4.0, 3.5),
            ],
            vec![[0, 1, 2]],
        )
        .unwrap();
        let (n, t) = normalize_unit_cube(&m).unwrap();
        let b = n.bounding_box();
        assert!((b.extent().max_element() - 1.0).abs() < 1e-15);
        assert!(b.center().length() < 1e-15);
        let back = t.invert_mesh(&n).unwrap();
        for (a, b) in back.positions().iter().zip(m.positions()) {
            assert!(a.distance(*b) < 1e-14);
        }
    }
}
