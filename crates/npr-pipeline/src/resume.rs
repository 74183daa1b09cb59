//! How the long fits of a model folder (α, the diffusion model) resume and checkpoint.

/// Whether a fit resumes from its folder's `checkpoint/` and how often it writes one. Neither
/// changes the result: a fit killed and resumed ends bit for bit where an uninterrupted one does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Resume {
    /// Ignore an existing checkpoint and start from the seeded initialization.
    pub fresh: bool,
    /// Steps between checkpoints (and after the last step); 0 never checkpoints.
    pub checkpoint_every: u64,
}

impl Resume {
    /// α's fits: resume, a checkpoint every 25 steps (a step is a solve per latent).
    pub const REFINEMENT: Self = Self {
        fresh: false,
        checkpoint_every: 25,
    };
    /// The diffusion model: resume, a checkpoint every 100 steps (its steps are cheap).
    pub const DIFFUSION: Self = Self {
        fresh: false,
        checkpoint_every: 100,
    };

    /// `self` with `fresh` set.
    pub fn fresh(self, fresh: bool) -> Self {
        Self { fresh, ..self }
    }

    /// `self` with the checkpoint interval `every`, when given.
    pub fn every(self, every: Option<u64>) -> Self {
        Self {
            checkpoint_every: every.unwrap_or(self.checkpoint_every),
            ..self
        }
    }
}
