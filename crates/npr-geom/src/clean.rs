//! Mesh cleaning that every pose of a template can repeat.
//!
//! Inputs:
//! - a [`TriMesh`] (`V  #V by 3`, `F  #F by 3`)
//! - [`CleanOptions`]
//!
//! Output:
//! - the cleaned mesh (`V'  #V' by 3`, `F'  #F' by 3`, vertices in their original relative order)
//! - a [`CleanMap`]: `old → new` vertex map and `new → old` face map, which
//!   [`CleanMap::apply`] replays on any pose of the original mesh
//! - a [`CleanSummary`] of what was removed
//!
//! Steps, in order: weld vertices at the same position (the first index is kept), drop faces that
//! became degenerate or have zero area, drop repeated faces (same three vertices in any order),
//! optionally keep only the largest connected component, and drop vertices no face uses. Each step
//! only removes things the next steps cannot bring back, so cleaning is idempotent.

use std::collections::HashSet;
use std::fmt;
use std::sync::Arc;

use glam::DVec3;

use crate::ops::is_degenerate_triangle;
use crate::topology::{
    component_sizes, face_components, referenced_vertices, weld_representatives,
};
use crate::{FaceList, GeomError, Result, TriMesh};

/// What [`clean`] does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CleanOptions {
    /// Weld vertices closer than this fraction of the bounding-box diagonal; 0 (the default)
    /// welds only bit-identical positions, as seam-split glTF and OBJ exports produce.
    pub weld_tolerance: f64,
    /// Keep only the connected component with the most faces (default: false).
    pub keep_largest_component: bool,
}

impl Default for CleanOptions {
    fn default() -> Self {
        Self {
            weld_tolerance: 0.0,
            keep_largest_component: false,
        }
    }
}

/// Counts of what [`clean`] removed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CleanSummary {
    /// Vertices merged into an earlier one at the same position.
    pub welded_vertices: usize,
    /// Faces removed because they had zero area (after welding).
    pub degenerate_faces: usize,
    /// Faces removed because another face has the same three vertices.
    pub duplicate_faces: usize,
    /// Connected components removed by `keep_largest_component`.
    pub removed_components: usize,
    /// Faces of those components.
    pub removed_component_faces: usize,
    /// Vertices removed because no remaining face uses them (not counting welded ones).
    pub unreferenced_vertices: usize,
}

impl CleanSummary {
    /// Whether cleaning changed nothing.
    pub fn is_unchanged(&self) -> bool {
        *self == Self::default()
    }
}

impl fmt::Display for CleanSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "welded {} vertices, removed {} zero-area faces, {} duplicate faces, {} components ({} faces), {} unreferenced vertices",
            self.welded_vertices,
            self.degenerate_faces,
            self.duplicate_faces,
            self.removed_components,
            self.removed_component_faces,
            self.unreferenced_vertices
        )
    }
}

/// How an original mesh maps onto its cleaned version; replays the cleaning on poses.
#[derive(Clone, Debug)]
pub struct CleanMap {
    template: Arc<str>,
    original_faces: FaceList,
    cleaned_faces: FaceList,
    old_to_new: Vec<Option<u32>>,
    new_to_old: Vec<u32>,
    kept_faces: Vec<u32>,
}

impl CleanMap {
    /// `#V` entries: the cleaned index of every original vertex (`None` when removed; a welded
    /// vertex maps to the vertex it was welded to).
    pub fn old_to_new(&self) -> &[Option<u32>] {
        &self.old_to_new
    }

    /// `#V'` entries: the original vertex each cleaned vertex takes its position from.
    pub fn new_to_old(&self) -> &[u32] {
        &self.new_to_old
    }

    /// `#F'` entries: the original face each cleaned face comes from.
    pub fn kept_faces(&self) -> &[u32] {
        &self.kept_faces
    }

    /// Cleans a pose of the original mesh the same way: same vertices kept, same face list (the
    /// cleaned mesh's shared one). Fails when `pose` does not share the original connectivity.
    pub fn apply(&self, pose: &TriMesh) -> Result<TriMesh> {
        let mismatch = |detail: String| GeomError::ConnectivityMismatch {
            template: self.template.to_string(),
            pose: pose.name().to_string(),
            detail,
        };
        if pose.vertex_count() != self.old_to_new.len() {
            return Err(mismatch(format!(
                "{} vertices instead of {}",
                pose.vertex_count(),
                self.old_to_new.len()
            )));
        }
        if !Arc::ptr_eq(pose.face_list(), &self.original_faces)
            && pose.faces() != &self.original_faces[..]
        {
            return Err(mismatch("a different face list".into()));
        }
        let positions = self
            .new_to_old
            .iter()
            .map(|&o| pose.positions()[o as usize])
            .collect();
        TriMesh::with_face_list(pose.name(), positions, self.cleaned_faces.clone())
    }
}

/// A cleaned mesh with the map that produced it.
#[derive(Clone, Debug)]
pub struct CleanedMesh {
    /// The cleaned mesh.
    pub mesh: TriMesh,
    /// Original → cleaned correspondence.
    pub map: CleanMap,
    /// What was removed.
    pub summary: CleanSummary,
}

/// Cleans `mesh`; see the module documentation. Fails when nothing would remain.
pub fn clean(mesh: &TriMesh, options: &CleanOptions) -> Result<CleanedMesh> {
    let n = mesh.vertex_count();
    let positions = mesh.positions();
    let mut summary = CleanSummary::default();

    let tolerance = options.weld_tolerance * mesh.bounding_box().diagonal();
    let rep = weld_representatives(positions, tolerance);
    summary.welded_vertices = rep
        .iter()
        .enumerate()
        .filter(|&(i, &r)| r as usize != i)
        .count();

    // Faces on representatives, without degenerate or repeated ones.
    let mut seen: HashSet<[u32; 3]> = HashSet::with_capacity(mesh.face_count());
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(mesh.face_count());
    let mut kept_faces: Vec<u32> = Vec::with_capacity(mesh.face_count());
    for (f, tri) in mesh.faces().iter().enumerate() {
        let t = tri.map(|v| rep[v as usize]);
        let p = t.map(|v| positions[v as usize]);
        if is_degenerate_triangle(p[0], p[1], p[2]) {
            summary.degenerate_faces += 1;
            continue;
        }
        let mut key = t;
        key.sort_unstable();
        if !seen.insert(key) {
            summary.duplicate_faces += 1;
            continue;
        }
        faces.push(t);
        kept_faces.push(f as u32);
    }

    if options.keep_largest_component && !faces.is_empty() {
        let labels = face_components(&faces, n);
        let (sizes, largest) = component_sizes(&labels);
        summary.removed_components = sizes.len() - 1;
        summary.removed_component_faces = faces.len() - sizes[0];
        (faces, kept_faces) = faces
            .into_iter()
            .zip(kept_faces)
            .zip(labels)
            .filter(|&(_, l)| Some(l) == largest)
            .map(|(pair, _)| pair)
            .unzip();
    }

    let used = referenced_vertices(&faces, n);
    let mut old_to_new = vec![None; n];
    let mut new_to_old = Vec::new();
    for v in 0..n {
        if used[v] {
            old_to_new[v] = Some(new_to_old.len() as u32);
            new_to_old.push(v as u32);
        }
    }
    for v in 0..n {
        if rep[v] as usize != v {
            old_to_new[v] = old_to_new[rep[v] as usize];
        }
    }
    // Welded vertices are counted once, as welded, even when their representative went too.
    summary.unreferenced_vertices = (0..n).filter(|&v| rep[v] as usize == v && !used[v]).count();

    if faces.is_empty() {
        return Err(GeomError::EmptyMesh {
            mesh: mesh.name().to_string(),
            vertices: new_to_old.len(),
            faces: 0,
        });
    }
    let faces: Vec<[u32; 3]> = faces
        .iter()
        .map(|t| t.map(|v| old_to_new[v as usize].expect("face vertices are used")))
        .collect();
    let new_positions: Vec<DVec3> = new_to_old.iter().map(|&o| positions[o as usize]).collect();
    let cleaned = TriMesh::new(mesh.name(), new_positions, faces)?;
    let map = CleanMap {
        template: mesh.name().into(),
        original_faces: mesh.face_list().clone(),
        cleaned_faces: cleaned.face_list().clone(),
        old_to_new,
        new_to_old,
        kept_faces,
    };
    Ok(CleanedMesh {
        mesh: cleaned,
        map,
        summary,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two triangles sharing an edge through a duplicated vertex pair, a degenerate face,
    /// a repeated face, an unreferenced vertex and a separate small triangle.
    fn messy() -> TriMesh {
        let v = vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::Y,
            DVec3::X, // 3 duplicates 1
            DVec3::new(1.0, 1.0, 0.0),
            DVec3::new(9.0, 9.0, 9.0), // 5 unreferenced
            DVec3::new(5.0, 0.0, 0.0),
            DVec3::new(6.0, 0.0, 0.0),
            DVec3::new(5.0, 1.0, 0.0),
            DVec3::new(2.0, 0.0, 0.0), // 9 collinear with 0 and 1
        ];
        let f = vec![[0, 1, 2], [3, 4, 2], [0, 1, 9], [2, 1, 0], [6, 7, 8]];
        TriMesh::new("messy", v, f).unwrap()
    }

    #[test]
    fn removes_each_defect_and_reports_it() {
        let c = clean(
            &messy(),
            &CleanOptions {
                keep_largest_component: true,
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(
            c.summary,
            CleanSummary {
                welded_vertices: 1,
                degenerate_faces: 1,
                duplicate_faces: 1,
                removed_components: 1,
                removed_component_faces: 1,
                unreferenced_vertices: 5,
            }
        );
        assert_eq!(c.mesh.vertex_count(), 4);
        assert_eq!(c.mesh.faces(), &[[0, 1, 2], [1, 3, 2]]);
        assert_eq!(c.map.kept_faces(), &[0, 1]);
        assert_eq!(c.map.old_to_new()[3], Some(1));
        assert_eq!(c.map.old_to_new()[5], None);
    }

    #[test]
    fn replays_on_poses_and_is_idempotent() {
        let m = messy();
        let opts = CleanOptions::default();
        let c = clean(&m, &opts).unwrap();
        let pose = m
            .with_positions(
                "pose",
                m.positions().iter().map(|p| *p * 2.0 + DVec3::Z).collect(),
            )
            .unwrap();
        let cp = c.map.apply(&pose).unwrap();
        assert!(Arc::ptr_eq(cp.face_list(), c.mesh.face_list()));
        for (a, b) in cp.positions().iter().zip(c.mesh.positions()) {
            assert_eq!(*a, *b * 2.0 + DVec3::Z);
        }
        let again = clean(&c.mesh, &opts).unwrap();
        assert!(again.summary.is_unchanged());
        assert_eq!(again.mesh.faces(), c.mesh.faces());
        let other =
            TriMesh::new("o", vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]]).unwrap();
        assert!(matches!(
            c.map.apply(&other),
            Err(GeomError::ConnectivityMismatch { .. })
        ));
    }
}
