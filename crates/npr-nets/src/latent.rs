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
/// - `anchors  #K by 3`: where the applier looks each keypoint up from a target query: the
///   keypoints themselves (the paper's), or their positions on the source template at rest for
///   an extractor that samples at rest ([`crate::SamplingFrame::Rest`]).
///
/// The keypoints are an unordered set (each with its feature row and anchor): their order is
/// FPS order, which differs between poses.
#[derive(Clone, Debug)]
pub struct PoseLatent {
    keypoints: Tensor,
    features: Tensor,
    global: Tensor,
    /// `None`: the keypoints are their own anchors.
    anchors: Option<Tensor>,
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
            anchors: None,
            keypoints,
            features,
            global,
        })
    }

    /// The same latent with other anchors `#K by 3` (see the type's documentation).
    pub fn with_anchors(mut self, anchors: Tensor) -> Result<Self> {
        if anchors.dims() != self.keypoints.dims() {
            return Err(NetsError::AnchorShape {
                anchors: anchors.dims().to_vec(),
                keypoints: self.keypoints.dims().to_vec(),
            });
        }
        self.anchors = Some(anchors);
        Ok(self)
    }

    /// The same latent with `anchors` if `Some`, else its keypoints as anchors: how a latent
    /// rebuilt from new keypoints and features keeps the anchors of the one it came from
    /// ([`PoseLatent::separate_anchors`]).
    pub fn with_anchors_of(self, anchors: Option<&Tensor>) -> Result<Self> {
        match anchors {
            Some(a) => self.with_anchors(a.clone()),
            None => Ok(self),
        }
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

    /// The same latent cut from the graph that computed it: data for whatever consumes it,
    /// so holding it does not keep the extractor's intermediate tensors alive (a latent
    /// extracted by networks with trainable weights references their whole forward pass).
    pub fn detach(&self) -> Self {
        Self {
            keypoints: self.keypoints.detach(),
            features: self.features.detach(),
            global: self.global.detach(),
            anchors: self.anchors.as_ref().map(Tensor::detach),
        }
    }

    /// The same keypoints, features and anchors with the global code recomputed by
    /// `extractor`.
    pub fn recompute_global(&self, extractor: &PoseExtractor) -> Result<Self> {
        Self::from_keypoints(self.keypoints.clone(), self.features.clone(), extractor)?
            .with_anchors_of(self.separate_anchors())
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

    /// `#K by 3`: the anchors, which are the keypoints unless set apart
    /// ([`PoseLatent::with_anchors`]).
    pub fn anchors(&self) -> &Tensor {
        self.anchors.as_ref().unwrap_or(&self.keypoints)
    }

    /// The anchors when they are not the keypoints (an extractor sampling at rest): what a
    /// latent with moved keypoints must keep, while one whose keypoints are its anchors follows
    /// its keypoints.
    pub fn separate_anchors(&self) -> Option<&Tensor> {
        self.anchors.as_ref()
    }

    /// Number of keypoints `K`.
    pub fn len(&self) -> usize {
        self.keypoints.dims()[0]
    }

    /// Whether there are no keypoints (never: construction rejects it).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The keypoints copied to the host.
    pub fn keypoint_positions(&self) -> Result<Vec<DVec3>> {
        host_points(&self.keypoints)
    }

    /// The anchors copied to the host, for the applier's nearest-neighbour queries.
    pub fn anchor_positions(&self) -> Result<Vec<DVec3>> {
        host_points(self.anchors())
    }
}

/// `#K by 3` f32 on any device → host points.
fn host_points(points: &Tensor) -> Result<Vec<DVec3>> {
    Ok(points
        .to_dtype(candle_core::DType::F64)?
        .to_vec2::<f64>()?
        .into_iter()
        .map(|p| DVec3::new(p[0], p[1], p[2]))
        .collect())
}

#[cfg(test)]
mod tests {
    use candle_core::{Device, Var};

    use super::*;

    /// A detached latent has the same values and anchors, and no gradient flows through it.
    #[test]
    fn detach_keeps_values_and_cuts_the_graph() {
        let dev = Device::Cpu;
        let w = Var::new(&[2.0f32], &dev).unwrap();
        let base = Tensor::new(&[[1.0f32, 2.0, 3.0], [4.0, 5.0, 6.0]], &dev).unwrap();
        let keypoints = base.broadcast_mul(w.as_tensor()).unwrap();
        let features = keypoints.clone();
        let global = Tensor::new(&[0.5f32, 1.0, 1.5], &dev).unwrap();
        let anchors = (&base + 1.0).unwrap();
        let latent = PoseLatent::new(keypoints, features, global, 3)
            .unwrap()
            .with_anchors(anchors)
            .unwrap();
        let detached = latent.detach();
        for (a, b) in [
            (latent.keypoints(), detached.keypoints()),
            (latent.features(), detached.features()),
            (latent.anchors(), detached.anchors()),
        ] {
            assert_eq!(a.to_vec2::<f32>().unwrap(), b.to_vec2::<f32>().unwrap());
        }
        assert!(detached.separate_anchors().is_some());
        assert!(latent.keypoints().track_op());
        assert!(!detached.keypoints().track_op());
        let loss = detached.keypoints().sum_all().unwrap();
        assert!(loss.backward().unwrap().get(w.as_tensor()).is_none());
    }
}
