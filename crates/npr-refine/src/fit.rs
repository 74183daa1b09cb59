//! Fitting α on one target (Sec. 3.4): Adam on α's parameters only, g and h frozen.

use std::path::{Path, PathBuf};

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};
use npr_fs::{recover_dir, write_dir_atomically};
use npr_nets::{Adam, ApplierConfig, PoseLatent, PoseNets};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::{
    FitOptions, FrozenNets, LossTerms, REFINEMENT_FILE, RefineError, RefineLoss, RefineTarget,
    Refinement, Result,
};

/// Format tag of a fit checkpoint's state file.
pub const FIT_STATE_FORMAT: &str = "npr-refine-fit/2";

const ADAM_FILE: &str = "adam.safetensors";
const STATE_FILE: &str = "state.json";

/// Where and how often a fit checkpoints (none of it changes the result).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Checkpoints {
    /// The checkpoint folder, replaced atomically at every checkpoint: α's weights and
    /// configuration, Adam's moments and `state.json` (step, options, fingerprints of the
    /// target and the latents, the loss log so far).
    pub dir: PathBuf,
    /// Checkpoint every this many steps (and after the last); 0: only after the last.
    pub every: u64,
    /// Ignore an existing checkpoint and start from the seeded initialization.
    pub fresh: bool,
}

/// The losses of one step (the batch mean of each term, in the f32 they were computed in).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FitLogLine {
    /// Steps done after this one (1-based).
    pub step: u64,
    /// The batch means.
    pub terms: LossTerms<f32>,
}

/// What the progress callback of [`fit`] is told after every step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FitProgress {
    /// Steps done.
    pub step: u64,
    /// Steps configured.
    pub steps: u64,
    /// This step's losses.
    pub terms: LossTerms<f32>,
}

/// How [`Fitter::gradients`] carries one latent's loss gradient back through h.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GradientPath {
    /// Decode with h's whole graph kept, one backward pass: the fastest (17–21 % less time per
    /// step than [`GradientPath::Blocked`] in the bench), while one latent's graph fits in
    /// memory ([`GradientPath::graph_bytes`]).
    WholeGraph,
    /// One extra forward pass of h (`infer`, for the loss's values), then h's gradient
    /// recomputed block by block: the memory of one block's graph whatever the target.
    Blocked,
}

impl GradientPath {
    /// The largest estimated graph ([`GradientPath::graph_bytes`]) for which a latent's decode
    /// keeps h's whole graph.
    pub const WHOLE_GRAPH_BYTES: usize = 4 << 30;

    /// An estimate of the memory that decoding `queries` query points (faces, or vertices for
    /// the vertex variant) with h's graph and its backward pass takes: 40 bytes per query and
    /// unit of width in the cross-attention's `k` neighbours and the head's blocks
    /// (`k · width + head_blocks · head_width`). Calibrated on the small configuration (7 · 64 +
    /// 3 · 64 = 640 units, 25.6 kB per query), whose gradient bench at 85,200 faces (2.2 GB by
    /// this estimate) peaks at 2.4 GB for the whole process.
    pub fn graph_bytes(queries: usize, applier: &ApplierConfig) -> usize {
        let units = applier.k * applier.width + applier.head_blocks * applier.head_width;
        queries.saturating_mul(units).saturating_mul(40)
    }

    /// The path for a target of `queries` query points decoded by an applier of `applier`'s
    /// sizes: [`GradientPath::WholeGraph`] while [`GradientPath::graph_bytes`] is at most
    /// [`GradientPath::WHOLE_GRAPH_BYTES`] (the elephant's 84,638 faces at the small
    /// configuration: 2.2 GB), else [`GradientPath::Blocked`] (the elephant at the paper's
    /// sizes: 6.9 GB).
    pub fn for_target(queries: usize, applier: &ApplierConfig) -> Self {
        if Self::graph_bytes(queries, applier) <= Self::WHOLE_GRAPH_BYTES {
            Self::WholeGraph
        } else {
            Self::Blocked
        }
    }
}

/// The result of a fit.
#[derive(Clone, Debug)]
pub struct Fitted {
    /// α, recording the target it was fitted on.
    pub refinement: Refinement,
    /// One line per step, from step 1 (a resumed fit's log includes the steps before it).
    pub log: Vec<FitLogLine>,
    /// The step the fit started from (0, or the checkpoint's step).
    pub resumed_from: u64,
}

/// The state file of a checkpoint.
#[derive(Serialize, Deserialize)]
struct State {
    format: String,
    step: u64,
    options: FitOptions,
    target: String,
    latents: String,
    /// The log as the bits of `[lap, edge, reg, thick, total]` per step, from step 1 (JSON
    /// numbers do not read back bit for bit with serde_json's default parser).
    log: Vec<[u32; 5]>,
}

/// A fit in progress: α, its optimizer, the frozen networks, the latents and the loss.
///
/// Step `s` refines the latents drawn by [`Fitter::batch`]`(s)`, decodes each on the target with
/// the frozen h (`V = h(α(Z), M̄^T)`, Eq. 5), and takes one Adam step on the batch mean of
/// [`RefineLoss`] (Eq. 6). Batches depend only on the seed and the step, and the checkpoint holds
/// α, Adam's moments and the log, so a fit resumed from a checkpoint ends with the same α, bit
/// for bit, as an uninterrupted one.
pub struct Fitter {
    nets: FrozenNets,
    latents: Vec<PoseLatent>,
    target: RefineTarget,
    loss: RefineLoss,
    options: FitOptions,
    refinement: Refinement,
    adam: Adam,
    step: u64,
    resumed_from: u64,
    log: Vec<FitLogLine>,
    checkpoints: Option<Checkpoints>,
    latents_fingerprint: String,
}

impl std::fmt::Debug for Fitter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fitter")
            .field("target", &self.target.name())
            .field("latents", &self.latents.len())
            .field("options", &self.options)
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

impl Fitter {
    /// Prepares a fit of α on `target` from the `latents` of the source's poses (extracted by
    /// `nets`' g, typically the training poses); `nets` are frozen (their parameters are never
    /// written). With `checkpoints` and an existing checkpoint there (unless `fresh`), resumes
    /// from it, failing with [`RefineError::ResumeMismatch`] when it was written with other
    /// options, another target or other latents.
    pub fn new(
        nets: &PoseNets,
        latents: &[PoseLatent],
        target: &RefineTarget,
        options: FitOptions,
        checkpoints: Option<Checkpoints>,
    ) -> Result<Self> {
        options.validate()?;
        if latents.is_empty() {
            return Err(RefineError::NoLatents);
        }
        let d = nets.config().extractor.latent_dim;
        if options.refiner.latent_dim != d {
            return Err(RefineError::option(
                "refiner.latent_dim",
                format!(
                    "{} but the networks' latents have {d} channels; use RefinerConfig::for_nets",
                    options.refiner.latent_dim
                ),
            ));
        }
        let latents = latents
            .iter()
            .enumerate()
            .map(|(index, l)| {
                let got = l.features().dims().get(1).copied().unwrap_or(0);
                if got != d {
                    return Err(RefineError::LatentWidth {
                        index,
                        expected: d,
                        got,
                    });
                }
                // Cut from the graph that made them: the inputs of α are data.
                Ok(l.detach())
            })
            .collect::<Result<Vec<_>>>()?;
        let frozen = FrozenNets::new(nets)?;
        let device = latents[0].keypoints().device().clone();
        let loss = RefineLoss::new(target.mesh(), options.loss, &device)?;
        let latents_fingerprint = latents_fingerprint(&latents)?;
        let mut refinement = Refinement::new(options.refiner, options.seed, &device)?;
        let mut adam = Adam::new(refinement.varmap(), options.adam)?;
        let mut fitter_state = None;
        if let Some(c) = checkpoints.as_ref().filter(|c| !c.fresh) {
            recover_dir(&c.dir)?;
            let state_path = c.dir.join(STATE_FILE);
            if state_path.is_file() {
                let state: State = read_json(&state_path)?;
                check_resume(
                    &state_path,
                    &state,
                    &options,
                    target.fingerprint(),
                    &latents_fingerprint,
                )?;
                refinement = Refinement::load(&c.dir.join(REFINEMENT_FILE), &device)?;
                adam = Adam::new(refinement.varmap(), options.adam)?;
                adam.load(&c.dir.join(ADAM_FILE), state.step)?;
                fitter_state = Some(state);
            }
        }
        let (step, log) = fitter_state.map_or((0, Vec::new()), |s| (s.step, log_from_bits(&s.log)));
        Ok(Self {
            nets: frozen,
            latents,
            target: target.clone(),
            loss,
            options,
            refinement,
            adam,
            step,
            resumed_from: step,
            log,
            checkpoints,
            latents_fingerprint,
        })
    }

    /// Steps done.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The options.
    pub fn options(&self) -> &FitOptions {
        &self.options
    }

    /// α as it is now.
    pub fn refinement(&self) -> &Refinement {
        &self.refinement
    }

    /// g and h, frozen.
    pub fn nets(&self) -> &FrozenNets {
        &self.nets
    }

    /// The loss.
    pub fn loss(&self) -> &RefineLoss {
        &self.loss
    }

    /// The loss log so far.
    pub fn log(&self) -> &[FitLogLine] {
        &self.log
    }

    /// The latents of step `step` (0-based): `min(batch, N)` distinct indices drawn from a
    /// ChaCha8 stream of the seed keyed by the step.
    pub fn batch(&self, step: u64) -> Vec<usize> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.options.seed);
        rng.set_stream(step);
        let n = self.latents.len();
        rand::seq::index::sample(&mut rng, n, self.options.batch.min(n)).into_vec()
    }

    /// The batch mean of every loss term over the latents `indices`, as tensors with their
    /// graph (α's parameters are the only variables in it).
    pub fn loss_terms(&self, indices: &[usize]) -> Result<LossTerms<Tensor>> {
        self.batch_mean(indices, |original, refined| {
            let v = self.nets.decode(refined, &self.target)?;
            self.loss.terms(&v, original, refined)
        })
    }

    /// The batch mean of `terms(original, α(original))` over the latents `indices`.
    fn batch_mean(
        &self,
        indices: &[usize],
        mut terms: impl FnMut(&PoseLatent, &PoseLatent) -> Result<LossTerms<Tensor>>,
    ) -> Result<LossTerms<Tensor>> {
        let mut sum: Option<LossTerms<Tensor>> = None;
        for &i in indices {
            let original = &self.latents[i];
            let t = terms(original, &self.refined(original)?)?;
            sum = Some(match sum {
                None => t,
                Some(s) => s.add(&t)?,
            });
        }
        sum.ok_or(RefineError::NoLatents)?
            .scale(1.0 / indices.len() as f64)
    }

    /// `α(original)`, with its graph.
    fn refined(&self, original: &PoseLatent) -> Result<PoseLatent> {
        self.refinement
            .refiner()
            .refine(original, self.nets.extractor())
    }

    /// The batch mean of every loss term over the latents `indices` and its gradient with
    /// respect to α's parameters (the only entries of the store): [`Fitter::loss_terms`]'s
    /// values and, up to float rounding, the gradient of its total. One latent at a time, each
    /// along the path [`GradientPath::for_target`] picks for the target and h's sizes, so the
    /// memory held is one latent's.
    pub fn gradients(&self, indices: &[usize]) -> Result<(LossTerms<f32>, GradStore)> {
        let path =
            GradientPath::for_target(self.target.queries().len(), &self.nets.config().applier);
        self.gradients_along(indices, path)
    }

    /// [`Fitter::gradients`] along a given path (both give the same values and, up to float
    /// rounding, the same gradients; they differ in time and memory).
    pub fn gradients_along(
        &self,
        indices: &[usize],
        path: GradientPath,
    ) -> Result<(LossTerms<f32>, GradStore)> {
        let share = 1.0 / indices.len() as f64;
        let mut grads = GradStore::default();
        // `batch_mean`, as `loss_terms` uses it: the same sums and scaling, so the same values.
        let terms = self.batch_mean(indices, |original, refined| {
            let (t, part) = self.latent_gradients(original, refined, share, path)?;
            self.add_alpha_gradients(&mut grads, &part)?;
            Ok(t)
        })?;
        Ok((terms.values()?, grads))
    }

    /// One latent's loss terms (detached) and the gradients of `share` × its total, `refined`
    /// being `α(original)` with its graph.
    fn latent_gradients(
        &self,
        original: &PoseLatent,
        refined: &PoseLatent,
        share: f64,
        path: GradientPath,
    ) -> Result<(LossTerms<Tensor>, GradStore)> {
        match path {
            GradientPath::WholeGraph => {
                let v = self.nets.decode(refined, &self.target)?;
                let t = self.loss.terms(&v, original, refined)?;
                let grads = t.total.affine(share, 0.0)?.backward()?;
                Ok((t.detach(), grads))
            }
            GradientPath::Blocked => {
                // The loss on a leaf `O` holding h's output, its gradient `∂L/∂O` carried back
                // to the refined latent block by block, and from there through α beside the
                // regularizer's direct path. `latent_gradient` right after `infer`, so the
                // applier's one-entry memo of the keypoint neighbourhood serves both.
                let applier = self.nets.applier();
                let queries = self.target.queries();
                let out = Var::from_tensor(&applier.infer(&refined.detach(), queries)?)?;
                let v = self.nets.vertices_of(out.as_tensor(), &self.target)?;
                let t = self.loss.terms(&v, original, refined)?;
                let mut grads = t.total.affine(share, 0.0)?.backward()?;
                if let Some(upstream) = grads.remove(out.as_tensor()) {
                    let g = applier.latent_gradient(refined, queries, &upstream)?;
                    let surrogate = ((refined.features() * &g.features)?.sum_all()?
                        + (refined.anchors() * &g.anchors)?.sum_all()?)?
                    .add(&(refined.global() * &g.global)?.sum_all()?)?;
                    self.add_alpha_gradients(&mut grads, &surrogate.backward()?)?;
                }
                Ok((t.detach(), grads))
            }
        }
    }

    /// Adds `more`'s gradients of α's parameters into `into`.
    fn add_alpha_gradients(&self, into: &mut GradStore, more: &GradStore) -> Result<()> {
        for var in self.refinement.varmap().all_vars() {
            let t = var.as_tensor();
            if let Some(g) = more.get(t) {
                let total = match into.get(t) {
                    Some(have) => (have + g)?,
                    None => g.clone(),
                };
                into.insert(t, total);
            }
        }
        Ok(())
    }

    /// One optimizer step; returns its losses (before the update).
    pub fn train_step(&mut self) -> Result<LossTerms<f32>> {
        let (values, grads) = self.gradients(&self.batch(self.step))?;
        if !values.total.is_finite() {
            return Err(RefineError::Diverged {
                step: self.step + 1,
                loss: values.total as f64,
                lr: self.options.lr,
            });
        }
        self.adam.step(&grads, self.options.lr)?;
        self.step += 1;
        self.log.push(FitLogLine {
            step: self.step,
            terms: values,
        });
        Ok(values)
    }

    /// Fits up to step `until` (at most the configured steps), checkpointing on the way and
    /// calling `progress` after every step. Stopping earlier (or being killed) leaves the
    /// checkpoint to resume from.
    pub fn run_until(&mut self, until: u64, mut progress: impl FnMut(&FitProgress)) -> Result<()> {
        let until = until.min(self.options.steps);
        while self.step < until {
            let terms = self.train_step()?;
            progress(&FitProgress {
                step: self.step,
                steps: self.options.steps,
                terms,
            });
            let every = self.checkpoints.as_ref().map_or(0, |c| c.every);
            if self.step == self.options.steps || (every > 0 && self.step.is_multiple_of(every)) {
                self.checkpoint()?;
            }
        }
        Ok(())
    }

    /// The fitted α (recording the target) and the log.
    pub fn finish(self) -> Fitted {
        let mut refinement = self.refinement;
        refinement.set_fitted_on(&self.target);
        Fitted {
            refinement,
            log: self.log,
            resumed_from: self.resumed_from,
        }
    }

    /// Replaces the checkpoint folder (when checkpointing).
    fn checkpoint(&self) -> Result<()> {
        let Some(c) = &self.checkpoints else {
            return Ok(());
        };
        write_dir_atomically(&c.dir, |tmp| -> Result<()> {
            self.refinement.save(&tmp.join(REFINEMENT_FILE))?;
            self.adam.save(&tmp.join(ADAM_FILE))?;
            let state = State {
                format: FIT_STATE_FORMAT.into(),
                step: self.step,
                options: self.options,
                target: self.target.fingerprint().into(),
                latents: self.latents_fingerprint.clone(),
                log: self.log.iter().map(log_bits).collect(),
            };
            let path = tmp.join(STATE_FILE);
            let text = serde_json::to_string(&state).map_err(RefineError::json(&path))?;
            std::fs::write(&path, text).map_err(RefineError::io(&path))
        })
    }
}

/// Fits α on `target` from `latents` with `nets` frozen ([`Fitter`]), all configured steps,
/// calling `progress` after every step.
pub fn fit(
    nets: &PoseNets,
    latents: &[PoseLatent],
    target: &RefineTarget,
    options: FitOptions,
    checkpoints: Option<Checkpoints>,
    progress: impl FnMut(&FitProgress),
) -> Result<Fitted> {
    let mut fitter = Fitter::new(nets, latents, target, options, checkpoints)?;
    fitter.run_until(options.steps, progress)?;
    Ok(fitter.finish())
}

fn log_bits(line: &FitLogLine) -> [u32; 5] {
    let t = line.terms;
    [t.lap, t.edge, t.reg, t.thick, t.total].map(f32::to_bits)
}

fn log_from_bits(bits: &[[u32; 5]]) -> Vec<FitLogLine> {
    bits.iter()
        .zip(1..)
        .map(|(b, step)| {
            let [lap, edge, reg, thick, total] = b.map(f32::from_bits);
            FitLogLine {
                step,
                terms: LossTerms {
                    lap,
                    edge,
                    reg,
                    thick,
                    total,
                },
            }
        })
        .collect()
}

/// SHA-256 of the latents' keypoints and features (f32 little-endian).
fn latents_fingerprint(latents: &[PoseLatent]) -> Result<String> {
    let mut h = Sha256::new();
    for l in latents {
        for t in [l.keypoints(), l.features()] {
            h.update((t.elem_count() as u64).to_le_bytes());
            for x in t.flatten_all()?.to_vec1::<f32>()? {
                h.update(x.to_le_bytes());
            }
        }
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(RefineError::io(path))?;
    serde_json::from_str(&text).map_err(RefineError::json(path))
}

fn check_resume(
    path: &Path,
    state: &State,
    options: &FitOptions,
    target: &str,
    latents: &str,
) -> Result<()> {
    if state.format != FIT_STATE_FORMAT {
        return Err(RefineError::BadCheckpoint {
            path: path.to_path_buf(),
            message: format!(
                "state format {:?}, this version reads {FIT_STATE_FORMAT:?}; start fresh",
                state.format
            ),
        });
    }
    let mismatch = |field, stored: String, requested: String| RefineError::ResumeMismatch {
        path: path.to_path_buf(),
        field,
        stored,
        requested,
    };
    if state.options != *options {
        return Err(mismatch(
            "options",
            format!("{:?}", state.options),
            format!("{options:?}"),
        ));
    }
    if state.target != target {
        return Err(mismatch("target", state.target.clone(), target.into()));
    }
    if state.latents != latents {
        return Err(mismatch("latents", state.latents.clone(), latents.into()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use npr_nets::NetsConfig;

    use super::GradientPath;

    #[test]
    fn the_whole_graph_is_kept_while_it_fits_the_budget() {
        let (small, paper) = (NetsConfig::small().applier, NetsConfig::default().applier);
        // The body (2,466 faces) and the elephant (84,638) at the small sizes keep it; the
        // elephant at the paper's sizes does not.
        for faces in [2_466, 84_638] {
            assert_eq!(
                GradientPath::for_target(faces, &small),
                GradientPath::WholeGraph
            );
        }
        assert_eq!(
            GradientPath::for_target(14_000, &paper),
            GradientPath::WholeGraph
        );
        assert_eq!(
            GradientPath::for_target(84_638, &paper),
            GradientPath::Blocked
        );
        assert_eq!(
            GradientPath::for_target(usize::MAX, &small),
            GradientPath::Blocked
        );
        let per_query = GradientPath::graph_bytes(1, &small);
        let most = GradientPath::WHOLE_GRAPH_BYTES / per_query;
        assert_eq!(
            GradientPath::for_target(most, &small),
            GradientPath::WholeGraph
        );
        assert_eq!(
            GradientPath::for_target(most + 1, &small),
            GradientPath::Blocked
        );
    }
}
