//! Errors of npr-eval.

use npr_geom::{GeomError, TriMesh};

/// Why two meshes cannot be compared.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The prediction and the reference have different vertex counts.
    #[error(
        "{predicted} has {predicted_vertices} vertices but its reference {reference} has \
         {reference_vertices}; compare a transferred pose with the same identity's ground truth \
         (same template, same vertex order)"
    )]
    VertexCount {
        /// Name of the prediction.
        predicted: String,
        /// Its vertex count.
        predicted_vertices: usize,
        /// Name of the reference.
        reference: String,
        /// Its vertex count.
        reference_vertices: usize,
    },
    /// A mesh with no vertices.
    #[error("{0} has no vertices; there is nothing to compare")]
    Empty(String),
    /// A coordinate that is NaN or infinite.
    #[error(
        "{mesh}: vertex {vertex} has non-finite coordinates {value:?}; the prediction diverged \
         or the file is corrupt"
    )]
    NonFinite {
        /// Name of the mesh.
        mesh: String,
        /// The vertex index.
        vertex: usize,
        /// Its coordinates.
        value: [f64; 3],
    },
    /// A pose whose vertex count, face count or face list differs from its template's.
    #[error(
        "{posed} cannot be compared face by face with its template {template}: {detail}; count \
         flipped faces or new self-intersections on a pose of the template it was transferred \
         onto (same vertex order and face list, for example built with TriMesh::with_positions on \
         the template)"
    )]
    Connectivity {
        /// Name of the pose.
        posed: String,
        /// Name of the template.
        template: String,
        /// What differs.
        detail: String,
    },
    /// No unique best rigid alignment of a pose onto its template.
    #[error(
        "{posed} has no unique best rotation onto its template {template} (the cross-covariance \
         of their centred vertices has rank below 2, so the pose's vertices do not follow the \
         template's); check that the pose keeps the template's vertex order"
    )]
    NoAlignment {
        /// Name of the pose.
        posed: String,
        /// Name of the template.
        template: String,
    },
    /// A set of feature vectors that cannot be compared.
    #[error("feature set {set}: {detail}")]
    Features {
        /// Name of the set.
        set: String,
        /// What is wrong and what is needed.
        detail: String,
    },
    /// A symmetric eigen decomposition did not converge (FID's matrix square root).
    #[error(
        "the eigen decomposition of a feature covariance did not converge ({0}); check the \
         features for extreme values"
    )]
    Eigen(String),
}

/// Result of npr-eval.
pub type Result<T> = std::result::Result<T, EvalError>;

/// [`EvalError::Connectivity`] unless `posed` has `template`'s vertex count and face list.
pub(crate) fn check_same_connectivity(posed: &TriMesh, template: &TriMesh) -> Result<()> {
    template
        .check_same_connectivity(posed)
        .map_err(|e| EvalError::Connectivity {
            posed: posed.name().into(),
            template: template.name().into(),
            detail: match e {
                GeomError::ConnectivityMismatch { detail, .. } => detail,
                other => other.to_string(),
            },
        })
}
