//! # npr-io
//!
//! Mesh files in and out of npr: Wavefront OBJ ([`obj`]) and glTF 2.0 ([`gltf`]: `.gltf` and
//! `.glb`, skinned animation sampled into meshes, morph-target export of motion sequences),
//! linear blend skinning ([`skinning`], shared by glTF skins and the data sets' rigs), and one
//! door for every mesh file: [`open_mesh`] and [`open_mesh_file`] decide by the file name what
//! reader to use, so no caller dispatches on extensions itself.
//!
//! Every reader returns npr-geom's [`TriMesh`](npr_geom::TriMesh) in the file's vertex order and
//! fails with a [`GeomError`](npr_geom::GeomError) that names the file and the element.
//!
//! ```
//! use npr_geom::primitives::torus;
//! use npr_io::{MeshKind, obj::write_obj, open_mesh};
//!
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("torus.obj");
//! write_obj(&path, &torus(16, 8, 1.0, 0.3, 0.0, 0)?)?;
//! assert_eq!(MeshKind::of(&path), Some(MeshKind::Obj));
//! // OBJ coordinates are written with Rust's shortest round-trip formatting: exact.
//! let back = open_mesh(&path)?;
//! assert_eq!(back.face_count(), 256);
//! assert!(open_mesh(dir.path().join("torus.ply")).is_err());
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod open;

pub mod gltf;
pub mod obj;
pub mod skinning;

pub use open::{MeshFile, MeshKind, open_mesh, open_mesh_file};
