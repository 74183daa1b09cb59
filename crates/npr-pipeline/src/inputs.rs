//! Opening the inputs a user names on the command line.

use std::path::Path;

use npr_data::PoseSet;
use npr_geom::TriMesh;
use npr_geom::io::gltf::GltfAsset;
use npr_geom::io::obj::read_obj;

use crate::{PipelineError, Result};

/// How to read a pose set from a path.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PoseSetSource {
    /// For a folder of OBJ files: the template's file name inside it.
    pub obj_template: String,
    /// For a glTF/GLB file: frames sampled per animation clip (both ends included).
    pub frames_per_clip: usize,
}

impl Default for PoseSetSource {
    fn default() -> Self {
        Self {
            obj_template: "template.obj".into(),
            frames_per_clip: 30,
        }
    }
}

impl PoseSetSource {
    /// Reads `path`: an npr-data cache (`.poseset`, `.poseset.gz`), a folder of OBJ files (the
    /// template and its poses, in natural name order) or a glTF/GLB with animation clips (the
    /// bind pose as template, every clip sampled).
    pub fn open(&self, path: &Path) -> Result<PoseSet> {
        let name = input_stem(path);
        let lower = path.to_string_lossy().to_ascii_lowercase();
        if path.is_dir() {
            Ok(PoseSet::from_obj_folder(name, path, &self.obj_template)?)
        } else if lower.ends_with(".poseset.gz") {
            Ok(PoseSet::read_cache_gz(path)?)
        } else if lower.ends_with(".poseset") {
            Ok(PoseSet::read_cache(path)?)
        } else if lower.ends_with(".gltf") || lower.ends_with(".glb") {
            let asset = GltfAsset::open(path)?;
            if asset.clips().is_empty() {
                return Err(PipelineError::InvalidArgument {
                    name: "poses",
                    message: format!(
                        "{} has no animation clip; give a glTF with animations, a folder of OBJ \
                         poses, or a .poseset file",
                        path.display()
                    ),
                });
            }
            Ok(PoseSet::from_gltf(name, &asset, self.frames_per_clip)?)
        } else if !path.exists() {
            Err(PipelineError::Io {
                path: path.to_path_buf(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
            })
        } else {
            Err(PipelineError::InvalidArgument {
                name: "poses",
                message: format!(
                    "{}: unknown kind; expected a folder of OBJ files, a .gltf/.glb with \
                     animation, or a .poseset(.gz) file",
                    path.display()
                ),
            })
        }
    }
}

/// The name an input file or folder gives its poses: the file name without `.gz`, `.poseset`
/// or its extension (`walk.poseset.gz` → `walk`, `Fox.glb` → `Fox`, `poses/` → `poses`).
pub fn input_stem(path: &Path) -> String {
    let Some(name) = path.file_name().map(|s| s.to_string_lossy().into_owned()) else {
        return "poses".into();
    };
    let lower = name.to_ascii_lowercase();
    let cut = [".poseset.gz", ".poseset"]
        .iter()
        .find(|ext| lower.ends_with(*ext))
        .map(|ext| name.len() - ext.len());
    match cut {
        Some(cut) => name[..cut].to_owned(),
        None if path.is_dir() => name,
        None => Path::new(&name)
            .file_stem()
            .map_or(name.clone(), |s| s.to_string_lossy().into_owned()),
    }
}

/// Reads a template mesh: an OBJ, the rest (bind) pose of a glTF/GLB, or the template of a
/// `.poseset(.gz)` cache.
pub fn open_template(path: &Path) -> Result<TriMesh> {
    let lower = path.to_string_lossy().to_ascii_lowercase();
    if lower.ends_with(".obj") {
        Ok(read_obj(path)?)
    } else if lower.ends_with(".gltf") || lower.ends_with(".glb") {
        Ok(GltfAsset::open(path)?.rest_mesh()?)
    } else if lower.ends_with(".poseset.gz") || lower.ends_with(".poseset") {
        let set = PoseSetSource::default().open(path)?;
        let mut template = set.template().clone();
        template.set_name(set.name());
        Ok(template)
    } else {
        Err(PipelineError::InvalidArgument {
            name: "template",
            message: format!(
                "{}: expected an .obj, .gltf, .glb mesh or a .poseset(.gz) file",
                path.display()
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_stems_drop_cache_and_mesh_extensions() {
        for (path, stem) in [
            ("a/walk.poseset.gz", "walk"),
            ("walk.POSESET", "walk"),
            ("Fox.glb", "Fox"),
            ("pose.1.obj", "pose.1"),
        ] {
            assert_eq!(input_stem(Path::new(path)), stem, "{path}");
        }
    }
}
