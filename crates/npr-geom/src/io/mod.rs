//! Mesh file I/O: Wavefront OBJ and glTF 2.0 (`.gltf`, `.glb`), including morph-target export of
//! motion sequences.

pub mod gltf;
pub mod obj;
