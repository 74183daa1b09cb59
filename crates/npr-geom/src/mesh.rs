//! The triangle mesh type.

use std::sync::Arc;

use glam::DVec3;

use crate::{GeomError, Result};

/// A shared, immutable face list.
///
/// `F  #F by 3` vertex indices per face, counter-clockwise seen from outside. Poses of one template
/// hold the same `Arc`, so a set of N poses stores the connectivity once and a connectivity check
/// is a pointer comparison in the common case.
pub type FaceList = Arc<[[u32; 3]]>;

/// Axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Smallest corner.
    pub min: DVec3,
    /// Largest corner.
    pub max: DVec3,
}

impl Aabb {
    /// Bounding box of a non-empty set of points; `None` for an empty set.
    pub fn of_points(points: &[DVec3]) -> Option<Self> {
        let first = *points.first()?;
        let (min, max) = points
            .iter()
            .fold((first, first), |(lo, hi), &p| (lo.min(p), hi.max(p)));
        Some(Self { min, max })
    }

    /// Centre of the box.
    pub fn center(&self) -> DVec3 {
        0.5 * (self.min + self.max)
    }

    /// Edge lengths of the box.
    pub fn extent(&self) -> DVec3 {
        self.max - self.min
    }

    /// Length of the diagonal.
    pub fn diagonal(&self) -> f64 {
        self.extent().length()
    }
}

/// A triangle mesh: f64 vertex positions and a shared u32 face list.
///
/// - `V  #V by 3` positions ([`DVec3`] per vertex)
/// - `F  #F by 3` vertex indices ([`FaceList`])
///
/// The constructors guarantee that every face index is in range and every coordinate is finite;
/// topological and geometric defects (zero-area faces, non-manifold edges, …) are reported by
/// [`crate::validate()`] and repaired by [`crate::clean()`].
#[derive(Clone, Debug)]
pub struct TriMesh {
    name: Arc<str>,
    positions: Vec<DVec3>,
    faces: FaceList,
}

impl TriMesh {
    /// Builds a mesh, checking face indices and coordinates.
    ///
    /// `name` labels the mesh in every error message (usually the file it came from).
    pub fn new(
        name: impl Into<Arc<str>>,
        positions: Vec<DVec3>,
        faces: Vec<[u32; 3]>,
    ) -> Result<Self> {
        Self::with_face_list(name, positions, faces.into())
    }

    /// Builds a mesh on an existing shared face list (for example a template's).
    pub fn with_face_list(
        name: impl Into<Arc<str>>,
        positions: Vec<DVec3>,
        faces: FaceList,
    ) -> Result<Self> {
        let name = name.into();
        if faces.is_empty() || positions.is_empty() {
            return Err(GeomError::EmptyMesh {
                mesh: name.to_string(),
                vertices: positions.len(),
                faces: faces.len(),
            });
        }
        if positions.len() > u32::MAX as usize {
            return Err(GeomError::TooManyVertices {
                mesh: name.to_string(),
                count: positions.len(),
            });
        }
        check_finite(&name, &positions)?;
        let n = positions.len();
        for (face, tri) in faces.iter().enumerate() {
            for (corner, &index) in tri.iter().enumerate() {
                if index as usize >= n {
                    return Err(GeomError::IndexOutOfRange {
                        mesh: name.to_string(),
                        face,
                        corner,
                        index,
                        vertex_count: n,
                    });
                }
            }
        }
        Ok(Self {
            name,
            positions,
            faces,
        })
    }

    /// A new pose of this mesh: the same face list with other positions.
    ///
    /// Fails when the vertex count differs or a coordinate is not finite.
    pub fn with_positions(&self, name: impl Into<Arc<str>>, positions: Vec<DVec3>) -> Result<Self> {
        let name = name.into();
        if positions.len() != self.positions.len() {
            return Err(GeomError::ConnectivityMismatch {
                template: self.name.to_string(),
                pose: name.to_string(),
                detail: format!(
                    "{} vertices instead of {}",
                    positions.len(),
                    self.positions.len()
                ),
            });
        }
        check_finite(&name, &positions)?;
        Ok(Self {
            name,
            positions,
            faces: self.faces.clone(),
        })
    }

    /// The label used in error messages.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Renames the mesh (for example after a transformation).
    pub fn set_name(&mut self, name: impl Into<Arc<str>>) {
        self.name = name.into();
    }

    /// `V  #V by 3` vertex positions.
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// Consumes the mesh and returns its positions.
    pub fn into_positions(self) -> Vec<DVec3> {
        self.positions
    }

    /// `F  #F by 3` faces.
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }

    /// The shared face list, to build poses that share it.
    pub fn face_list(&self) -> &FaceList {
        &self.faces
    }

    /// Number of vertices `#V`.
    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    /// Number of faces `#F`.
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// Bounding box of all vertices.
    pub fn bounding_box(&self) -> Aabb {
        Aabb::of_points(&self.positions).expect("constructors reject meshes without vertices")
    }

    /// Corner positions of face `f`.
    pub fn triangle(&self, f: usize) -> [DVec3; 3] {
        let [a, b, c] = self.faces[f];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Checks that `pose` has this mesh's vertex count and face list.
    pub fn check_same_connectivity(&self, pose: &TriMesh) -> Result<()> {
        let mismatch = |detail: String| GeomError::ConnectivityMismatch {
            template: self.name.to_string(),
            pose: pose.name.to_string(),
            detail,
        };
        if pose.vertex_count() != self.vertex_count() {
            return Err(mismatch(format!(
                "{} vertices instead of {}",
                pose.vertex_count(),
                self.vertex_count()
            )));
        }
        if Arc::ptr_eq(&self.faces, &pose.faces) {
            return Ok(());
        }
        if pose.face_count() != self.face_count() {
            return Err(mismatch(format!(
                "{} faces instead of {}",
                pose.face_count(),
                self.face_count()
            )));
        }
        match self
            .faces
            .iter()
            .zip(pose.faces.iter())
            .position(|(a, b)| a != b)
        {
            None => Ok(()),
            Some(f) => Err(mismatch(format!(
                "face {f} is {:?} instead of {:?}",
                pose.faces[f], self.faces[f]
            ))),
        }
    }
}

fn check_finite(name: &str, positions: &[DVec3]) -> Result<()> {
    for (vertex, p) in positions.iter().enumerate() {
        if let Some(axis) = (0..3).find(|&a| !p[a].is_finite()) {
            return Err(GeomError::NonFiniteCoordinate {
                mesh: name.to_string(),
                vertex,
                axis,
                value: p[axis],
            });
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tri() -> (Vec<DVec3>, Vec<[u32; 3]>) {
        (vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]])
    }

    #[test]
    fn rejects_index_out_of_range() {
        let (v, _) = tri();
        let err = TriMesh::new("t.obj", v, vec![[0, 1, 3]]).unwrap_err();
        assert!(matches!(
            err,
            GeomError::IndexOutOfRange {
                face: 0,
                corner: 2,
                index: 3,
                ..
            }
        ));
        assert!(err.to_string().contains("t.obj"));
    }

    #[test]
    fn rejects_nan() {
        let (mut v, f) = tri();
        v[1].y = f64::NAN;
        let err = TriMesh::new("t", v, f).unwrap_err();
        assert!(matches!(
            err,
            GeomError::NonFiniteCoordinate {
                vertex: 1,
                axis: 1,
                ..
            }
        ));
    }

    #[test]
    fn poses_share_faces() {
        let (v, f) = tri();
        let m = TriMesh::new("t", v.clone(), f).unwrap();
        let p = m
            .with_positions("p", v.iter().map(|x| *x * 2.0).collect())
            .unwrap();
        assert!(Arc::ptr_eq(m.face_list(), p.face_list()));
        m.check_same_connectivity(&p).unwrap();
        assert!(matches!(
            m.with_positions("q", vec![DVec3::ZERO]),
            Err(GeomError::ConnectivityMismatch { .. })
        ));
    }
}
