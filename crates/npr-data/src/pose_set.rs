//! A template mesh and its posed variations, all sharing one face list.
//!
//! - template: `V  #V by 3` rest positions, `F  #F by 3` faces
//! - poses: N meshes, each `V_i  #V by 3` in the template's vertex order, holding the template's
//!   [`FaceList`] `Arc` (so a set stores its connectivity once)
//! - an optional [`UnitCubeTransform`]: when present, the positions are in the unit cube and the
//!   transform maps them back to the source frame

use std::path::{Path, PathBuf};

use npr_geom::clean::CleanSummary;
use npr_geom::{CleanOptions, FaceList, TriMesh, UnitCubeTransform, clean};
use npr_io::gltf::GltfAsset;
use npr_io::obj::read_obj;

use crate::naming::natural_cmp;
use crate::{DataError, Result};

/// One identity: a template and N poses with the template's connectivity.
#[derive(Clone, Debug)]
pub struct PoseSet {
    name: String,
    template: TriMesh,
    poses: Vec<TriMesh>,
    transform: Option<UnitCubeTransform>,
}

impl PoseSet {
    /// Builds a set from generated or loaded meshes (positions in their own frame, no transform).
    ///
    /// Every pose must have the template's vertex count and face list; a pose with an equal but
    /// separately allocated face list is rebuilt on the template's `Arc`. Fails with
    /// [`DataError::Geom`] ([`npr_geom::GeomError::ConnectivityMismatch`], naming the template
    /// and the pose) otherwise. Zero poses are allowed (a template-only set).
    pub fn new(name: impl Into<String>, template: TriMesh, poses: Vec<TriMesh>) -> Result<Self> {
        let poses = poses
            .into_iter()
            .map(|pose| share_faces(&template, pose))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            name: name.into(),
            template,
            poses,
            transform: None,
        })
    }

    /// Reads a template OBJ and pose OBJs (in the order given).
    pub fn from_obj_files(
        name: impl Into<String>,
        template: impl AsRef<Path>,
        poses: &[PathBuf],
    ) -> Result<Self> {
        let template = read_obj(template)?;
        let poses = poses
            .iter()
            .map(|p| read_obj(p).map_err(DataError::from))
            .collect::<Result<Vec<_>>>()?;
        Self::new(name, template, poses)
    }

    /// Reads `dir/template` and every other `*.obj` file of `dir` as a pose, in natural name
    /// order (`2.obj` before `10.obj`); see [`crate::naming::natural_cmp`].
    ///
    /// Fails with [`DataError::Missing`] when the template is absent, [`DataError::NoPoses`]
    /// when there is no other OBJ file, and [`DataError::Geom`] for a malformed file or a pose
    /// whose connectivity differs from the template (the message names both files).
    pub fn from_obj_folder(
        name: impl Into<String>,
        dir: impl AsRef<Path>,
        template: &str,
    ) -> Result<Self> {
        let dir = dir.as_ref();
        let name = name.into();
        let template_path = dir.join(template);
        if !template_path.is_file() {
            return Err(DataError::Missing {
                path: template_path,
                hint: format!("the folder should hold the template `{template}` and pose OBJs"),
            });
        }
        let poses = list_obj_files(dir, |file| file != template)?;
        if poses.is_empty() {
            return Err(DataError::NoPoses {
                set: name,
                hint: format!("no `*.obj` besides `{template}` in {}", dir.display()),
            });
        }
        Self::from_obj_files(name, template_path, &poses)
    }

    /// Every clip of a glTF asset sampled at `frames_per_clip` evenly spaced times (both ends
    /// included), in clip order; the template is the rest (bind) pose. Pose names are
    /// `"<file>#clip=<name>@t=<time>"`.
    pub fn from_gltf(
        name: impl Into<String>,
        asset: &GltfAsset,
        frames_per_clip: usize,
    ) -> Result<Self> {
        let template = asset.rest_mesh()?;
        let mut poses = Vec::new();
        for clip in asset.clips() {
            poses.extend(asset.sample_clip(clip.index, frames_per_clip)?);
        }
        Self::new(name, template, poses)
    }

    /// The set's name (for example `cat` or `horse-gallop`).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The template (rest pose or reference mesh).
    pub fn template(&self) -> &TriMesh {
        &self.template
    }

    /// The posed variations, in set order.
    pub fn poses(&self) -> &[TriMesh] {
        &self.poses
    }

    /// Pose `i`.
    pub fn pose(&self, i: usize) -> Option<&TriMesh> {
        self.poses.get(i)
    }

    /// Number of poses N (the template not counted).
    pub fn len(&self) -> usize {
        self.poses.len()
    }

    /// Whether the set has no pose.
    pub fn is_empty(&self) -> bool {
        self.poses.is_empty()
    }

    /// Names of the poses (their source files or labels).
    pub fn pose_names(&self) -> impl Iterator<Item = &str> {
        self.poses.iter().map(|p| p.name())
    }

    /// The face list every mesh of the set shares.
    pub fn face_list(&self) -> &FaceList {
        self.template.face_list()
    }

    /// `#V`, the same for every mesh of the set.
    pub fn vertex_count(&self) -> usize {
        self.template.vertex_count()
    }

    /// `#F`, the same for every mesh of the set.
    pub fn face_count(&self) -> usize {
        self.template.face_count()
    }

    /// The normalization applied to the positions, if any.
    pub fn transform(&self) -> Option<&UnitCubeTransform> {
        self.transform.as_ref()
    }

    /// The set mapped into the unit cube by the template's bounding box (every pose by the same
    /// transform, so relative scale and placement are kept), recording the transform. A set
    /// that is already normalized is composed: the recorded transform maps to the original
    /// frame.
    pub fn normalized(&self) -> Result<Self> {
        let t = UnitCubeTransform::of_mesh(&self.template)?;
        let template = t.apply_mesh(&self.template)?;
        let poses = self
            .poses
            .iter()
            .map(|p| t.apply_mesh(p).map_err(DataError::from))
            .collect::<Result<Vec<_>>>()?;
        let transform = match self.transform {
            None => t,
            // x0 → (x0 − c0)/s0 = x1 → (x1 − c1)/s1 = (x0 − (c0 + s0 c1)) / (s0 s1)
            Some(t0) => UnitCubeTransform {
                center: t0.center + t0.scale * t.center,
                scale: t0.scale * t.scale,
            },
        };
        Ok(Self {
            name: self.name.clone(),
            template,
            poses,
            transform: Some(transform),
        })
    }

    /// Records `transform` as the one that produced these positions (used by the cache).
    pub fn with_transform(mut self, transform: Option<UnitCubeTransform>) -> Self {
        self.transform = transform;
        self
    }

    /// Cleans the template with [`npr_geom::clean()`] and replays the same map on every pose, so
    /// the cleaned set still shares one face list; returns what was removed.
    pub fn cleaned(&self, options: &CleanOptions) -> Result<(Self, CleanSummary)> {
        let cleaned = clean(&self.template, options)?;
        let poses = self
            .poses
            .iter()
            .map(|p| cleaned.map.apply(p).map_err(DataError::from))
            .collect::<Result<Vec<_>>>()?;
        let set = Self::new(self.name.clone(), cleaned.mesh, poses)?;
        Ok((set.with_transform(self.transform), cleaned.summary))
    }

    /// The set restricted to the poses at `indices` (in that order); fails for an index past
    /// [`len`](Self::len).
    pub fn select(&self, indices: &[usize]) -> Result<Self> {
        let poses = indices
            .iter()
            .map(|&i| {
                self.poses
                    .get(i)
                    .cloned()
                    .ok_or_else(|| DataError::InvalidArgument {
                        name: "indices",
                        message: format!(
                            "pose {i} does not exist, set {} has {} poses",
                            self.name,
                            self.poses.len()
                        ),
                    })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            name: self.name.clone(),
            template: self.template.clone(),
            poses,
            transform: self.transform,
        })
    }

    /// Consumes the set: (template, poses).
    pub fn into_parts(self) -> (TriMesh, Vec<TriMesh>) {
        (self.template, self.poses)
    }
}

/// `pose` on `template`'s face list `Arc`, after checking the connectivity.
fn share_faces(template: &TriMesh, pose: TriMesh) -> Result<TriMesh> {
    template.check_same_connectivity(&pose)?;
    if std::sync::Arc::ptr_eq(template.face_list(), pose.face_list()) {
        return Ok(pose);
    }
    let name = pose.name().to_owned();
    Ok(template.with_positions(name, pose.into_positions())?)
}

/// The `*.obj` files (any case) of `dir` whose file name `keep` accepts, in natural name order
/// (`2.obj` before `10.obj`).
pub fn list_obj_files(dir: &Path, keep: impl Fn(&str) -> bool) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(DataError::io(dir))? {
        let path = entry.map_err(DataError::io(dir))?.path();
        let Some(file) = path.file_name().and_then(|f| f.to_str()) else {
            continue;
        };
        let is_obj = npr_io::MeshKind::of(&path) == Some(npr_io::MeshKind::Obj);
        if is_obj && path.is_file() && keep(file) {
            files.push(path);
        }
    }
    files.sort_by(|a, b| natural_cmp(&file_name(a), &file_name(b)));
    Ok(files)
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default()
}
