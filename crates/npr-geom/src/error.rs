//! The error type of npr-geom.
//!
//! Every variant names the mesh (its file path or the label it was built with), the element that is
//! wrong, and what to do about it, so a message can be shown to a user as it is.

use std::path::PathBuf;

/// Result with [`GeomError`] as the default error.
pub type Result<T, E = GeomError> = std::result::Result<T, E>;

/// What was wrong with a mesh, a file or an argument.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GeomError {
    /// A face refers to a vertex that does not exist.
    #[error(
        "{mesh}: face {face} (corner {corner}) refers to vertex {index}, but the mesh has only {vertex_count} vertices; fix the face list or supply the missing vertices"
    )]
    IndexOutOfRange {
        /// Mesh label.
        mesh: String,
        /// Face index.
        face: usize,
        /// Corner of the face (0, 1 or 2).
        corner: usize,
        /// The offending vertex index.
        index: u32,
        /// Number of vertices the mesh has.
        vertex_count: usize,
    },
    /// A coordinate is NaN or infinite.
    #[error(
        "{mesh}: vertex {vertex} has a non-finite coordinate ({value} on axis {axis}); fix the source data or remove the vertex"
    )]
    NonFiniteCoordinate {
        /// Mesh label.
        mesh: String,
        /// Vertex index.
        vertex: usize,
        /// Axis (0 = x, 1 = y, 2 = z).
        axis: usize,
        /// The coordinate value.
        value: f64,
    },
    /// A mesh without vertices or faces.
    #[error(
        "{mesh}: the mesh has {vertices} vertices and {faces} faces; a triangle mesh needs at least one face"
    )]
    EmptyMesh {
        /// Mesh label.
        mesh: String,
        /// Vertex count.
        vertices: usize,
        /// Face count.
        faces: usize,
    },
    /// More vertices than a `u32` face index can address.
    #[error("{mesh}: {count} vertices exceed the 32-bit index range; split the mesh")]
    TooManyVertices {
        /// Mesh label.
        mesh: String,
        /// Vertex count.
        count: usize,
    },
    /// A face whose three corners are (numerically) collinear or coincide.
    #[error(
        "{mesh}: face {face} (vertices {} {} {}) has zero area (double area {double_area:e}); remove degenerate faces with `clean`",
        vertices[0], vertices[1], vertices[2]
    )]
    ZeroAreaFace {
        /// Mesh label.
        mesh: String,
        /// Face index.
        face: usize,
        /// Its vertex indices.
        vertices: [u32; 3],
        /// Its double area.
        double_area: f64,
    },
    /// A vertex that no face uses.
    #[error(
        "{mesh}: vertex {vertex} is not used by any face ({count} unreferenced in all); remove them with `clean`"
    )]
    UnreferencedVertex {
        /// Mesh label.
        mesh: String,
        /// First unreferenced vertex.
        vertex: u32,
        /// How many there are.
        count: usize,
    },
    /// Two vertices at the same position.
    #[error(
        "{mesh}: vertex {vertex} duplicates vertex {first} ({count} duplicates in all); weld them with `clean`"
    )]
    DuplicateVertex {
        /// Mesh label.
        mesh: String,
        /// The later vertex.
        vertex: u32,
        /// The earlier vertex at the same position.
        first: u32,
        /// How many duplicates there are.
        count: usize,
    },
    /// An edge shared by more than two faces.
    #[error(
        "{mesh}: edge ({}, {}) is shared by {faces} faces, a manifold edge has at most two ({count} such edges); repair the mesh, for example by removing duplicate or overlapping faces",
        edge[0], edge[1]
    )]
    NonManifoldEdge {
        /// Mesh label.
        mesh: String,
        /// The edge, smaller index first.
        edge: [u32; 2],
        /// How many faces share it.
        faces: usize,
        /// How many non-manifold edges there are.
        count: usize,
    },
    /// A vertex whose faces form several fans (a "bow tie").
    #[error(
        "{mesh}: vertex {vertex} joins {fans} separate fans of faces ({count} such vertices); split the vertex or repair the mesh"
    )]
    NonManifoldVertex {
        /// Mesh label.
        mesh: String,
        /// Vertex index.
        vertex: u32,
        /// Number of face fans around it.
        fans: usize,
        /// How many non-manifold vertices there are.
        count: usize,
    },
    /// A mesh made of several pieces.
    #[error(
        "{mesh}: the mesh has {components} connected components (the largest has {largest_faces} of {faces} faces); keep the largest with `clean` (keep_largest_component) or fix the source"
    )]
    Disconnected {
        /// Mesh label.
        mesh: String,
        /// Number of components.
        components: usize,
        /// Face count of the largest.
        largest_faces: usize,
        /// Total face count.
        faces: usize,
    },
    /// A mesh with holes where a closed surface was required.
    #[error(
        "{mesh}: the surface has {loops} boundary loop(s) (one passes through vertex {first_vertex}) but a closed surface was required; fill the holes or allow boundaries"
    )]
    Boundary {
        /// Mesh label.
        mesh: String,
        /// Number of boundary loops.
        loops: usize,
        /// A vertex on the first loop.
        first_vertex: u32,
    },
    /// A pose whose vertex count or face list differs from its template.
    #[error(
        "pose {pose} does not share the connectivity of template {template}: {detail}; every pose must have the template's vertices in the same order and the same face list"
    )]
    ConnectivityMismatch {
        /// Template label.
        template: String,
        /// Pose label.
        pose: String,
        /// What differs.
        detail: String,
    },
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A file name whose kind npr does not read.
    #[error("{}: unknown file kind; expected {expected}", path.display())]
    UnknownFormat {
        /// The file.
        path: PathBuf,
        /// What is accepted there, for example `an .obj, .gltf or .glb mesh`.
        expected: &'static str,
    },
    /// A malformed OBJ file.
    #[error("{}:{line}: {message}", path.display())]
    Obj {
        /// The file.
        path: PathBuf,
        /// 1-based line number (0 when the problem is the file as a whole).
        line: usize,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A malformed or unsupported glTF file.
    #[error("{}: {element}: {message}", path.display())]
    Gltf {
        /// The file.
        path: PathBuf,
        /// The glTF element, for example `mesh 0 primitive 1 attribute POSITION`.
        element: String,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// A motion sequence that cannot be written as glTF (an unknown file extension, a value
    /// outside f32, a file beyond the GLB size limit).
    #[error("cannot write {destination}: {element}: {message}")]
    GltfExport {
        /// The file being written, or `GLB bytes` / `glTF JSON` for the in-memory encoders.
        destination: String,
        /// What cannot be written, for example ``frame 3 (`walk.obj`) vertex 17``.
        element: String,
        /// What is wrong and how to fix it.
        message: String,
    },
    /// An argument outside its valid range.
    #[error("invalid argument {name}: {message}")]
    InvalidArgument {
        /// Argument name.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
}
