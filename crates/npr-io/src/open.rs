//! One door for mesh files: the reader is chosen from the file name, in one place.

use std::path::Path;

use npr_geom::{GeomError, Result, TriMesh};

use crate::gltf::GltfAsset;
use crate::obj::read_obj;

/// The mesh file formats npr reads, told apart by the file name's extension (any case).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshKind {
    /// Wavefront OBJ (`.obj`).
    Obj,
    /// glTF 2.0, as JSON (`.gltf`) or binary (`.glb`).
    Gltf,
}

impl MeshKind {
    /// The kind `path` names by its extension, `None` for any other name.
    pub fn of(path: impl AsRef<Path>) -> Option<Self> {
        let ext = path.as_ref().extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "obj" => Some(Self::Obj),
            "gltf" | "glb" => Some(Self::Gltf),
            _ => None,
        }
    }

    /// What a user may give where a mesh file is expected, for error messages.
    pub const EXPECTED: &'static str = "an .obj, .gltf or .glb mesh";
}

/// A mesh file as read by [`open_mesh_file`]: an OBJ's mesh, or a glTF asset (its rest mesh,
/// skins and animation clips).
#[derive(Debug)]
pub enum MeshFile {
    /// The mesh of an OBJ file.
    Obj(TriMesh),
    /// A glTF or GLB asset.
    Gltf(Box<GltfAsset>),
}

impl MeshFile {
    /// The mesh at rest: the OBJ's mesh, or the glTF's bind pose
    /// ([`GltfAsset::rest_mesh`]).
    pub fn rest_mesh(&self) -> Result<TriMesh> {
        match self {
            Self::Obj(mesh) => Ok(mesh.clone()),
            Self::Gltf(asset) => asset.rest_mesh(),
        }
    }

    /// The mesh at rest, taken out of an OBJ without a copy.
    pub fn into_rest_mesh(self) -> Result<TriMesh> {
        match self {
            Self::Obj(mesh) => Ok(mesh),
            Self::Gltf(asset) => asset.rest_mesh(),
        }
    }
}

/// Reads the mesh file `path` with the reader its name asks for ([`MeshKind::of`]).
///
/// Fails with [`GeomError::UnknownFormat`] for any other file name (naming the file and what is
/// accepted), and with the reader's error, naming the file and the element, otherwise.
pub fn open_mesh_file(path: impl AsRef<Path>) -> Result<MeshFile> {
    let path = path.as_ref();
    match MeshKind::of(path) {
        Some(MeshKind::Obj) => Ok(MeshFile::Obj(read_obj(path)?)),
        Some(MeshKind::Gltf) => Ok(MeshFile::Gltf(Box::new(GltfAsset::open(path)?))),
        None => Err(GeomError::UnknownFormat {
            path: path.to_path_buf(),
            expected: MeshKind::EXPECTED,
        }),
    }
}

/// Reads the mesh at rest of the file `path`: an OBJ's mesh or a glTF's bind pose.
///
/// `V  #V by 3` in the file's vertex order (glTF: welded by exact rest position), `F  #F by 3`.
/// Fails as [`open_mesh_file`] does.
pub fn open_mesh(path: impl AsRef<Path>) -> Result<TriMesh> {
    open_mesh_file(path)?.into_rest_mesh()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_come_from_the_extension_in_any_case() {
        for (name, kind) in [
            ("a/b.obj", Some(MeshKind::Obj)),
            ("B.OBJ", Some(MeshKind::Obj)),
            ("fox.glb", Some(MeshKind::Gltf)),
            ("fox.GlTf", Some(MeshKind::Gltf)),
            ("walk.poseset.gz", None),
            ("mesh.ply", None),
            ("folder", None),
        ] {
            assert_eq!(MeshKind::of(name), kind, "{name}");
        }
    }

    #[test]
    fn an_unknown_format_is_refused_naming_the_file_and_what_is_accepted() {
        let err = open_mesh("scans/bunny.ply").unwrap_err();
        let message = err.to_string();
        assert!(matches!(err, GeomError::UnknownFormat { .. }), "{err:?}");
        assert!(message.contains("scans/bunny.ply"), "{message}");
        assert!(message.contains(".obj, .gltf or .glb"), "{message}");
    }

    #[test]
    fn a_missing_file_is_an_io_error_naming_it() {
        let err = open_mesh("no/such/mesh.obj").unwrap_err();
        assert!(matches!(err, GeomError::Io { .. }), "{err:?}");
        assert!(err.to_string().contains("no/such/mesh.obj"), "{err}");
    }
}
