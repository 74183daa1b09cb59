//! Input tokens of the pose extractor, built from a posed mesh outside autograd.

use npr_geom::ops::{FaceGradients, FaceJacobians, face_centroids};
use npr_geom::{DVec3, TriMesh};

use crate::{NetsError, Result, Variant};

/// `#N` tokens: positions `P  #N by 3` (for sampling, neighbours and positional terms) and input
/// features `X  #N by C` (`C` = [`Variant::token_channels`]), row-major f32; optionally the same
/// tokens' positions on the template at rest `R  #N by 3`, which an extractor sampling at rest
/// ([`crate::SamplingFrame::Rest`]) needs.
#[derive(Clone, Debug, PartialEq)]
pub struct Tokens {
    variant: Variant,
    positions: Vec<DVec3>,
    rest: Option<Vec<DVec3>>,
    features: Vec<f32>,
}

impl Tokens {
    /// Face tokens of `pose`: its face centroids, and its Jacobians relative to the template
    /// whose gradients are `template` (npr-geom's row-major layout).
    pub fn faces(template: &FaceGradients, pose: &TriMesh) -> Result<Self> {
        Ok(Self {
            variant: Variant::Jacobian,
            positions: face_centroids(pose),
            rest: None,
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
            variant: Variant::Vertex,
            positions,
            rest: None,
            features,
        }
    }

    /// Tokens from raw arrays; `features` must hold `variant.token_channels()` values per
    /// position.
    pub fn from_parts(variant: Variant, positions: Vec<DVec3>, features: Vec<f32>) -> Result<Self> {
        if features.len() != positions.len() * variant.token_channels() {
            return Err(NetsError::Tokens(format!(
                "{} positions need {} feature values for {variant} tokens, got {}",
                positions.len(),
                positions.len() * variant.token_channels(),
                features.len()
            )));
        }
        Ok(Self {
            variant,
            positions,
            rest: None,
            features,
        })
    }

    /// The same tokens with their positions on the template at rest, `rest  #N by 3` (face
    /// centroids or vertices of the unposed template, in the same order).
    pub fn with_rest(mut self, rest: Vec<DVec3>) -> Result<Self> {
        if rest.len() != self.positions.len() {
            return Err(NetsError::Tokens(format!(
                "{} tokens need {} rest positions, got {}",
                self.positions.len(),
                self.positions.len(),
                rest.len()
            )));
        }
        self.rest = Some(rest);
        Ok(self)
    }

    /// The variant these tokens are for: face tokens (Jacobian) or vertex tokens (vertex).
    pub fn variant(&self) -> Variant {
        self.variant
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

    /// `R  #N by 3`, when given ([`Tokens::with_rest`]).
    pub fn rest(&self) -> Option<&[DVec3]> {
        self.rest.as_deref()
    }

    /// `X  #N by C`, row-major.
    pub fn features(&self) -> &[f32] {
        &self.features
    }
}
