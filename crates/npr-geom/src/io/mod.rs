//! Mesh file I/O: Wavefront OBJ and glTF 2.0 (`.gltf`, `.glb`).

pub mod gltf;
pub mod obj;
