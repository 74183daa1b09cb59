//! The error type of npr-poisson.
//!
//! Every variant says what was wrong (with the mesh label, the offending element or the expected
//! and actual shapes) and how to fix it, so a message can be shown to a user as it is.

use npr_geom::GeomError;

/// Result with [`PoissonError`] as the default error.
pub type Result<T, E = PoissonError> = std::result::Result<T, E>;

/// What went wrong while building or using a [`crate::PoissonSolver`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PoissonError {
    /// The Poisson matrix of the template has a null space larger than the constants, so the
    /// solve has no unique answer.
    #[error(
        "{mesh}: the Poisson system is singular: {reason}; the mesh has {components} connected component(s) (counting each of its {unreferenced_vertices} unreferenced vertices as one) and {zero_area_faces} zero-area face(s), but the solve needs exactly one component and no zero-area face; clean the mesh first with `npr_geom::clean` (with `keep_largest_component: true`) and use the cleaned template and poses"
    )]
    SingularSystem {
        /// Template label.
        mesh: String,
        /// The first defect found, in words.
        reason: String,
        /// Connected components of the vertex graph (an unreferenced vertex is one on its own).
        components: usize,
        /// Vertices no face uses.
        unreferenced_vertices: usize,
        /// Faces with (numerically) zero area.
        zero_area_faces: usize,
    },
    /// A Jacobian (or an incoming gradient) entry is NaN or infinite.
    #[error(
        "{what}: entry {index:?} is {value}; every entry must be finite (check the network output for overflow or a diverging loss)"
    )]
    NonFinite {
        /// Which input it was (`jacobians` or `vertex gradients`).
        what: &'static str,
        /// Its index: `[pose, face, row, col]` for Jacobians, `[pose, vertex, axis]` for vertex
        /// gradients.
        index: Vec<usize>,
        /// The value.
        value: f64,
    },
    /// The solve produced a non-finite vertex (the input was finite but too large).
    #[error(
        "{mesh}: the solve for pose {pose} produced a non-finite coordinate at vertex {vertex}; the Jacobians are finite but so large that the result overflows, scale them down"
    )]
    NonFiniteSolution {
        /// Template label.
        mesh: String,
        /// Pose (batch) index.
        pose: usize,
        /// First vertex with a non-finite coordinate.
        vertex: usize,
    },
    /// An input or output buffer or tensor has the wrong shape.
    #[error("{what}: expected shape {expected}, got {actual}")]
    ShapeMismatch {
        /// Which argument.
        what: &'static str,
        /// The shape that was expected, for example `[B, 14410, 3, 3]`.
        expected: String,
        /// The shape that was passed.
        actual: String,
    },
    /// A tensor of a dtype the operation does not handle.
    #[error("{what}: dtype {dtype} is not supported; convert the tensor to f32 or f64 first")]
    UnsupportedDtype {
        /// Which argument.
        what: &'static str,
        /// Its dtype.
        dtype: String,
    },
    /// An option outside its valid range.
    #[error("invalid option {name}: {message}")]
    InvalidOption {
        /// Option name.
        name: &'static str,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// The sparse factorization failed for a reason other than singularity (for example memory).
    #[error("{mesh}: the sparse Cholesky factorization failed: {detail}")]
    Factorization {
        /// Template label.
        mesh: String,
        /// faer's error.
        detail: String,
    },
    /// The template mesh was rejected by npr-geom.
    #[error(transparent)]
    Geometry(#[from] GeomError),
    /// A candle error inside the tensor operation.
    #[error(transparent)]
    Candle(#[from] candle_core::Error),
}
