//! One door for the pose inputs a user names: a folder of OBJ poses, a pose cache or a mesh file.
//! [`InputKind::of`] is the one place that tells them apart (by form and file name), on top of
//! npr-io's [`MeshKind::of`] for mesh files.

use std::path::Path;

use npr_geom::{GeomError, TriMesh};
use npr_io::MeshKind;
use npr_io::gltf::GltfAsset;

use crate::{DataError, PoseSet, Result};

/// The file-name endings of pose caches (any case) and whether each is gzip-compressed.
const CACHE_SUFFIXES: [(&str, bool); 2] = [(".poseset.gz", true), (".poseset", false)];

/// Whether `path`'s name is a pose cache's (`.poseset` or `.poseset.gz`, any case), and if so
/// whether it is gzip-compressed; the one reading of the suffixes, for writers too.
pub fn pose_cache_gzip(path: &Path) -> Option<bool> {
    let lower = path.to_string_lossy().to_ascii_lowercase();
    CACHE_SUFFIXES
        .iter()
        .find(|(suffix, _)| lower.ends_with(suffix))
        .map(|&(_, gzip)| gzip)
}

/// What a path names, by its form: a folder, a pose cache, or a mesh file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputKind {
    /// A folder of OBJ files.
    ObjFolder,
    /// An npr-data pose cache, gzip-compressed (`.poseset.gz`) or not (`.poseset`).
    PoseCache {
        /// Whether the cache is gzip-compressed.
        gzip: bool,
    },
    /// A mesh file (OBJ or glTF).
    Mesh(MeshKind),
}

impl InputKind {
    /// What is accepted where poses are expected, for error messages.
    pub const EXPECTED: &'static str =
        "a folder of .obj files, a .poseset(.gz) cache, or an .obj, .gltf or .glb mesh";

    /// The kind of input `path` is.
    ///
    /// Fails with [`GeomError::UnknownFormat`] for a name of any other kind (whether or not it
    /// exists: the name is what is wrong) and with [`DataError::Io`] (not found) for a path of a
    /// known kind that does not exist.
    pub fn of(path: &Path) -> Result<Self> {
        if path.is_dir() {
            return Ok(Self::ObjFolder);
        }
        let kind = if let Some(gzip) = pose_cache_gzip(path) {
            Self::PoseCache { gzip }
        } else if let Some(mesh) = MeshKind::of(path) {
            Self::Mesh(mesh)
        } else {
            return Err(GeomError::UnknownFormat {
                path: path.to_path_buf(),
                expected: Self::EXPECTED,
            }
            .into());
        };
        if !path.exists() {
            return Err(not_found(path));
        }
        Ok(kind)
    }
}

fn not_found(path: &Path) -> DataError {
    DataError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
    }
}

/// How [`open_poses`] reads the inputs whose form leaves a choice.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PoseFileOptions {
    /// For a folder of OBJ files: the template's file name inside it.
    pub obj_template: String,
    /// For a glTF/GLB file: frames sampled per animation clip (both ends included).
    pub frames_per_clip: usize,
}

impl Default for PoseFileOptions {
    fn default() -> Self {
        Self {
            obj_template: "template.obj".into(),
            frames_per_clip: 30,
        }
    }
}

/// Reads the pose set `path` names: a pose cache (`.poseset`, `.poseset.gz`), a folder of OBJ
/// files (the template and its poses, in natural name order) or a glTF/GLB with animation clips
/// (the bind pose as template, every clip sampled). Named by [`input_stem`].
///
/// Fails naming the file: not found, an unknown kind, a glTF without animation, an OBJ file
/// (one mesh is not a pose set), or the reader's error.
pub fn open_poses(path: &Path, options: &PoseFileOptions) -> Result<PoseSet> {
    let name = input_stem(path);
    match InputKind::of(path)? {
        InputKind::ObjFolder => PoseSet::from_obj_folder(name, path, &options.obj_template),
        InputKind::PoseCache { gzip: true } => PoseSet::read_cache_gz(path),
        InputKind::PoseCache { gzip: false } => PoseSet::read_cache(path),
        // Refused by its name: an OBJ holds one mesh, whatever its content.
        InputKind::Mesh(MeshKind::Obj) => Err(DataError::InvalidArgument {
            name: "poses",
            message: format!(
                "{} is one mesh, not a pose set; give a folder of OBJ poses with its \
                 template, a glTF with animations, or a .poseset file",
                path.display()
            ),
        }),
        InputKind::Mesh(MeshKind::Gltf) => {
            let asset = GltfAsset::open(path)?;
            if asset.clips().is_empty() {
                return Err(DataError::InvalidArgument {
                    name: "poses",
                    message: format!(
                        "{} has no animation clip; give a glTF with animations, a folder of OBJ \
                         poses, or a .poseset file",
                        path.display()
                    ),
                });
            }
            PoseSet::from_gltf(name, &asset, options.frames_per_clip)
        }
    }
}

/// Reads a template mesh: an OBJ, the rest (bind) pose of a glTF/GLB, or the template of a
/// pose cache, named after the set.
///
/// Fails naming the file: not found, a folder or an unknown kind, or the reader's error.
pub fn open_template(path: &Path) -> Result<TriMesh> {
    match InputKind::of(path)? {
        InputKind::Mesh(_) => Ok(npr_io::open_mesh(path)?),
        InputKind::PoseCache { .. } => {
            let set = open_poses(path, &PoseFileOptions::default())?;
            let mut template = set.template().clone();
            template.set_name(set.name());
            Ok(template)
        }
        InputKind::ObjFolder => Err(DataError::InvalidArgument {
            name: "template",
            message: format!(
                "{} is a folder; a template is an .obj, .gltf or .glb mesh or a .poseset(.gz) \
                 file",
                path.display()
            ),
        }),
    }
}

/// The name an input file or folder gives its poses: the file name without `.gz`, `.poseset`
/// or its extension (`walk.poseset.gz` → `walk`, `Fox.glb` → `Fox`, `poses/` → `poses`).
pub fn input_stem(path: &Path) -> String {
    let Some(name) = path.file_name().map(|s| s.to_string_lossy().into_owned()) else {
        return "poses".into();
    };
    let lower = name.to_ascii_lowercase();
    let cut = CACHE_SUFFIXES
        .iter()
        .find(|(suffix, _)| lower.ends_with(suffix))
        .map(|(suffix, _)| name.len() - suffix.len());
    match cut {
        Some(cut) => name[..cut].to_owned(),
        None if path.is_dir() => name,
        None => Path::new(&name)
            .file_stem()
            .map_or(name.clone(), |s| s.to_string_lossy().into_owned()),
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

    #[test]
    fn pose_cache_names_are_read_from_their_suffix_whether_or_not_they_exist() {
        for (path, gzip) in [
            ("out/mix.poseset.gz", Some(true)),
            ("MIX.POSESET", Some(false)),
            ("mix.gz", None),
            ("mix.obj", None),
        ] {
            assert_eq!(pose_cache_gzip(Path::new(path)), gzip, "{path}");
        }
    }

    #[test]
    fn inputs_are_told_apart_and_unknown_or_missing_ones_refused_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let file = |name: &str| {
            let p = dir.path().join(name);
            std::fs::write(&p, b"").unwrap();
            p
        };
        assert_eq!(InputKind::of(dir.path()).unwrap(), InputKind::ObjFolder);
        assert_eq!(
            InputKind::of(&file("w.POSESET.gz")).unwrap(),
            InputKind::PoseCache { gzip: true }
        );
        assert_eq!(
            InputKind::of(&file("w.poseset")).unwrap(),
            InputKind::PoseCache { gzip: false }
        );
        assert_eq!(
            InputKind::of(&file("fox.glb")).unwrap(),
            InputKind::Mesh(MeshKind::Gltf)
        );
        let unknown = InputKind::of(&file("scan.ply")).unwrap_err().to_string();
        assert!(
            unknown.contains("scan.ply") && unknown.contains(".poseset"),
            "{unknown}"
        );
        let missing = InputKind::of(&dir.path().join("gone.obj")).unwrap_err();
        assert!(matches!(missing, DataError::Io { .. }), "{missing:?}");
        let missing_unknown = InputKind::of(&dir.path().join("gone.stl")).unwrap_err();
        assert!(
            missing_unknown.to_string().contains(".obj"),
            "{missing_unknown}"
        );
        let one = dir.path().join("one.obj");
        std::fs::write(&one, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        let one_mesh = open_poses(&one, &PoseFileOptions::default()).unwrap_err();
        assert!(
            one_mesh.to_string().contains("not a pose set"),
            "{one_mesh}"
        );
    }
}
