//! α in the protocols (paper Sec. 3.4): the fit settings both share, and fitting α once per
//! target (reused when the model folder already holds one fitted with the same options).

use std::path::Path;
use std::time::Instant;

use npr_geom::TriMesh;
use npr_nets::NetsConfig;
use npr_refine::{FitOptions, RefineError, Refinement};

use super::ProtocolEvent;
use crate::{PipelineError, PoseModel, Result, Resume, TargetTemplate};

/// How the protocols fit α (unset fields: [`FitOptions::for_nets`]'s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefineSettings {
    /// Steps of each target's fit.
    pub steps: u64,
    /// Adam's learning rate (`None`: [`FitOptions::for_nets`]'s).
    pub lr: Option<f64>,
    /// λ_lap, λ_edge and λ_reg (`None`: the defaults).
    pub weights: Option<[f64; 3]>,
    /// λ_thick, the thickness term's weight (`None`: [`FitOptions::for_nets`]'s, 1 for networks
    /// sampling at rest and 0 for posed sampling).
    pub thick: Option<f64>,
    /// Seed of α's initialization and of each step's latents ([`FitOptions::seed`]).
    pub seed: u64,
}

impl RefineSettings {
    /// The fit for latents of networks configured as `nets`.
    pub fn fit_options(&self, nets: &NetsConfig) -> FitOptions {
        let mut options = FitOptions::for_nets(nets);
        options.steps = self.steps;
        options.seed = self.seed;
        if let Some(lr) = self.lr {
            options.lr = lr;
        }
        if let Some([lap, edge, reg]) = self.weights {
            options.loss.lap = lap;
            options.loss.edge = edge;
            options.loss.reg = reg;
        }
        if let Some(thick) = self.thick {
            options.loss.thick = thick;
        }
        options
    }
}

/// α for `target`: the one stored in `model_dir` when it was fitted with `options` (and not
/// `fresh`), otherwise a fit on the latents of `poses` (stored there), resuming an interrupted
/// fit with the same options unless `fresh`, starting over when the interrupted fit had other
/// options. Returns α and the seconds the fit took (`None` when reused).
pub fn fit_or_reuse(
    model: &PoseModel,
    model_dir: &Path,
    poses: &[TriMesh],
    target: &TargetTemplate,
    options: FitOptions,
    fresh: bool,
    on_event: &mut dyn FnMut(ProtocolEvent<'_>),
) -> Result<(Refinement, Option<f64>)> {
    if !fresh
        && let Some(stored) = PoseModel::load_refinement(model_dir, target, &model.nets().device())?
        && PoseModel::refinement_options(model_dir, target.name())? == options
    {
        return Ok((stored, None));
    }
    let t = Instant::now();
    on_event(ProtocolEvent::CountStarted {
        total: options.steps,
    });
    let fit = |fresh, on_event: &mut dyn FnMut(ProtocolEvent<'_>)| {
        let resume = Resume::REFINEMENT.fresh(fresh);
        model.fit_refinement(model_dir, poses, target, options, resume, |p| {
            on_event(ProtocolEvent::Counted { done: p.step })
        })
    };
    let fitted = match fit(fresh, on_event) {
        // A checkpoint of a fit with other options (an earlier run of another sweep point).
        Err(PipelineError::Refine(RefineError::ResumeMismatch { field, .. })) => {
            on_event(ProtocolEvent::Note(&format!(
                "α for {}: the interrupted fit there had other {field}; starting over",
                target.name()
            )));
            fit(true, on_event)
        }
        other => other,
    }?;
    on_event(ProtocolEvent::Finished);
    let seconds = t.elapsed().as_secs_f64();
    if let (Some(first), Some(last)) = (fitted.log.first(), fitted.log.last()) {
        on_event(ProtocolEvent::Note(&format!(
            "α for {}: {} steps in {seconds:.0} s, lap {:.3e} -> {:.3e}, edge {:.3e} -> {:.3e}, \
             reg -> {:.3e}, thick {:.3e} -> {:.3e}",
            target.name(),
            options.steps,
            first.terms.lap,
            last.terms.lap,
            first.terms.edge,
            last.terms.edge,
            last.terms.reg,
            first.terms.thick,
            last.terms.thick
        )));
    }
    Ok((fitted.refinement, Some(seconds)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each set field replaces the default fit's value; unset ones keep it.
    #[test]
    fn settings_override_the_default_fit() {
        let nets = NetsConfig::small();
        let defaults = FitOptions::for_nets(&nets);
        let plain = RefineSettings {
            steps: defaults.steps,
            lr: None,
            weights: None,
            thick: None,
            seed: defaults.seed,
        };
        assert_eq!(plain.fit_options(&nets), defaults);
        let set = RefineSettings {
            steps: 7,
            lr: Some(3e-4),
            weights: Some([0.5, 2.0, 1e-3]),
            thick: Some(0.1),
            seed: 5,
        }
        .fit_options(&nets);
        assert_eq!((set.steps, set.lr, set.seed), (7, 3e-4, 5));
        assert_eq!(
            [set.loss.lap, set.loss.edge, set.loss.reg, set.loss.thick],
            [0.5, 2.0, 1e-3, 0.1]
        );
        assert_eq!((set.batch, set.refiner), (defaults.batch, defaults.refiner));
    }
}
