//! What a training run is asked to do: [`TrainOptions`] (everything that changes the result and
//! must match on resume) and [`RunOptions`] (how often to evaluate and checkpoint).

use npr_nets::{AdamConfig, NetsConfig};
use serde::{Deserialize, Serialize};

use crate::{PipelineError, Result, Variant};

/// How to train (everything that changes the result; resuming requires the same values).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    /// Network sizes and the variant. [`crate::Trainer::new`] replaces
    /// the length scales with those measured on the source template.
    pub config: NetsConfig,
    /// Optimizer steps.
    pub steps: u64,
    /// Poses per step (the authors use 1).
    pub batch: usize,
    /// Learning rate at step 0.
    pub lr: f64,
    /// Learning rate at the last step; in between it follows a half cosine.
    pub lr_final: f64,
    /// Adam's β and ε.
    pub adam: AdamConfig,
    /// Seed of the initialization and of the pose order.
    pub seed: u64,
    /// Standard deviation of a seeded Gaussian offset added to every keypoint's anchor at every
    /// training step, in applier length scales (0: none). h then learns keypoint lookups that
    /// tolerate a target whose parts sit a little elsewhere than the source's.
    #[serde(default)]
    pub anchor_jitter: f64,
    /// Weight of a per-face Jacobian term added to the vertex loss of the Jacobian variant (0:
    /// none, the paper's and the authors' loss): the mean over faces and entries of
    /// `‖J_pred P_f − J_true‖²`, where `P_f = I − n_f n_fᵀ` keeps the part of h's Jacobian the
    /// Poisson solve reads and `J_true` is the pose's own Jacobian relative to the template
    /// (Neural Jacobian Fields' vertex-plus-Jacobian loss). The vertex loss after the solve
    /// smooths away local errors such as a face mirrored within a limb; this term sees each face.
    #[serde(default)]
    pub jacobian_loss: f64,
    /// Decay of an exponential moving average of the parameters ([`npr_nets::ParameterAverage`];
    /// 0: none). When on, every evaluation and the saved model use the averaged parameters,
    /// while the optimizer keeps stepping the live ones.
    #[serde(default)]
    pub average_decay: f64,
}

impl TrainOptions {
    /// The project's CPU default configuration of `variant` ([`NetsConfig::small_rest`]), 6000
    /// steps at 1e-3 decaying to 1e-4, batch 1, the parameter average of
    /// [`TrainOptions::AVERAGE_DECAY`], and for the Jacobian variant the per-face Jacobian term
    /// at weight [`TrainOptions::JACOBIAN_LOSS`]. On the embedded body 6000 steps
    /// instead of 2000 cut held-out PMD by 34 % and out-of-distribution PMD by 20 % (two seeds;
    /// docs/results.md, "Training budget"), in under ten minutes on an idle 2-core CPU; the
    /// Jacobian term then cut both by more than half again ("The per-face Jacobian term").
    pub fn small(variant: Variant) -> Self {
        Self {
            config: NetsConfig::small_rest().with_variant(variant),
            steps: 6000,
            batch: 1,
            lr: 1e-3,
            lr_final: 1e-4,
            adam: AdamConfig::default(),
            seed: 0,
            anchor_jitter: 0.0,
            jacobian_loss: match variant {
                Variant::Jacobian => Self::JACOBIAN_LOSS,
                Variant::Vertex => 0.0,
            },
            average_decay: Self::AVERAGE_DECAY,
        }
    }

    /// The default weight of the per-face Jacobian term. On the embedded body's 384 poses at
    /// 6000 steps 1 and 0.1 give about the same held-out and out-of-distribution PMD (1 a little
    /// lower on the seeds' mean); on horse → elephant 1 cuts the held-out PMD from 0.85× to 0.56×
    /// no transfer (0.3, 3 and 10: 0.67×, 0.59×, 0.55×), on cat → lion's held-out poses by 7 %
    /// (docs/results.md, "The term's weight across species").
    pub const JACOBIAN_LOSS: f64 = 1.0;

    /// The default decay of the parameter average. With the warm-up of
    /// [`npr_nets::ParameterAverage`] the decay is `(1 + t) / (10 + t)` until about step 8990,
    /// so in any run shorter than that (the default's 6000 steps, the animals' 400) the average
    /// spans about the last ninth of the run. On the embedded body it lowers the held-out PMD by
    /// 16 % and the out-of-distribution PMD by 10 % (three seeds, every seed lower on both); on
    /// the animals' 400 steps it changes the held-out PMD by −0.4 % to +4 % (docs/results.md,
    /// "Averaged weights").
    pub const AVERAGE_DECAY: f64 = 0.999;

    /// The learning rate of `step` (0-based).
    pub fn lr_at(&self, step: u64) -> f64 {
        let t = step as f64 / self.steps.max(1) as f64;
        self.lr_final + 0.5 * (self.lr - self.lr_final) * (1.0 + (std::f64::consts::PI * t).cos())
    }

    /// Checks the values against their domains before anything is prepared.
    pub(super) fn check(&self) -> Result<()> {
        let bad = |name, message: String| Err(PipelineError::InvalidArgument { name, message });
        if self.batch == 0 {
            return bad("batch", "must be at least 1".into());
        }
        if !(self.anchor_jitter >= 0.0 && self.anchor_jitter.is_finite()) {
            return bad(
                "anchor_jitter",
                format!(
                    "{}: use 0 (none) or a positive number of length scales such as 0.5",
                    self.anchor_jitter
                ),
            );
        }
        if !(self.jacobian_loss >= 0.0 && self.jacobian_loss.is_finite()) {
            return bad(
                "jacobian_loss",
                format!(
                    "{}: use 0 (the vertex loss alone) or a positive weight such as 0.01",
                    self.jacobian_loss
                ),
            );
        }
        if self.jacobian_loss > 0.0 && self.config.variant != Variant::Jacobian {
            return bad(
                "jacobian_loss",
                format!(
                    "{}: the {} variant predicts no Jacobians; use 0, or train the jacobian \
                     variant",
                    self.jacobian_loss, self.config.variant
                ),
            );
        }
        if !(0.0..1.0).contains(&self.average_decay) {
            return bad(
                "average_decay",
                format!(
                    "{}: use 0 (no average) or a decay below 1 such as 0.999 (at most about \
                     the last 1000 steps; the last ninth of a shorter run)",
                    self.average_decay
                ),
            );
        }
        if !(self.lr > 0.0 && self.lr.is_finite() && self.lr_final >= 0.0) {
            return bad(
                "learning rate",
                format!(
                    "{} → {}: use a positive value such as 1e-3",
                    self.lr, self.lr_final
                ),
            );
        }
        Ok(self.config.validate()?)
    }
}

/// How often to evaluate and checkpoint (neither changes the trained weights).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunOptions {
    /// Evaluate every this many steps (and at the end); 0: only at the end.
    pub eval_every: u64,
    /// Checkpoint every this many steps (and at the end); 0: only at the end.
    pub checkpoint_every: u64,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            eval_every: 100,
            checkpoint_every: 100,
        }
    }
}
