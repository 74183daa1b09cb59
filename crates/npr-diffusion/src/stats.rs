//! Standardization of the latents, stored with the model.

use std::collections::HashMap;

use candle_core::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::{DiffusionError, LatentSet, Result};

/// The smallest standard deviation a channel is divided by (a constant channel stays constant
/// instead of dividing by zero).
pub const MIN_STD: f64 = 1e-6;

/// What the diffusion subtracts from every token before dividing by a per-channel scale.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Standardization {
    /// One mean and standard deviation per channel over all keypoints of all training latents:
    /// the data is the whole keypoint cloud (the template's shape and the pose together).
    /// The only choice for latents without anchors, whose tokens have no identity across
    /// poses; the default of models stored before [`Standardization::PerAnchor`] existed.
    #[default]
    PerChannel,
    /// For latents with anchors (an extractor sampling at rest), where token `k` of every pose
    /// belongs to the same rest point: token `k`'s mean over the training latents (the mean
    /// pose) is subtracted, and the residual divided by its standard deviation per channel
    /// pooled over tokens and latents. The data is then the pose alone, at unit scale against
    /// the schedule's noise; per channel, the whole cloud's spread is mostly the template's
    /// shape, so pose changes are a small part of every value and survive only the least noisy
    /// steps. Anchors, the denoisers' conditioning, are standardized with their own moments.
    PerAnchor,
}

impl Standardization {
    /// Every standardization, in the order of the enum.
    pub const ALL: [Self; 2] = [Self::PerChannel, Self::PerAnchor];

    /// The name used on the command line and in `config.json`.
    pub fn name(self) -> &'static str {
        match self {
            Self::PerChannel => "per-channel",
            Self::PerAnchor => "per-anchor",
        }
    }

    /// The standardization that suits latents with anchors (`anchored`: an extractor sampling
    /// at rest) or without: [`Standardization::PerAnchor`] or [`Standardization::PerChannel`].
    pub fn suited(anchored: bool) -> Self {
        if anchored {
            Self::PerAnchor
        } else {
            Self::PerChannel
        }
    }

    /// The standardization named `name` ([`Standardization::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// The statistics the diffusion runs on: `(x − mean) / std` for keypoints (3 channels) and
/// features (`D`), `mean` per channel or per token ([`Standardization`]), `std` per channel.
/// Keypoints of a unit-cube mesh have a standard deviation of about 0.2 and features any
/// scale, so both reach unit scale against the unit-variance noise of the schedule.
///
/// Shapes: keypoint mean `3` or `K by 3`, keypoint std `3`, feature mean `D` or `K by D`,
/// feature std `D`; anchor mean and std `3`.
#[derive(Clone, Debug)]
pub struct LatentStats {
    standardization: Standardization,
    keypoint_mean: Tensor,
    keypoint_std: Tensor,
    feature_mean: Tensor,
    feature_std: Tensor,
    anchor_mean: Tensor,
    anchor_std: Tensor,
}

const NAMES: [&str; 6] = [
    "keypoint_mean",
    "keypoint_std",
    "feature_mean",
    "feature_std",
    "anchor_mean",
    "anchor_std",
];

/// `(mean, std)` of `rows  N by K by C` as f32: the mean per channel (`C`) or per token
/// (`K by C`), the standard deviation of the residual per channel, both accumulated in f64.
fn moments(rows: &Tensor, per_token: bool) -> Result<(Tensor, Tensor)> {
    let (_, k, c) = rows.dims3()?;
    let rows = rows.to_dtype(DType::F64)?;
    let mean = if per_token {
        rows.mean(0)?
    } else {
        rows.flatten_to(1)?.mean(0)?
    };
    let var = rows.broadcast_sub(&mean)?.sqr()?.flatten_to(1)?.mean(0)?;
    let std = var.sqrt()?.clamp(MIN_STD, f64::INFINITY)?;
    let mean = if per_token {
        mean.reshape((k, c))?
    } else {
        mean.reshape(c)?
    };
    Ok((mean.to_dtype(DType::F32)?, std.to_dtype(DType::F32)?))
}

impl LatentStats {
    /// The statistics of `set` (accumulated in f64). [`Standardization::PerAnchor`] needs a set
    /// with anchors ([`DiffusionError::InvalidOption`] otherwise).
    pub fn of(set: &LatentSet, standardization: Standardization) -> Result<Self> {
        let per_token = standardization == Standardization::PerAnchor;
        let anchors = match (standardization, set.anchors()) {
            (Standardization::PerAnchor, None) => {
                return Err(DiffusionError::option(
                    "standardization",
                    "per-anchor needs latents with anchors (an extractor sampling at rest); \
                     these have none: use per-channel",
                ));
            }
            (_, anchors) => anchors,
        };
        let anchor = match (per_token, anchors) {
            (true, Some(a)) => Some(moments(&a.unsqueeze(0)?, false)?),
            _ => None,
        };
        Ok(Self::new(
            standardization,
            moments(set.keypoints(), per_token)?,
            moments(set.features(), per_token)?,
            anchor,
        ))
    }

    /// The statistics from `(mean, std)` pairs; without the anchors' own (per-channel
    /// standardization), anchors take the keypoints' (they are rest positions of the same
    /// points).
    fn new(
        standardization: Standardization,
        (keypoint_mean, keypoint_std): (Tensor, Tensor),
        (feature_mean, feature_std): (Tensor, Tensor),
        anchor: Option<(Tensor, Tensor)>,
    ) -> Self {
        let (anchor_mean, anchor_std) =
            anchor.unwrap_or_else(|| (keypoint_mean.clone(), keypoint_std.clone()));
        Self {
            standardization,
            keypoint_mean,
            keypoint_std,
            feature_mean,
            feature_std,
            anchor_mean,
            anchor_std,
        }
    }

    /// How the statistics standardize.
    pub fn standardization(&self) -> Standardization {
        self.standardization
    }

    /// The device the statistics are on.
    pub fn device(&self) -> &Device {
        self.keypoint_std.device()
    }

    /// Feature channels `D`.
    pub fn dim(&self) -> usize {
        self.feature_std.dims()[0]
    }

    /// Keypoints `x  B by K by 3` (or `K by 3`) → `(x − mean) / std`.
    pub fn standardize_keypoints(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.broadcast_sub(&self.keypoint_mean)?
            .broadcast_div(&self.keypoint_std)?)
    }

    /// Features `x  B by K by D` (or `K by D`) → `(x − mean) / std`.
    pub fn standardize_features(&self, x: &Tensor) -> Result<Tensor> {
        Ok(x.broadcast_sub(&self.feature_mean)?
            .broadcast_div(&self.feature_std)?)
    }

    /// Anchors `a  K by 3` → `(a − mean) / std` with the anchors' statistics (per-channel
    /// standardization: the keypoints').
    pub fn standardize_anchors(&self, a: &Tensor) -> Result<Tensor> {
        Ok(a.broadcast_sub(&self.anchor_mean)?
            .broadcast_div(&self.anchor_std)?)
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

    /// The vectors by name, for a safetensors file (per-channel: the four of the keypoints and
    /// features, as stored before anchors had their own).
    pub fn tensors(&self) -> HashMap<String, Tensor> {
        let all = [
            &self.keypoint_mean,
            &self.keypoint_std,
            &self.feature_mean,
            &self.feature_std,
            &self.anchor_mean,
            &self.anchor_std,
        ];
        let stored = match self.standardization {
            Standardization::PerChannel => 4,
            Standardization::PerAnchor => 6,
        };
        NAMES
            .iter()
            .map(|n| n.to_string())
            .zip(all.into_iter().cloned())
            .take(stored)
            .collect()
    }

    /// Statistics from [`LatentStats::tensors`] (taken out of `stored`), checked against `k`
    /// keypoints of `dim` feature channels standardized as `standardization` says.
    pub fn from_tensors(
        stored: &mut HashMap<String, Tensor>,
        standardization: Standardization,
        k: usize,
        dim: usize,
        device: &Device,
    ) -> Result<Self> {
        let mut take = |name: &'static str, shape: Vec<usize>| -> Result<Tensor> {
            let t = stored.remove(name).ok_or(DiffusionError::Shape {
                what: name,
                expected: shape.clone(),
                got: vec![],
            })?;
            if t.dims() != shape.as_slice() {
                return Err(DiffusionError::Shape {
                    what: name,
                    expected: shape,
                    got: t.dims().to_vec(),
                });
            }
            Ok(t.to_device(device)?)
        };
        let per_token = standardization == Standardization::PerAnchor;
        let mean = |c: usize| if per_token { vec![k, c] } else { vec![c] };
        let keypoint = (take(NAMES[0], mean(3))?, take(NAMES[1], vec![3])?);
        let feature = (take(NAMES[2], mean(dim))?, take(NAMES[3], vec![dim])?);
        let anchor = if per_token {
            Some((take(NAMES[4], vec![3])?, take(NAMES[5], vec![3])?))
        } else {
            None
        };
        Ok(Self::new(standardization, keypoint, feature, anchor))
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
        let stats = LatentStats::of(&set, Standardization::PerChannel).unwrap();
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
        assert_eq!(stored.len(), 4);
        let read = |stored: &mut HashMap<String, Tensor>, s, dim| {
            LatentStats::from_tensors(stored, s, 2, dim, &dev)
        };
        assert!(read(&mut stored.clone(), Standardization::PerChannel, 3).is_err());
        assert!(read(&mut stored.clone(), Standardization::PerAnchor, 2).is_err());
        assert_eq!(
            read(&mut stored, Standardization::PerChannel, 2)
                .unwrap()
                .dim(),
            2
        );
        assert!(LatentStats::of(&set, Standardization::PerAnchor).is_err());
    }

    /// Per anchor: every token's mean over the latents is zero after standardization, the
    /// residual has unit variance per channel pooled over tokens, the anchors are standardized
    /// with their own moments, and the statistics survive a store and read.
    #[test]
    fn standardizes_per_anchor_to_the_mean_pose() {
        let dev = Device::Cpu;
        let anchors =
            Tensor::from_vec(vec![0.0f32, 1.0, 2.0, 4.0, 5.0, 9.0], (2, 3), &dev).unwrap();
        let latents: Vec<PoseLatent> = (0..6)
            .map(|i| {
                let wobble = (i as f32 * 1.7).sin();
                let z: Vec<f32> = (0..6)
                    .map(|j| j as f32 + wobble * (1.0 + j as f32))
                    .collect();
                let h: Vec<f32> = (0..4).map(|j| 10.0 * j as f32 + wobble).collect();
                PoseLatent::new(
                    Tensor::from_vec(z, (2, 3), &dev).unwrap(),
                    Tensor::from_vec(h, (2, 2), &dev).unwrap(),
                    Tensor::zeros(2, candle_core::DType::F32, &dev).unwrap(),
                    2,
                )
                .unwrap()
                .with_anchors(anchors.clone())
                .unwrap()
            })
            .collect();
        let set = LatentSet::new(&latents).unwrap();
        let stats = LatentStats::of(&set, Standardization::PerAnchor).unwrap();
        for s in [
            stats.standardize_keypoints(set.keypoints()).unwrap(),
            stats.standardize_features(set.features()).unwrap(),
        ] {
            let token_means: Vec<Vec<f32>> = s.mean(0).unwrap().to_vec2().unwrap();
            assert!(
                token_means.iter().flatten().all(|m| m.abs() < 1e-5),
                "{token_means:?}"
            );
            let var: Vec<f32> = s
                .flatten_to(1)
                .unwrap()
                .sqr()
                .unwrap()
                .mean(0)
                .unwrap()
                .to_vec1()
                .unwrap();
            assert!(var.iter().all(|v| (v - 1.0).abs() < 1e-4), "{var:?}");
        }
        let a = stats.standardize_anchors(&anchors).unwrap();
        let mean: Vec<f32> = a.mean(0).unwrap().to_vec1().unwrap();
        let var: Vec<f32> = a.sqr().unwrap().mean(0).unwrap().to_vec1().unwrap();
        assert!(mean.iter().all(|m| m.abs() < 1e-5), "{mean:?}");
        assert!(var.iter().all(|v| (v - 1.0).abs() < 1e-4), "{var:?}");
        let mut stored = stats.tensors();
        assert_eq!(stored.len(), 6);
        let read =
            LatentStats::from_tensors(&mut stored, Standardization::PerAnchor, 2, 2, &dev).unwrap();
        let z = set.keypoints();
        let gap = (read
            .restore_keypoints(&stats.standardize_keypoints(z).unwrap())
            .unwrap()
            - z)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        assert!(gap < 1e-5, "{gap}");
        assert_eq!(
            Standardization::from_name("per-anchor"),
            Some(Standardization::PerAnchor)
        );
        assert_eq!(
            Standardization::from_name(Standardization::PerChannel.name()),
            Some(Standardization::PerChannel)
        );
        assert_eq!(Standardization::from_name("per-pose"), None);
    }
}
