//! Per-channel standardization of the latents, stored with the model.

use std::collections::HashMap;

use candle_core::{Device, Tensor};

use crate::{DiffusionError, LatentSet, Result};

/// The smallest standard deviation a channel is divided by (a constant channel stays constant
/// instead of dividing by zero).
pub const MIN_STD: f64 = 1e-6;

/// The mean and standard deviation of every keypoint coordinate (3) and feature channel (`D`)
/// over all keypoints of all training latents. The diffusion runs on `(x − mean) / std`, so the
/// data has unit scale against the unit-variance noise of the schedule (keypoints of a unit-cube
/// mesh have a standard deviation of about 0.2, features of any size). Anchors are standardized
/// with the keypoints' statistics (they are rest positions of the same points).
#[derive(Clone, Debug)]
pub struct LatentStats {
    keypoint_mean: Tensor,
    keypoint_std: Tensor,
    feature_mean: Tensor,
    feature_std: Tensor,
}

const NAMES: [&str; 4] = [
    "keypoint_mean",
    "keypoint_std",
    "feature_mean",
    "feature_std",
];

impl LatentStats {
    /// The statistics of `set` (accumulated in f64).
    pub fn of(set: &LatentSet) -> Result<Self> {
        let moments = |t: &Tensor| -> Result<(Tensor, Tensor)> {
            let c = t.dims()[2];
            let rows = t.flatten_to(1)?.to_dtype(candle_core::DType::F64)?;
            let mean = rows.mean(0)?;
            let var = rows.broadcast_sub(&mean)?.sqr()?.mean(0)?;
            let std = var.sqrt()?.clamp(MIN_STD, f64::INFINITY)?;
            let f32 = |t: Tensor| t.to_dtype(candle_core::DType::F32)?.reshape(c);
            Ok((f32(mean)?, f32(std)?))
        };
        let (keypoint_mean, keypoint_std) = moments(set.keypoints())?;
        let (feature_mean, feature_std) = moments(set.features())?;
        Ok(Self {
            keypoint_mean,
            keypoint_std,
            feature_mean,
            feature_std,
        })
    }

    /// The device the statistics are on.
    pub fn device(&self) -> &Device {
        self.keypoint_mean.device()
    }

    /// Feature channels `D`.
    pub fn dim(&self) -> usize {
        self.feature_mean.dims()[0]
    }

    /// `x  … by 3` → `(x − mean) / std`.
    pub fn standardize_keypoints(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.broadcast_sub(&self.keypoint_mean)?
            .broadcast_div(&self.keypoint_std)?)
    }

    /// `x  … by D` → `(x − mean) / std`.
    pub fn standardize_features(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.broadcast_sub(&self.feature_mean)?
            .broadcast_div(&self.feature_std)?)
    }

    /// The inverse of [`LatentStats::standardize_keypoints`].
    pub fn restore_keypoints(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.broadcast_mul(&self.keypoint_std)?
            .broadcast_add(&self.keypoint_mean)?)
    }

    /// The inverse of [`LatentStats::standardize_features`].
    pub fn restore_features(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.broadcast_mul(&self.feature_std)?
            .broadcast_add(&self.feature_mean)?)
    }

    /// The four vectors by name, for a safetensors file.
    pub fn tensors(&self) -> HashMap<String, Tensor> {
        let all = [
            &self.keypoint_mean,
            &self.keypoint_std,
            &self.feature_mean,
            &self.feature_std,
        ];
        NAMES
            .iter()
            .map(|n| n.to_string())
            .zip(all.into_iter().cloned())
            .collect()
    }

    /// Statistics from [`LatentStats::tensors`] (taken out of `stored`), checked against `dim`
    /// feature channels.
    pub fn from_tensors(
        stored: &mut HashMap<String, Tensor>,
        dim: usize,
        device: &Device,
    ) -> Result<Self> {
        let mut take = |name: &'static str, len: usize| -> Result<Tensor> {
            let t = stored.remove(name).ok_or(DiffusionError::Shape {
                what: name,
                expected: vec![len],
                got: vec![],
            })?;
            if t.dims() != [len] {
                return Err(DiffusionError::Shape {
                    what: name,
                    expected: vec![len],
                    got: t.dims().to_vec(),
                });
            }
            Ok(t.to_device(device)?)
        };
        Ok(Self {
            keypoint_mean: take(NAMES[0], 3)?,
            keypoint_std: take(NAMES[1], 3)?,
            feature_mean: take(NAMES[2], dim)?,
            feature_std: take(NAMES[3], dim)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use npr_nets::PoseLatent;

    #[test]
    fn standardizes_to_zero_mean_unit_variance_and_back() {
        let dev = Device::Cpu;
        let latents: Vec<PoseLatent> = (0..5)
            .map(|i| {
                let z: Vec<f32> = (0..6).map(|j| (i * 7 + j) as f32 * 0.1 - 0.3).collect();
                let h: Vec<f32> = (0..4).map(|j| 5.0 + (i * 3 + j) as f32).collect();
                PoseLatent::new(
                    Tensor::from_vec(z, (2, 3), &dev).unwrap(),
                    Tensor::from_vec(h, (2, 2), &dev).unwrap(),
                    Tensor::zeros(2, candle_core::DType::F32, &dev).unwrap(),
                    2,
                )
                .unwrap()
            })
            .collect();
        let set = LatentSet::new(&latents).unwrap();
        let stats = LatentStats::of(&set).unwrap();
        let s = stats
            .standardize_features(set.features())
            .unwrap()
            .flatten_to(1)
            .unwrap();
        let mean: Vec<f32> = s.mean(0).unwrap().to_vec1().unwrap();
        let var: Vec<f32> = s.sqr().unwrap().mean(0).unwrap().to_vec1().unwrap();
        assert!(mean.iter().all(|m| m.abs() < 1e-5), "{mean:?}");
        assert!(var.iter().all(|v| (v - 1.0).abs() < 1e-4), "{var:?}");
        let back = stats
            .restore_keypoints(&stats.standardize_keypoints(set.keypoints()).unwrap())
            .unwrap();
        let gap = (back - set.keypoints())
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap();
        assert!(gap.to_scalar::<f32>().unwrap() < 1e-6);
        let mut stored = stats.tensors();
        assert!(LatentStats::from_tensors(&mut stored.clone(), 3, &dev).is_err());
        assert_eq!(
            LatentStats::from_tensors(&mut stored, 2, &dev)
                .unwrap()
                .dim(),
            2
        );
    }
}
