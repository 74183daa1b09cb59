//! The timestep embedding of the denoisers.

use candle_core::{Device, Module, Result, Tensor};
use candle_nn::VarBuilder;
use npr_nets::layers::Mlp;

/// Sinusoidal features of the timestep index (Vaswani et al.'s frequencies, as in DDPM) mapped
/// by an MLP: `t  B` → `B by width`.
///
/// Checkpoint names: `mlp` (`dim → width → width`).
#[derive(Clone, Debug)]
pub struct TimestepEmbedding {
    mlp: Mlp,
    dim: usize,
}

impl TimestepEmbedding {
    /// An embedding with `dim` sinusoidal features (even, at least 2) into `width` channels.
    pub fn new(dim: usize, width: usize, vb: VarBuilder) -> Result<Self> {
        if dim < 2 || !dim.is_multiple_of(2) {
            candle_core::bail!(
                "the timestep embedding needs an even number ≥ 2 of features, got {dim}"
            );
        }
        Ok(Self {
            mlp: Mlp::new(dim, width, width, vb.pp("mlp"))?,
            dim,
        })
    }

    /// `[sin(t ω_j), cos(t ω_j)]` with `ω_j = 10000^(−j/(dim/2))`: `B by dim` (f32, no
    /// parameters, computed on the host).
    pub fn features(&self, t: &[usize], device: &Device) -> Result<Tensor> {
        let half = self.dim / 2;
        let mut v = Vec::with_capacity(t.len() * self.dim);
        for &step in t {
            let angles =
                (0..half).map(|j| step as f64 * (-(10_000f64.ln()) * j as f64 / half as f64).exp());
            let angles: Vec<f64> = angles.collect();
            v.extend(angles.iter().map(|a| a.sin() as f32));
            v.extend(angles.iter().map(|a| a.cos() as f32));
        }
        Tensor::from_vec(v, (t.len(), self.dim), device)
    }

    /// `t  B` (0-based timestep indices) → `B by width`.
    pub fn forward(&self, t: &[usize], device: &Device) -> Result<Tensor> {
        self.mlp.forward(&self.features(t, device)?)
    }
}
