//! The Sumner & Popović deformation-transfer sets ("Deformation Transfer for Triangle Meshes",
//! SIGGRAPH 2004; research data, cite the paper; never copied into the repository).
//!
//! | set | template | poses | `#V` |
//! | --- | --- | --- | --- |
//! | [`cat`] | `cat-reference.obj` | `cat-01..09` | 7207 |
//! | [`lion`] | `lion-reference.obj` | `lion-01..09` | 5000 |
//! | [`horse_poses`], [`elephant_poses`] | `rest.obj` | `1..10` | 8431, 42321 |
//! | [`horse_gallop`], [`elephant_gallop`] | `rest.obj` | 48 frames | 8431, 42321 |
//!
//! Pose-wise references: lion-NN is the deformation transfer of cat-NN, elephant frame i that
//! of horse frame i; [`cat_lion`], [`horse_elephant_poses`] and [`horse_elephant_gallop`] return
//! such pairs with the pose order checked. Positions are in each file's own frame (the cat and
//! lion at their original scale, horse and elephant rescaled): normalize per identity with
//! [`PoseSet::normalized`].

use std::path::PathBuf;

use npr_geom::TriMesh;
use npr_io::obj::read_obj;

use crate::archive::{unpack_tar_xz, unpack_xz};
use crate::{DataError, DataPaths, PoseSet, Result, first_number};

/// A source set and a target set whose pose i is the reference for the source's pose i.
#[derive(Clone, Debug)]
pub struct ReferencePair {
    /// The source identity (cat, horse).
    pub source: PoseSet,
    /// The target identity (lion, elephant), pose-wise aligned with `source`.
    pub target: PoseSet,
}

impl ReferencePair {
    /// Checks that both sets have the same number of poses and that pose i of each carries the
    /// same number in its file name (`cat-07` ↔ `lion-07`, `0007.obj` ↔ `7.obj`).
    pub fn new(source: PoseSet, target: PoseSet) -> Result<Self> {
        let inconsistent = |message: String| DataError::Inconsistent {
            set: format!("{} → {}", source.name(), target.name()),
            message,
        };
        if source.len() != target.len() {
            return Err(inconsistent(format!(
                "{} source poses but {} reference poses",
                source.len(),
                target.len()
            )));
        }
        for (s, t) in source.poses().iter().zip(target.poses()) {
            let (ns, nt) = (number_of(s), number_of(t));
            if ns != nt {
                return Err(inconsistent(format!(
                    "pose {} is paired with {}: their numbers differ",
                    s.name(),
                    t.name()
                )));
            }
        }
        Ok(Self { source, target })
    }
}

fn number_of(mesh: &TriMesh) -> Option<u64> {
    let file = std::path::Path::new(mesh.name())
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    first_number(&file)
}

fn folder_set(paths: &DataPaths, folder: &str, template: &str) -> Result<PoseSet> {
    let dir = paths.shared_file(format!("sumner/{folder}"))?;
    PoseSet::from_obj_folder(folder, dir, template)
}

fn archive_set(paths: &DataPaths, stem: &str) -> Result<PoseSet> {
    let archive = paths.shared_file(format!("sumner/{stem}.tar.xz"))?;
    let unpacked = unpack_tar_xz(&archive, &paths.cache.join("sumner"))?;
    PoseSet::from_obj_folder(stem, unpacked.join(stem), "rest.obj")
}

/// The cat: `cat-reference.obj` and 9 poses (7207 vertices, 14410 faces).
pub fn cat(paths: &DataPaths) -> Result<PoseSet> {
    folder_set(paths, "cat-poses", "cat-reference.obj")
}

/// The lion: `lion-reference.obj` and 9 poses (5000 vertices, 9996 faces).
pub fn lion(paths: &DataPaths) -> Result<PoseSet> {
    folder_set(paths, "lion-poses", "lion-reference.obj")
}

/// The horse: `rest.obj` and poses `1..10` (8431 vertices, 16843 faces).
pub fn horse_poses(paths: &DataPaths) -> Result<PoseSet> {
    archive_set(paths, "horse-poses")
}

/// The elephant: `rest.obj` and poses `1..10` (42321 vertices, 84638 faces).
pub fn elephant_poses(paths: &DataPaths) -> Result<PoseSet> {
    archive_set(paths, "elephant-poses")
}

/// The horse gallop: `rest.obj` and 48 frames.
pub fn horse_gallop(paths: &DataPaths) -> Result<PoseSet> {
    archive_set(paths, "horse-gallop")
}

/// The elephant gallop: `rest.obj` and 48 frames, frame i transferred from horse frame i.
pub fn elephant_gallop(paths: &DataPaths) -> Result<PoseSet> {
    archive_set(paths, "elephant-gallop")
}

/// Cat poses with their lion references.
pub fn cat_lion(paths: &DataPaths) -> Result<ReferencePair> {
    ReferencePair::new(cat(paths)?, lion(paths)?)
}

/// Horse poses with their elephant references.
pub fn horse_elephant_poses(paths: &DataPaths) -> Result<ReferencePair> {
    ReferencePair::new(horse_poses(paths)?, elephant_poses(paths)?)
}

/// Horse gallop frames with their elephant references.
pub fn horse_elephant_gallop(paths: &DataPaths) -> Result<ReferencePair> {
    ReferencePair::new(horse_gallop(paths)?, elephant_gallop(paths)?)
}

/// The camel rest mesh (`camel-reference.obj.xz`, 21887 vertices, genus 3); no poses.
pub fn camel_reference(paths: &DataPaths) -> Result<TriMesh> {
    let archive = paths.shared_file("sumner/camel-reference.obj.xz")?;
    let file: PathBuf = unpack_xz(&archive, &paths.cache.join("sumner"))?;
    Ok(read_obj(file)?)
}
