//! Per-identity training of g and h (Sec. 3.3): Adam on the vertex loss after the Poisson solve
//! (Eq. 4, plus the per-face Jacobian term of [`TrainOptions::jacobian_loss`]) or on the vertex
//! variant's loss (Eq. 2), with periodic held-out evaluation, a JSON
//! lines log, and atomic checkpoints from which a killed run resumes bit for bit.
//!
//! By concern: [`TrainOptions`] and [`RunOptions`] (`options.rs`), the checkpoints and the
//! resume checks (`checkpoint.rs`), the log (`log.rs`), and here the data, the loop and its
//! [`TrainProgress`] callback.

mod checkpoint;
mod log;
mod options;

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{Device, Tensor};
use npr_data::TransferSet;
use npr_fs::FolderLock;
use npr_nets::{Adam, ExtractorPlan, ParameterAverage, PoseLatent, PoseNets, Tokens};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

pub use checkpoint::STATE_FORMAT;
pub use log::{LogLine, describe};
pub use options::{RunOptions, TrainOptions};

use crate::eval::{EvalReport, EvalSet};
use crate::model::{mean_point, measured_config, points_tensor};
use crate::{PipelineError, PoseModel, Result, Variant};
use checkpoint::DataFingerprint;

/// What [`Trainer::run_until`] tells its progress callback.
#[derive(Clone, Copy, Debug)]
pub enum TrainProgress<'a> {
    /// An optimizer step finished.
    Step {
        /// Steps done.
        step: u64,
        /// Steps configured.
        steps: u64,
        /// The step's mean loss.
        loss: f32,
    },
    /// An evaluation of the held-out (and out-of-distribution) poses starts; it may take a
    /// while on large targets.
    Evaluating {
        /// Steps done.
        step: u64,
    },
    /// The evaluation's line was appended to the log.
    Logged(&'a LogLine),
}

/// What [`Trainer::run`] did.
#[derive(Clone, Debug)]
pub struct TrainSummary {
    /// The step training started from (0, or the resumed checkpoint's).
    pub resumed_from: u64,
    /// Steps done at the end.
    pub steps: u64,
    /// The last log line: this run's last evaluation, or, when the run starts at a step already
    /// evaluated (a finished run rerun), that evaluation from the log.
    pub last: Option<LogLine>,
    /// Where the final model was written.
    pub model_dir: PathBuf,
    /// Seconds of training (all runs).
    pub train_seconds: f64,
}

/// A training example, prepared once: tokens, sampling plan, target vertices and, when the
/// Jacobian term is on, the pose's own Jacobians `#F by 3 by 3`.
struct Example {
    tokens: Tokens,
    plan: ExtractorPlan,
    target: Tensor,
    jacobians: Option<Tensor>,
}

/// Trains one identity's [`PoseModel`] into an output folder:
///
/// - `out/checkpoints/step-NNNNNNNN/` (networks, optimizer moments, the parameter average when
///   [`TrainOptions::average_decay`] is on, `state.json`) and
///   `out/checkpoints/latest` naming the newest; the two newest are kept;
/// - `out/train-log.jsonl`: one [`LogLine`] per evaluation;
/// - `out/model/`: the final [`PoseModel`] folder.
pub struct Trainer {
    options: TrainOptions,
    model: PoseModel,
    adam: Adam,
    /// The moving average of the parameters, when [`TrainOptions::average_decay`] is on.
    average: Option<ParameterAverage>,
    examples: Vec<Example>,
    /// `I − n nᵀ` of every source face at rest, `#F by 3 by 3`, when the Jacobian term is on.
    tangent_projectors: Option<Tensor>,
    eval: Option<EvalSet>,
    ood_eval: Option<EvalSet>,
    out: PathBuf,
    data: DataFingerprint,
    step: u64,
    resumed_from: u64,
    train_seconds: f64,
    loss_sum: f64,
    loss_count: u64,
    /// Held while the trainer lives: one run per output folder.
    _lock: FolderLock,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("options", &self.options)
            .field("examples", &self.examples.len())
            .field("out", &self.out)
            .field("step", &self.step)
            .finish_non_exhaustive()
    }
}

impl Trainer {
    /// Prepares the data and the networks; resumes from `out/checkpoints/latest` when it exists
    /// and `fresh` is false (failing with [`PipelineError::ResumeMismatch`] when it was written
    /// with other options or data), else starts from the seeded initialization. Holds a
    /// [`FolderLock`] on `out` until dropped: a second trainer on the same folder fails with
    /// [`npr_fs::FsError::FolderBusy`].
    pub fn new(
        data: &TransferSet,
        options: TrainOptions,
        out: &Path,
        fresh: bool,
        device: &Device,
    ) -> Result<Self> {
        options.check()?;
        let train = data.train();
        if train.is_empty() {
            return Err(PipelineError::InvalidArgument {
                name: "training poses",
                message: format!("{} has no poses", train.name()),
            });
        }
        let lock = FolderLock::acquire(out)?;
        let mut template = train.template().clone();
        template.set_name(train.name());
        // The length scales belong to the model and are measured on its source template, so a
        // resumed run (same template) measures the same ones.
        let options = TrainOptions {
            config: measured_config(options.config, &template)?,
            ..options
        };
        let fingerprint = DataFingerprint::of(train);
        let latest = if fresh {
            None
        } else {
            checkpoint::latest(out)?
        };
        let (nets, state) = match &latest {
            Some(dir) => {
                let (state, nets) = checkpoint::load(dir, device)?;
                checkpoint::check_resume(&dir.join("state.json"), &state, &options, &fingerprint)?;
                (nets, Some(state))
            }
            None => (PoseNets::new(options.config, options.seed, device)?, None),
        };
        let model = PoseModel::new(nets, &template)?;
        let mut adam = Adam::new(model.nets().varmap(), options.adam)?;
        let mut average = (options.average_decay > 0.0)
            .then(|| ParameterAverage::new(model.nets().varmap(), options.average_decay))
            .transpose()?;
        if let (Some(dir), Some(state)) = (&latest, &state) {
            adam.load(&dir.join("adam.safetensors"), state.step)?;
            if let Some(average) = &mut average {
                average.load(&dir.join(checkpoint::AVERAGE_FILE), state.step)?;
            }
        }
        let with_jacobians = options.jacobian_loss > 0.0;
        let examples = train
            .poses()
            .iter()
            .map(|pose| prepare_example(&model, pose, with_jacobians, device))
            .collect::<Result<Vec<_>>>()?;
        // The template's own Jacobians relative to itself are the tangent projectors.
        let tangent_projectors = with_jacobians
            .then(|| jacobians_of(&model.tokens(model.source().prepared().mesh())?, device))
            .transpose()?;
        let eval = match data.held_out()? {
            Some(held_out) => Some(EvalSet::new(&model, &held_out, None)?),
            None => None,
        };
        let ood_eval = match data.out_of_distribution() {
            Some(ood) => Some(EvalSet::new(&model, ood, None)?),
            None => None,
        };
        let step = state.as_ref().map_or(0, |s| s.step);
        let trainer = Self {
            options,
            model,
            adam,
            average,
            examples,
            tangent_projectors,
            eval,
            ood_eval,
            out: out.to_path_buf(),
            data: fingerprint,
            step,
            resumed_from: step,
            train_seconds: state.as_ref().map_or(0.0, |s| s.train_seconds),
            loss_sum: state.as_ref().map_or(0.0, |s| s.loss_sum),
            loss_count: state.as_ref().map_or(0, |s| s.loss_count),
            _lock: lock,
        };
        std::fs::create_dir_all(out).map_err(PipelineError::io(out))?;
        log::truncate(&trainer.log_path(), trainer.step)?;
        Ok(trainer)
    }

    /// The model being trained (its live parameters, the ones the optimizer steps).
    pub fn model(&self) -> &PoseModel {
        &self.model
    }

    /// The model evaluations report and the run saves: the live one (borrowed), or with
    /// [`TrainOptions::average_decay`] on, the same networks with the averaged parameters.
    pub fn evaluated_model(&self) -> Result<Cow<'_, PoseModel>> {
        Ok(match &self.average {
            None => Cow::Borrowed(&self.model),
            Some(average) => Cow::Owned(
                self.model
                    .with_nets(self.model.nets().with_parameters(average.values())?),
            ),
        })
    }

    /// Steps done.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// The step training started from.
    pub fn resumed_from(&self) -> u64 {
        self.resumed_from
    }

    /// The options.
    pub fn options(&self) -> &TrainOptions {
        &self.options
    }

    /// The pose indices of step `step` (0-based): a seeded permutation per epoch.
    pub fn batch_indices(&self, step: u64) -> Vec<usize> {
        let n = self.examples.len();
        let mut perm_epoch = u64::MAX;
        let mut perm: Vec<usize> = Vec::new();
        (0..self.options.batch as u64)
            .map(|j| {
                let k = step * self.options.batch as u64 + j;
                let epoch = k / n as u64;
                if epoch != perm_epoch {
                    perm = (0..n).collect();
                    let mut rng = ChaCha8Rng::seed_from_u64(
                        self.options.seed ^ epoch.wrapping_mul(0x9E37_79B9_7F4A_7C15),
                    );
                    perm.shuffle(&mut rng);
                    perm_epoch = epoch;
                }
                perm[(k % n as u64) as usize]
            })
            .collect()
    }

    /// One optimizer step; returns the batch's mean loss.
    pub fn train_step(&mut self) -> Result<f32> {
        let lr = self.options.lr_at(self.step);
        let diverged = |loss| PipelineError::Diverged {
            step: self.step + 1,
            loss,
            lr,
        };
        // `None`: h's output is not finite, so no loss can be formed (the solve refuses it).
        let Some(loss) = self.batch_loss(&self.batch_indices(self.step))? else {
            return Err(diverged(f32::NAN));
        };
        let value = loss.to_scalar::<f32>()?;
        if !value.is_finite() {
            return Err(diverged(value));
        }
        self.adam.step(&loss.backward()?, lr)?;
        if let Some(average) = &mut self.average {
            average.update()?;
        }
        self.step += 1;
        self.loss_sum += value as f64;
        self.loss_count += 1;
        Ok(value)
    }

    /// The mean loss over the poses `indices`, differentiable in the networks' parameters;
    /// `None` when h's output for one of them has a NaN or infinite entry.
    fn batch_loss(&self, indices: &[usize]) -> Result<Option<Tensor>> {
        let mut total: Option<Tensor> = None;
        for (slot, &i) in indices.iter().enumerate() {
            let ex = &self.examples[i];
            let latent = self
                .model
                .nets()
                .extractor()
                .forward(&ex.tokens, &ex.plan)?;
            let latent = self.jitter_anchors(latent, slot as u64)?;
            let out = self
                .model
                .applier_output(&latent, self.model.source(), false)?;
            // A sum, not a max: NaN propagates through every addition.
            if !out.sum_all()?.to_scalar::<f32>()?.is_finite() {
                return Ok(None);
            }
            let predicted = self.model.solve_output(&out, self.model.source())?;
            let mut loss = (predicted - &ex.target)?.sqr()?.mean_all()?;
            if let (Some(projectors), Some(truth)) = (&self.tangent_projectors, &ex.jacobians) {
                let seen = out.matmul(projectors)?;
                let jacobian_term = (seen - truth)?.sqr()?.mean_all()?;
                loss = (loss + (jacobian_term * self.options.jacobian_loss)?)?;
            }
            total = Some(match total {
                Some(t) => (t + loss)?,
                None => loss,
            });
        }
        Ok(Some(
            (total.expect("batch is at least 1") / indices.len() as f64)?,
        ))
    }

    /// `latent` with its anchors moved by `anchor_jitter` applier length scales of Gaussian
    /// noise, seeded by the seed, the step and the batch slot (so a resumed run draws the same).
    fn jitter_anchors(&self, latent: PoseLatent, slot: u64) -> Result<PoseLatent> {
        if self.options.anchor_jitter == 0.0 {
            return Ok(latent);
        }
        let sigma = self.options.anchor_jitter * self.options.config.applier.length_scale;
        let mut rng = ChaCha8Rng::seed_from_u64(
            self.options.seed
                ^ 0xA5A5_5A5A_0F0F_F0F0
                ^ self.step.wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ^ slot.wrapping_mul(0xC2B2_AE3D_27D4_EB4F),
        );
        let normal = Normal::new(0.0, sigma).expect("sigma is finite and positive");
        let anchors = latent.anchors();
        let noise: Vec<f32> = (0..anchors.elem_count())
            .map(|_| normal.sample(&mut rng) as f32)
            .collect();
        let noise = Tensor::from_vec(noise, anchors.dims(), anchors.device())?;
        let moved = (anchors + noise)?;
        Ok(latent.with_anchors(moved)?)
    }

    /// Trains up to `until` steps (at most the configured steps), evaluating and
    /// checkpointing on the way and telling `progress` after every step and every evaluation;
    /// writes the final model when the configured steps are done. Stopping earlier (or being
    /// killed) leaves the checkpoints to resume from. Prints nothing: the caller shows the
    /// progress (the `npr` binary and xtask draw an indicatif bar from it).
    pub fn run_until(
        &mut self,
        until: u64,
        run: &RunOptions,
        mut progress: impl FnMut(TrainProgress<'_>),
    ) -> Result<TrainSummary> {
        let until = until.min(self.options.steps);
        // A run resumed at an evaluated step (a finished run rerun) reports that evaluation.
        let mut last = log::last(&self.log_path())?.filter(|line| line.step == self.step);
        while self.step < until {
            let t = Instant::now();
            let loss = self.train_step()?;
            self.train_seconds += t.elapsed().as_secs_f64();
            progress(TrainProgress::Step {
                step: self.step,
                steps: self.options.steps,
                loss,
            });
            let done = self.step == self.options.steps;
            if done || every(self.step, run.eval_every) {
                progress(TrainProgress::Evaluating { step: self.step });
                let line = self.log_line()?;
                progress(TrainProgress::Logged(&line));
                last = Some(line);
            }
            if done || every(self.step, run.checkpoint_every) {
                self.checkpoint()?;
            }
        }
        let model_dir = self.out.join("model");
        if self.step == self.options.steps {
            let mut model = self.evaluated_model()?.into_owned();
            model.set_provenance(serde_json::json!({
                "trained_by": "npr-pipeline Trainer",
                "steps": self.step,
                "options": self.options,
                "train_seconds": self.train_seconds,
                "last_log": last,
            }));
            model.save(&model_dir)?;
        }
        Ok(TrainSummary {
            resumed_from: self.resumed_from,
            steps: self.step,
            last,
            model_dir,
            train_seconds: self.train_seconds,
        })
    }

    /// Trains all configured steps ([`Trainer::run_until`] the end).
    pub fn run(
        &mut self,
        run: &RunOptions,
        progress: impl FnMut(TrainProgress<'_>),
    ) -> Result<TrainSummary> {
        self.run_until(self.options.steps, run, progress)
    }

    /// Evaluates (when there is held-out data), appends the log line and resets the running loss.
    fn log_line(&mut self) -> Result<LogLine> {
        // Built once for both sets, and not at all when there is nothing to evaluate.
        let model = match (&self.eval, &self.ood_eval) {
            (None, None) => None,
            _ => Some(self.evaluated_model()?),
        };
        let evaluate = |set: &Option<EvalSet>| -> Result<Option<EvalReport>> {
            match (set, &model) {
                (Some(set), Some(model)) => Ok(Some(set.evaluate(model, || {})?)),
                _ => Ok(None),
            }
        };
        let eval = evaluate(&self.eval)?;
        let out_of_distribution = evaluate(&self.ood_eval)?;
        let line = LogLine {
            step: self.step,
            epoch: (self.step * self.options.batch as u64) as f64 / self.examples.len() as f64,
            lr: self.options.lr_at(self.step.saturating_sub(1)),
            train_loss: self.loss_sum / self.loss_count.max(1) as f64,
            eval,
            out_of_distribution,
            train_seconds: self.train_seconds,
        };
        self.loss_sum = 0.0;
        self.loss_count = 0;
        log::append(&self.log_path(), &line)?;
        Ok(line)
    }

    /// `out/train-log.jsonl`.
    pub fn log_path(&self) -> PathBuf {
        self.out.join("train-log.jsonl")
    }

    /// Writes the checkpoint of the current step.
    fn checkpoint(&self) -> Result<()> {
        checkpoint::save(
            &self.out,
            self.model.nets(),
            &self.adam,
            self.average.as_ref(),
            &checkpoint::State {
                format: STATE_FORMAT.into(),
                step: self.step,
                options: self.options,
                data: self.data,
                train_seconds: self.train_seconds,
                loss_sum: self.loss_sum,
                loss_count: self.loss_count,
            },
        )
    }
}

fn every(step: u64, period: u64) -> bool {
    period > 0 && step.is_multiple_of(period)
}

fn prepare_example(
    model: &PoseModel,
    pose: &npr_geom::TriMesh,
    with_jacobians: bool,
    device: &Device,
) -> Result<Example> {
    let prepared = model.source().prepared().prepare_pose(pose)?;
    let tokens = model.tokens(&prepared)?;
    let plan = model.plan(&tokens)?;
    let mut target = prepared.positions().to_vec();
    // The Poisson solve returns vertices centred on their mean: compare like with like.
    if model.variant() == Variant::Jacobian {
        let mean = mean_point(&target);
        target.iter_mut().for_each(|p| *p -= mean);
    }
    let jacobians = with_jacobians
        .then(|| jacobians_of(&tokens, device))
        .transpose()?;
    Ok(Example {
        tokens,
        plan,
        target: points_tensor(&target, device)?,
        jacobians,
    })
}

/// The Jacobians `#F by 3 by 3` that face tokens carry (of their pose relative to the source
/// template).
fn jacobians_of(tokens: &Tokens, device: &Device) -> Result<Tensor> {
    Ok(Tensor::from_slice(
        tokens.features(),
        (tokens.len(), 3, 3),
        device,
    )?)
}
