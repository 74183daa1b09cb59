//! A template made ready for the networks: cleaned, then normalized to the unit cube.

use npr_geom::clean::CleanSummary;
use npr_geom::{CleanMap, CleanOptions, TriMesh, UnitCubeTransform, clean};

use crate::Result;

/// A template as the networks see it, with the way back to its own frame.
///
/// - `mesh  #V' by 3`: the template after [`npr_geom::clean()`] (welded, degenerate faces and
///   unreferenced vertices removed) and mapped into `[−½, ½]³` by its bounding box;
/// - `map`: replays the same cleaning on a pose of the original template (`#V` vertices);
/// - `transform`: the unit-cube map of the cleaned template, applied to every pose too, so
///   relative placement and scale between poses are kept.
#[derive(Clone, Debug)]
pub struct PreparedMesh {
    original: TriMesh,
    mesh: TriMesh,
    map: CleanMap,
    transform: UnitCubeTransform,
    summary: CleanSummary,
}

impl PreparedMesh {
    /// Cleans and normalizes `template`; fails (naming the mesh and the defect) when cleaning
    /// cannot repair it.
    pub fn new(template: &TriMesh) -> Result<Self> {
        let cleaned = clean(template, &CleanOptions::default())?;
        let transform = UnitCubeTransform::of_mesh(&cleaned.mesh)?;
        Ok(Self {
            original: template.clone(),
            mesh: transform.apply_mesh(&cleaned.mesh)?,
            map: cleaned.map,
            transform,
            summary: cleaned.summary,
        })
    }

    /// The template as given.
    pub fn original(&self) -> &TriMesh {
        &self.original
    }

    /// The cleaned, normalized template.
    pub fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    /// The unit-cube transform (of the cleaned template).
    pub fn transform(&self) -> &UnitCubeTransform {
        &self.transform
    }

    /// What cleaning removed.
    pub fn summary(&self) -> &CleanSummary {
        &self.summary
    }

    /// A pose of the original template, cleaned and normalized like the template; fails when
    /// its connectivity differs from the original template's (naming both).
    pub fn prepare_pose(&self, pose: &TriMesh) -> Result<TriMesh> {
        self.original.check_same_connectivity(pose)?;
        let cleaned = self.map.apply(pose)?;
        Ok(self.transform.apply_mesh(&cleaned)?)
    }

    /// A mesh in the normalized frame (the cleaned template's connectivity) mapped back to the
    /// template's own frame.
    pub fn to_own_frame(&self, normalized: &TriMesh) -> Result<TriMesh> {
        Ok(self.transform.invert_mesh(normalized)?)
    }
}
