//! The sizes of α and the options of a fit.

use npr_nets::layers::NormKind;
use npr_nets::{AdamConfig, NetsConfig, SamplingFrame};
use serde::{Deserialize, Serialize};

use crate::{RefineError, Result};

/// The sizes of the refinement network α ([`crate::Refiner`]).
///
/// The paper says only "a shallow transformer". Chosen here: tokens of `3 + D` channels (a
/// keypoint and its feature) embedded to `width = D`, `depth = 2` full self-attention blocks with
/// 4 heads and an MLP of `2 · width`, LayerNorm; see [`RefinerConfig::for_nets`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RefinerConfig {
    /// Feature width `D` of the latents it refines (the networks' `latent_dim`).
    pub latent_dim: usize,
    /// Channels of the tokens inside α.
    pub width: usize,
    /// Self-attention blocks.
    pub depth: usize,
    /// Attention heads; must divide `width`.
    pub heads: usize,
    /// Hidden width of each block's MLP.
    pub mlp_hidden: usize,
    /// Normalization after each residual.
    pub norm: NormKind,
}

impl RefinerConfig {
    /// The default α for latents of `nets`: width `D`, 2 blocks, 4 heads (fewer when 4 does
    /// not divide `D`), MLP `2D`, LayerNorm.
    pub fn for_nets(nets: &NetsConfig) -> Self {
        let d = nets.extractor.latent_dim;
        let heads = [4, 2, 1]
            .into_iter()
            .find(|h| d.is_multiple_of(*h))
            .unwrap_or(1);
        Self {
            latent_dim: d,
            width: d,
            depth: 2,
            heads,
            mlp_hidden: 2 * d,
            norm: NormKind::Layer,
        }
    }

    /// Checks the sizes, naming the first one out of range.
    pub fn validate(&self) -> Result<()> {
        let positive = [
            ("refiner.latent_dim", self.latent_dim),
            ("refiner.width", self.width),
            ("refiner.depth", self.depth),
            ("refiner.heads", self.heads),
            ("refiner.mlp_hidden", self.mlp_hidden),
        ];
        for (field, value) in positive {
            if value == 0 {
                return Err(RefineError::option(field, "must be at least 1"));
            }
        }
        if !self.width.is_multiple_of(self.heads) {
            return Err(RefineError::option(
                "refiner.heads",
                format!(
                    "{} heads do not divide width {}; choose a divisor",
                    self.heads, self.width
                ),
            ));
        }
        Ok(())
    }
}

/// The weights of the three terms of Eq. 6. The default is λ_lap = λ_edge = 1 as in the paper
/// (Appendix A.1) and λ_reg = 5e-4, not the paper's 5e-2 ([`LossWeights::paper`]): our
/// geometric terms are means over vertices and edges where Eq. 12 sums, which makes the
/// paper's λ_reg about 5e-2 / #E here, and 5e-4 measured better on both sets it was tried on
/// (see [`FitOptions`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossWeights {
    /// λ_lap, of the Laplacian term.
    pub lap: f64,
    /// λ_edge, of the edge-length term.
    pub edge: f64,
    /// λ_reg, of the latent regularizer.
    pub reg: f64,
    /// λ_thick, of the thickness term ([`crate::ThicknessTerm`]), not in the paper; 0 (here and
    /// in [`LossWeights::paper`]) leaves Eq. 6 as printed, [`FitOptions::for_nets`] turns it on
    /// for networks sampling at rest. Absent from stored options written before it: 0.
    #[serde(default)]
    pub thick: f64,
}

impl Default for LossWeights {
    fn default() -> Self {
        Self {
            reg: 5e-4,
            ..Self::paper()
        }
    }
}

impl LossWeights {
    /// The paper's printed weights: 1, 1 and 5e-2 (Appendix A.1).
    pub fn paper() -> Self {
        Self {
            lap: 1.0,
            edge: 1.0,
            reg: 5e-2,
            thick: 0.0,
        }
    }

    /// Checks that every weight is finite and not negative.
    pub fn validate(&self) -> Result<()> {
        for (field, w) in [
            ("loss.lap", self.lap),
            ("loss.edge", self.edge),
            ("loss.reg", self.reg),
            ("loss.thick", self.thick),
        ] {
            if !(w.is_finite() && w >= 0.0) {
                return Err(RefineError::option(
                    field,
                    format!("{w}: a loss weight must be finite and ≥ 0"),
                ));
            }
        }
        Ok(())
    }
}

/// Everything that changes the result of a fit (resuming requires the same values).
///
/// The paper gives none of steps, learning rate or batch; [`FitOptions::for_nets`] chooses
/// 200 steps of Adam at a constant 1e-3 on 2 latents per step (no weight decay, β = 0.9,
/// 0.999) with [`LossWeights::default`] (λ_reg = 5e-4). Measured (docs/results.md,
/// "Refinement α"): with the paper's λ_reg = 5e-2 at 1e-4, α changes the body's PMD by under
/// 0.1 % and the elephant's by −0.8 %; with λ_reg = 5e-4 at 1e-3 the body benchmark's 20
/// identities improve by 1.6 % (all 20 better) and horse → elephant by 36 % (3.83 → 2.44 ×10⁻³,
/// inverted faces 5× fewer). λ_reg = 0 unposes the mesh: Eq. 6's geometric terms are minimized
/// by the unposed template, and λ_reg is what keeps the pose. At 1e-3 with λ_reg = 5e-2 the
/// first steps overshoot (regularizer 1.4 after 4 steps, the total 13× its start) before Adam
/// pulls α back; with λ_reg = 5e-4 the regularizer rises to about 2 in the first steps and
/// settles near 0.15 (the elephant's loss log).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitOptions {
    /// The sizes of α.
    pub refiner: RefinerConfig,
    /// The loss weights.
    pub loss: LossWeights,
    /// Optimizer steps.
    pub steps: u64,
    /// Latents per step (drawn without replacement; all of them when there are fewer).
    pub batch: usize,
    /// Learning rate (constant).
    pub lr: f64,
    /// Adam's β and ε.
    pub adam: AdamConfig,
    /// Seed of α's initialization (which only the zero last layer does not use) and of the
    /// latents drawn at each step.
    pub seed: u64,
}

/// The fit as the reports state it: steps, batch, learning rate, loss weights.
impl std::fmt::Display for FitOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} steps of batch {} at lr {:e}, λ_lap {} λ_edge {} λ_reg {}",
            self.steps, self.batch, self.lr, self.loss.lap, self.loss.edge, self.loss.reg
        )?;
        if self.loss.thick > 0.0 {
            write!(f, " λ_thick {}", self.loss.thick)?;
        }
        Ok(())
    }
}

impl FitOptions {
    /// The default fit for latents of `nets`. For networks that sample their keypoints at rest
    /// the thickness term is on (λ_thick = 1): there α keeps the keypoints' rest anchors, so it
    /// can reshape parts but not move the whole body, and the term turned the elephant's
    /// inside-out ears right while lowering its PMD by 14 % (docs/results.md, "A thickness term
    /// for α"). For networks that sample posed keypoints it is off: there α moves the lookup
    /// itself, and the term at 0.1 or 1 collapsed the elephant (PMD 5–8× no transfer).
    pub fn for_nets(nets: &NetsConfig) -> Self {
        let thick = match nets.extractor.sampling {
            SamplingFrame::Rest => 1.0,
            SamplingFrame::Posed => 0.0,
        };
        Self {
            refiner: RefinerConfig::for_nets(nets),
            loss: LossWeights {
                thick,
                ..LossWeights::default()
            },
            steps: 200,
            batch: 2,
            lr: 1e-3,
            adam: AdamConfig::default(),
            seed: 0,
        }
    }

    /// Checks every option, naming the first one out of range.
    pub fn validate(&self) -> Result<()> {
        self.refiner.validate()?;
        self.loss.validate()?;
        if self.batch == 0 {
            return Err(RefineError::option("batch", "must be at least 1"));
        }
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(RefineError::option(
                "lr",
                format!("{}: use a positive learning rate such as 1e-3", self.lr),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fit_states_its_steps_batch_rate_and_weights() {
        let options = FitOptions::for_nets(&NetsConfig::small());
        assert_eq!(
            options.to_string(),
            "200 steps of batch 2 at lr 1e-3, λ_lap 1 λ_edge 1 λ_reg 0.0005"
        );
        let mut rest = NetsConfig::small();
        rest.extractor.sampling = SamplingFrame::Rest;
        assert_eq!(
            FitOptions::for_nets(&rest).to_string(),
            "200 steps of batch 2 at lr 1e-3, λ_lap 1 λ_edge 1 λ_reg 0.0005 λ_thick 1"
        );
    }

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        for nets in [NetsConfig::default(), NetsConfig::small()] {
            let options = FitOptions::for_nets(&nets);
            options.validate().unwrap();
            assert_eq!(options.refiner.latent_dim, nets.extractor.latent_dim);
        }
        let mut c = RefinerConfig::for_nets(&NetsConfig::small());
        c.heads = 3;
        let err = c.validate().unwrap_err().to_string();
        assert!(
            err.contains("refiner.heads") && err.contains("3 heads"),
            "{err}"
        );
        let mut o = FitOptions::for_nets(&NetsConfig::small());
        o.loss.reg = -1.0;
        assert!(o.validate().unwrap_err().to_string().contains("loss.reg"));
        o.loss.reg = 0.0;
        o.lr = 0.0;
        assert!(o.validate().unwrap_err().to_string().contains("lr"));
    }

    #[test]
    fn round_trips_through_json() {
        let o = FitOptions::for_nets(&NetsConfig::small());
        let text = serde_json::to_string(&o).unwrap();
        assert_eq!(serde_json::from_str::<FitOptions>(&text).unwrap(), o);
    }
}
