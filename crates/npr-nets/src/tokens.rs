//! Input tokens of the pose extractor, built from a posed mesh outside autograd.

use npr_geom::ops::{FaceGradients, FaceJacobians, face_centroids};
use npr_geom::{DVec3, TriMesh};

use crate::{NetsError, Result, TokenKind};

/// `#N` tokens: positions `P  #N by 3` (for sampling, neighbours and positional terms) and input
/// features `X  #N by C` (`C` = [`TokenKind::channels`]), row-major f32.
#[derive(Clone, Debug, PartialEq)]
pub struct Tokens {
    kind: TokenKind,
    positions: Vec<DVec3>,
    features: Vec<f32>,
}

impl Tokens {
    /// Face tokens of `pose`: its face centroids, and its Jacobians relative to the template
    /// whose gradients are `template` (npr-geom's row-major layout).
    pub fn faces(template: &FaceGradients, pose: &TriMesh) -> Result<Self> {
        Ok(Self {
            kind: TokenKind::Faces,
            positions: face_centroids(pose),
            features: FaceJacobians::of_pose(template, pose)?.to_f32_flat(),
        })
    }

    /// Vertex tokens of `pose`: its vertex positions, which are also the features.
    pub fn vertices(pose: &TriMesh) -> Self {
        let positions = pose.positions().to_vec();
        let features = positions
            .iter()
            .flat_map(|p| p.to_array().map(|c| c as f32))
            .collect();
        Self {
            kind: TokenKind::Vertices,
            positions,
            features,
        }
    }

    /// Tokens from raw arrays; `features` must hold `kind.channels()` values per position.
    pub fn from_parts(kind: TokenKind, positions: Vec<DVec3>, features: Vec<f32>) -> Result<Self> {
        if features.len() != positions.len() * kind.channels() {
            return Err(NetsError::Tokens(format!(
                "{} positions need {} feature values for {kind:?} tokens, got {}",
                positions.len(),
                positions.len() * kind.channels(),
                features.len()
            )));
        }
        Ok(Self {
            kind,
            positions,
            features,
        })
    }

    /// The token kind.
    pub fn kind(&self) -> TokenKind {
        self.kind
    }

    /// Number of tokens `#N`.
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    /// Whether there are no tokens.
    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// `P  #N by 3`.
    pub fn positions(&self) -> &[DVec3] {
        &self.positions
    }

    /// `X  #N by C`, row-major.
    pub fn features(&self) -> &[f32] {
        &self.features
    }
}
