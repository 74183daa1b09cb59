//! The Khronos glTF characters (Fox, CesiumMan, …) sampled into pose sets.
//!
//! The assets are redistributable with attribution (see `assets/README.md`); the rest mesh is
//! welded by npr-geom, so every frame shares one face list.

use std::path::Path;

use npr_io::gltf::GltfAsset;

use crate::{DataPaths, PoseSet, Result};

/// Frames per clip used by [`fox`] and [`cesium_man`] when none is given.
pub const DEFAULT_FRAMES_PER_CLIP: usize = 30;

/// Opens a `.glb`/`.gltf` file and samples every clip at `frames_per_clip` evenly spaced times;
/// the set is named after the file stem.
pub fn gltf_pose_set(path: impl AsRef<Path>, frames_per_clip: usize) -> Result<PoseSet> {
    let path = path.as_ref();
    let asset = GltfAsset::open(path)?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string());
    PoseSet::from_gltf(name, &asset, frames_per_clip)
}

/// `gltf/Fox.glb` of the shared data: 3 clips (Survey, Walk, Run).
pub fn fox(paths: &DataPaths, frames_per_clip: usize) -> Result<PoseSet> {
    gltf_pose_set(paths.shared_file("gltf/Fox.glb")?, frames_per_clip)
}

/// `gltf/CesiumMan.glb` of the shared data: one 2 s clip.
pub fn cesium_man(paths: &DataPaths, frames_per_clip: usize) -> Result<PoseSet> {
    gltf_pose_set(paths.shared_file("gltf/CesiumMan.glb")?, frames_per_clip)
}
