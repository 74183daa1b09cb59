//! The keypoint-based hybrid pose representation (Sec. 3.2).

use candle_core::Tensor;
use npr_geom::DVec3;

use crate::{NetsError, PoseExtractor, Result};

/// A pose latent: `K` keypoints with features and the global code.
///
/// - `keypoints  #K by 3`: FPS-chosen posed token positions (f32)
/// - `features  #K by D`: their learned features
/// - `global  D`: `z = MLP(max-pool of features)`, a function of the features only, so a latent
///   generated elsewhere (keypoints and features) is completed with
///   [`PoseLatent::recompute_global`].
///
/// The keypoints are an unordered set: their order is FPS order, which differs between poses.
#[derive(Clone, Debug)]
pub struct PoseLatent {
    keypoints: Tensor,
    features: Tensor,
    global: Tensor,
}

impl PoseLatent {
    /// A latent from its three parts; checks their shapes against `dim` channels.
    pub fn new(keypoints: Tensor, features: Tensor, global: Tensor, dim: usize) -> Result<Self> {
        let ok = matches!(keypoints.dims(), [k, 3] if *k > 0)
            && features.dims() == [keypoints.dim(0)?, dim]
            && global.dims() == [dim];
        if !ok {
            return Err(NetsError::LatentShape {
                keypoints: keypoints.dims().to_vec(),
                features: features.dims().to_vec(),
                global: global.dims().to_vec(),
                dim,
            });
        }
        Ok(Self {
            keypoints,
            features,
            global,
        })
    }

    /// A latent from keypoints and features (for example sampled by a diffusion model), its
    /// global code computed by `extractor`.
    pub fn from_keypoints(
        keypoints: Tensor,
        features: Tensor,
        extractor: &PoseExtractor,
    ) -> Result<Self> {
        let global = extractor.global_code(&features)?;
        Self::new(keypoints, features, global, extractor.config().latent_dim)
    }

    /// The same keypoints and features with the global code recomputed by `extractor`.
    pub fn recompute_global(&self, extractor: &PoseExtractor) -> Result<Self> {
        Self::from_keypoints(self.keypoints.clone(), self.features.clone(), extractor)
    }

    /// `#K by 3`.
    pub fn keypoints(&self) -> &Tensor {
        &self.keypoints
    }

    /// `#K by D`.
    pub fn features(&self) -> &Tensor {
        &self.features
    }

    /// `D`.
    pub fn global(&self) -> &Tensor {
        &self.global
    }

    /// Number of keypoints `K`.
    pub fn len(&self) -> usize {
        self.keypoints.dims()[0]
    }

    /// Whether there are no keypoints (never: construction rejects it).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The keypoints copied to the host, for nearest-neighbour queries.
    pub fn keypoint_positions(&self) -> Result<Vec<DVec3>> {
        Ok(self
            .keypoints
            .to_dtype(candle_core::DType::F64)?
            .to_vec2::<f64>()?
            .into_iter()
            .map(|p| DVec3::new(p[0], p[1], p[2]))
            .collect())
    }
}
