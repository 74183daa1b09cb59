//! The training set of a diffusion model: the pose latents of one identity, stacked.

use candle_core::{Device, Tensor};
use npr_nets::PoseLatent;
use sha2::{Digest, Sha256};

use crate::{DiffusionError, Result};

/// Below this many training latents a diffusion model learns little more than the latents
/// themselves, and samples fall into the holes between them: trained on the cat's 7, two of six
/// samples decoded to collapsed shapes, while the horse's 34 and 44 and the body's 128 gave
/// poses like the real ones (docs/results.md, "Jacobian + α and generated poses in the table").
/// The drivers warn below it; nothing refuses.
pub const FEW_LATENTS: usize = 32;

/// `N` pose latents of one identity stacked for training: keypoints `N by K by 3`, features
/// `N by K by D` (f32, detached), and the anchors `K by 3` they all share when the extractor
/// samples at rest (see [`crate::KeypointDiffusion`]).
#[derive(Clone, Debug)]
pub struct LatentSet {
    keypoints: Tensor,
    features: Tensor,
    anchors: Option<Tensor>,
    fingerprint: String,
}

impl LatentSet {
    /// Stacks `latents`. Fails with [`DiffusionError::NoLatents`] for none,
    /// [`DiffusionError::LatentShape`] when their sizes differ, and
    /// [`DiffusionError::AnchorMismatch`] unless either none has separate anchors or all have
    /// the same ones, bit for bit.
    pub fn new(latents: &[PoseLatent]) -> Result<Self> {
        let first = latents.first().ok_or(DiffusionError::NoLatents)?;
        let (k, d) = first.features().dims2()?;
        let anchors = first.separate_anchors().map(host).transpose()?;
        let mut keypoints = Vec::with_capacity(latents.len() * k * 3);
        let mut features = Vec::with_capacity(latents.len() * k * d);
        let mut hasher = Sha256::new();
        for (index, latent) in latents.iter().enumerate() {
            let (lk, ld) = latent.features().dims2()?;
            if (lk, ld) != (k, d) {
                return Err(DiffusionError::LatentShape {
                    index,
                    keypoints: k,
                    dim: d,
                    got_keypoints: lk,
                    got_dim: ld,
                });
            }
            check_anchors(index, anchors.as_deref(), latent)?;
            let z = host(latent.keypoints())?;
            let h = host(latent.features())?;
            for x in z.iter().chain(&h) {
                hasher.update(x.to_le_bytes());
            }
            keypoints.extend(z);
            features.extend(h);
        }
        for x in anchors.iter().flatten() {
            hasher.update(x.to_le_bytes());
        }
        let device = first.keypoints().device();
        let n = latents.len();
        Ok(Self {
            keypoints: Tensor::from_vec(keypoints, (n, k, 3), device)?,
            features: Tensor::from_vec(features, (n, k, d), device)?,
            anchors: anchors
                .map(|a| Tensor::from_vec(a, (k, 3), device))
                .transpose()?,
            fingerprint: hasher
                .finalize()
                .iter()
                .map(|b| format!("{b:02x}"))
                .collect(),
        })
    }

    /// Number of latents `N`.
    pub fn len(&self) -> usize {
        self.keypoints.dims()[0]
    }

    /// Whether there are none (never: construction rejects it).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Keypoints per latent `K`.
    pub fn keypoint_count(&self) -> usize {
        self.keypoints.dims()[1]
    }

    /// Feature channels `D`.
    pub fn dim(&self) -> usize {
        self.features.dims()[2]
    }

    /// `N by K by 3`.
    pub fn keypoints(&self) -> &Tensor {
        &self.keypoints
    }

    /// `N by K by D`.
    pub fn features(&self) -> &Tensor {
        &self.features
    }

    /// `K by 3`: the shared anchors, when separate from the keypoints.
    pub fn anchors(&self) -> Option<&Tensor> {
        self.anchors.as_ref()
    }

    /// The device the latents are on.
    pub fn device(&self) -> &Device {
        self.keypoints.device()
    }

    /// SHA-256 of every keypoint, feature and anchor (f32 little-endian, in order).
    pub fn fingerprint(&self) -> &str {
        &self.fingerprint
    }
}

fn host(t: &Tensor) -> Result<Vec<f32>> {
    Ok(t.flatten_all()?.to_vec1::<f32>()?)
}

fn check_anchors(index: usize, first: Option<&[f32]>, latent: &PoseLatent) -> Result<()> {
    let mismatch = |what: String| Err(DiffusionError::AnchorMismatch { index, what });
    match (first, latent.separate_anchors()) {
        (None, None) => Ok(()),
        (Some(_), None) => mismatch("it has none, latent 0 has separate anchors".into()),
        (None, Some(_)) => mismatch("it has separate anchors, latent 0 has none".into()),
        (Some(a), Some(b)) => {
            let b = host(b)?;
            let gap = a
                .iter()
                .zip(&b)
                .map(|(x, y)| (x - y).abs())
                .fold(0f32, f32::max);
            if a.len() == b.len() && a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()) {
                Ok(())
            } else {
                mismatch(format!("largest coordinate gap {gap:e}"))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn latent(shift: f32, anchors: Option<f32>) -> PoseLatent {
        let dev = Device::Cpu;
        let z = Tensor::from_vec(vec![shift; 12], (4, 3), &dev).unwrap();
        let h = Tensor::from_vec(vec![1.0f32; 8], (4, 2), &dev).unwrap();
        let g = Tensor::zeros(2, candle_core::DType::F32, &dev).unwrap();
        let l = PoseLatent::new(z, h, g, 2).unwrap();
        match anchors {
            Some(a) => l
                .with_anchors(Tensor::from_vec(vec![a; 12], (4, 3), &dev).unwrap())
                .unwrap(),
            None => l,
        }
    }

    #[test]
    fn stacks_latents_with_shared_anchors() {
        let set = LatentSet::new(&[latent(0.0, Some(0.5)), latent(1.0, Some(0.5))]).unwrap();
        assert_eq!((set.len(), set.keypoint_count(), set.dim()), (2, 4, 2));
        assert_eq!(set.anchors().unwrap().dims(), [4, 3]);
        let plain = LatentSet::new(&[latent(0.0, None), latent(1.0, None)]).unwrap();
        assert!(plain.anchors().is_none());
        assert_ne!(plain.fingerprint(), set.fingerprint());
    }

    #[test]
    fn refuses_latents_that_do_not_belong_together() {
        assert!(matches!(
            LatentSet::new(&[]),
            Err(DiffusionError::NoLatents)
        ));
        for pair in [
            [latent(0.0, Some(0.5)), latent(0.0, Some(0.25))],
            [latent(0.0, Some(0.5)), latent(0.0, None)],
            [latent(0.0, None), latent(0.0, Some(0.5))],
        ] {
            match LatentSet::new(&pair) {
                Err(DiffusionError::AnchorMismatch { index: 1, .. }) => {}
                r => panic!("expected AnchorMismatch, got {r:?}"),
            }
        }
        let dev = Device::Cpu;
        let other = PoseLatent::new(
            Tensor::zeros((5, 3), candle_core::DType::F32, &dev).unwrap(),
            Tensor::zeros((5, 2), candle_core::DType::F32, &dev).unwrap(),
            Tensor::zeros(2, candle_core::DType::F32, &dev).unwrap(),
            2,
        )
        .unwrap();
        assert!(matches!(
            LatentSet::new(&[latent(0.0, None), other]),
            Err(DiffusionError::LatentShape {
                index: 1,
                got_keypoints: 5,
                ..
            })
        ));
    }
}
