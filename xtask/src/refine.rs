//! The refinement α (npr-refine, paper Sec. 3.4) in the evaluation drivers: the options shared
//! by `eval-body` and `eval-animals` (the fitting itself is the protocols',
//! [`npr_pipeline::protocol::fit_or_reuse`]).

use clap::Args;
use npr_pipeline::protocol::RefineSettings;

/// How the drivers fit α (defaults: `FitOptions::for_nets`).
#[derive(Args, Debug, Clone)]
pub struct RefineArgs {
    /// Steps of each target's α fit; 0: no refined rows.
    #[arg(long, default_value_t = 200)]
    pub refine_steps: u64,
    /// Adam's learning rate of the α fits (default: 1e-3).
    #[arg(long)]
    pub refine_lr: Option<f64>,
    /// λ_lap, λ_edge and λ_reg of the α fits, comma-separated (default: 1,1,5e-4; the paper's
    /// printed weights are 1,1,5e-2).
    #[arg(long, value_parser = parse_weights)]
    pub refine_weights: Option<[f64; 3]>,
    /// λ_thick of the α fits: the weight of the thickness term, which keeps the two sheets of
    /// thin parts (ears) from passing through each other (not in the paper). Default: 1 for
    /// models sampling at rest, 0 for posed sampling.
    #[arg(long)]
    pub refine_thick: Option<f64>,
    /// Seed of the α fits (α's initialization and the latents of each step); a fit with
    /// another seed is another fit, stored in place of the one before.
    #[arg(long, default_value_t = 0)]
    pub refine_seed: u64,
}

fn parse_weights(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|e| format!("{s}: {e}; expected three numbers like 1,1,5e-2"))?;
    parts
        .try_into()
        .map_err(|_| format!("{s}: expected three weights λ_lap,λ_edge,λ_reg like 1,1,5e-2"))
}

impl RefineArgs {
    /// The protocols' α settings, or `None` when refinement is off.
    pub fn settings(&self) -> Option<RefineSettings> {
        (self.refine_steps > 0).then_some(RefineSettings {
            steps: self.refine_steps,
            lr: self.refine_lr,
            weights: self.refine_weights,
            thick: self.refine_thick,
            seed: self.refine_seed,
        })
    }
}
