//! Per-identity training of g and h (Sec. 3.3): Adam on the vertex loss after the Poisson solve
//! (Eq. 4) or on the vertex variant's loss (Eq. 2), with periodic held-out evaluation, a JSON
//! lines log, and atomic checkpoints from which a killed run resumes bit for bit.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{Device, Tensor};
use indicatif::{ProgressBar, ProgressStyle};
use npr_data::PoseSet;
use npr_nets::{
    Adam, AdamConfig, ExtractorPlan, FolderLock, NetsConfig, PoseLatent, PoseNets, Tokens,
    recover_dir, write_dir_atomically,
};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::eval::{EvalReport, EvalSet};
use crate::model::{mean_point, measured_config, points_tensor, read_json, write_json};
use crate::{PipelineError, PoseModel, Result, Variant};

/// Format tag of a training state file.
pub const STATE_FORMAT: &str = "npr-train-state/2";

/// How to train (everything that changes the result; resuming requires the same values).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    /// Network sizes; their token kind and output say the variant. [`Trainer::new`] replaces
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
}

impl TrainOptions {
    /// The project's CPU default configuration of `variant` ([`NetsConfig::small_rest`]), 2000
    /// steps at 1e-3 decaying to 1e-4, batch 1: about eight and a half minutes on an idle 2-core
    /// CPU for the embedded body.
    pub fn small(variant: Variant) -> Self {
        Self {
            config: variant.configure(NetsConfig::small_rest()),
            steps: 2000,
            batch: 1,
            lr: 1e-3,
            lr_final: 1e-4,
            adam: AdamConfig::default(),
            seed: 0,
            anchor_jitter: 0.0,
        }
    }

    /// The variant of `config`.
    pub fn variant(&self) -> Variant {
        Variant::of(&self.config).unwrap_or_default()
    }

    /// The learning rate of `step` (0-based).
    pub fn lr_at(&self, step: u64) -> f64 {
        let t = step as f64 / self.steps.max(1) as f64;
        self.lr_final + 0.5 * (self.lr - self.lr_final) * (1.0 + (std::f64::consts::PI * t).cos())
    }

    fn check(&self) -> Result<()> {
        let bad = |name, message: String| Err(PipelineError::InvalidArgument { name, message });
        if Variant::of(&self.config).is_none() {
            return bad(
                "config",
                "the token kind and the applier output must be faces/Jacobians or \
                 vertices/vertices"
                    .into(),
            );
        }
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

/// How often to evaluate and checkpoint, and whether to show a progress bar (none of it changes
/// the trained weights).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunOptions {
    /// Evaluate every this many steps (and at the end); 0: only at the end.
    pub eval_every: u64,
    /// Checkpoint every this many steps (and at the end); 0: only at the end.
    pub checkpoint_every: u64,
    /// Show an indicatif progress bar on stderr (hidden anyway when stderr is not a terminal).
    pub progress: bool,
    /// Print evaluation lines to stderr.
    pub verbose: bool,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            eval_every: 100,
            checkpoint_every: 100,
            progress: true,
            verbose: true,
        }
    }
}

/// What to train on: a source identity's poses, optional held-out poses of the same template,
/// and optional targets whose references are the held-out poses on them.
#[derive(Clone, Debug)]
pub struct TrainData {
    /// The source template and its training poses (own frame).
    pub train: PoseSet,
    /// Held-out poses of the same template, evaluated periodically.
    pub held_out: Option<PoseSet>,
    /// Target identities with the held-out poses as references (pose-wise aligned).
    pub targets: Vec<PoseSet>,
    /// Poses from another distribution than the training poses (another sampler), evaluated
    /// beside the held-out poses so generalization is measured, not assumed.
    pub out_of_distribution: Option<EvalPoses>,
}

/// Source poses of the training template to evaluate on, with target identities in the same
/// poses as references (pose-wise aligned; may be empty).
#[derive(Clone, Debug)]
pub struct EvalPoses {
    /// The source template in the poses.
    pub source: PoseSet,
    /// Target identities in the same poses.
    pub targets: Vec<PoseSet>,
}

/// One line of `train-log.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LogLine {
    /// Steps done.
    pub step: u64,
    /// Passes over the training poses done (fractional).
    pub epoch: f64,
    /// Learning rate of the last step.
    pub lr: f64,
    /// Mean training loss since the previous line (MSE per coordinate, unit-cube frame).
    pub train_loss: f64,
    /// The evaluation, when there is held-out data.
    pub eval: Option<EvalReport>,
    /// The evaluation on out-of-distribution poses, when there are some.
    #[serde(default)]
    pub out_of_distribution: Option<EvalReport>,
    /// Seconds of training so far (over all resumed runs, evaluation excluded).
    pub train_seconds: f64,
}

/// What [`Trainer::run`] did.
#[derive(Clone, Debug)]
pub struct TrainSummary {
    /// The step training started from (0, or the resumed checkpoint's).
    pub resumed_from: u64,
    /// Steps done at the end.
    pub steps: u64,
    /// The last log line.
    pub last: Option<LogLine>,
    /// Where the final model was written.
    pub model_dir: PathBuf,
    /// Seconds of training (all runs).
    pub train_seconds: f64,
}

#[derive(Serialize, Deserialize)]
struct State {
    format: String,
    step: u64,
    options: TrainOptions,
    data: DataFingerprint,
    train_seconds: f64,
    loss_sum: f64,
    loss_count: u64,
}

/// Identifies a training set cheaply (sizes and a CRC of the coordinates).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
struct DataFingerprint {
    poses: usize,
    vertices: usize,
    faces: usize,
    crc32: u32,
}

impl DataFingerprint {
    fn of(set: &PoseSet) -> Self {
        let mut crc = crc32fast::Hasher::new();
        for mesh in std::iter::once(set.template()).chain(set.poses()) {
            for p in mesh.positions() {
                for c in p.to_array() {
                    crc.update(&c.to_le_bytes());
                }
            }
        }
        Self {
            poses: set.len(),
            vertices: set.vertex_count(),
            faces: set.face_count(),
            crc32: crc.finalize(),
        }
    }
}

/// A training example, prepared once: tokens, sampling plan and target vertices.
struct Example {
    tokens: Tokens,
    plan: ExtractorPlan,
    target: Tensor,
}

/// Trains one identity's [`PoseModel`] into an output folder:
///
/// - `out/checkpoints/step-NNNNNNNN/` (networks, optimizer moments, `state.json`) and
///   `out/checkpoints/latest` naming the newest; the two newest are kept;
/// - `out/train-log.jsonl`: one [`LogLine`] per evaluation;
/// - `out/model/`: the final [`PoseModel`] folder.
pub struct Trainer {
    options: TrainOptions,
    model: PoseModel,
    adam: Adam,
    examples: Vec<Example>,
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
    /// [`npr_nets::NetsError::FolderBusy`].
    pub fn new(
        data: &TrainData,
        options: TrainOptions,
        out: &Path,
        fresh: bool,
        device: &Device,
    ) -> Result<Self> {
        options.check()?;
        if data.train.is_empty() {
            return Err(PipelineError::InvalidArgument {
                name: "training poses",
                message: format!("{} has no poses", data.train.name()),
            });
        }
        let lock = FolderLock::acquire(out)?;
        let mut template = data.train.template().clone();
        template.set_name(data.train.name());
        // The length scales belong to the model and are measured on its source template, so a
        // resumed run (same template) measures the same ones.
        let options = TrainOptions {
            config: measured_config(options.config, options.variant(), &template)?,
            ..options
        };
        let fingerprint = DataFingerprint::of(&data.train);
        let latest = if fresh { None } else { latest_checkpoint(out)? };
        let (nets, state) = match &latest {
            Some(dir) => {
                let state: State = read_json(&dir.join("state.json"))?;
                check_resume(&dir.join("state.json"), &state, &options, &fingerprint)?;
                (
                    PoseNets::load(&dir.join("nets.safetensors"), device)?,
                    Some(state),
                )
            }
            None => (PoseNets::new(options.config, options.seed, device)?, None),
        };
        let model = PoseModel::new(nets, &template)?;
        let mut adam = Adam::new(model.nets().varmap(), options.adam)?;
        if let (Some(dir), Some(state)) = (&latest, &state) {
            adam.load(&dir.join("adam.safetensors"), state.step)?;
        }
        let examples = data
            .train
            .poses()
            .iter()
            .map(|pose| prepare_example(&model, pose, device))
            .collect::<Result<Vec<_>>>()?;
        let eval = match &data.held_out {
            Some(held_out) => Some(EvalSet::new(&model, held_out, &data.targets, None)?),
            None => None,
        };
        let ood_eval = match &data.out_of_distribution {
            Some(ood) => Some(EvalSet::new(&model, &ood.source, &ood.targets, None)?),
            None => None,
        };
        let step = state.as_ref().map_or(0, |s| s.step);
        let trainer = Self {
            options,
            model,
            adam,
            examples,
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
        trainer.truncate_log()?;
        Ok(trainer)
    }

    /// The model being trained.
    pub fn model(&self) -> &PoseModel {
        &self.model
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
            let loss = (predicted - &ex.target)?.sqr()?.mean_all()?;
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
    /// checkpointing on the way; writes the final model when the configured steps are done.
    /// Stopping earlier (or being killed) leaves the checkpoints to resume from.
    pub fn run_until(&mut self, until: u64, run: &RunOptions) -> Result<TrainSummary> {
        let until = until.min(self.options.steps);
        let bar = if run.progress {
            ProgressBar::new(self.options.steps)
        } else {
            ProgressBar::hidden()
        };
        bar.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} steps ({per_sec}, eta {eta}) {msg}",
            )
            .expect("valid template"),
        );
        bar.set_position(self.step);
        bar.reset_eta();
        let mut last = None;
        while self.step < until {
            let t = Instant::now();
            let loss = self.train_step()?;
            self.train_seconds += t.elapsed().as_secs_f64();
            bar.set_position(self.step);
            bar.set_message(format!("loss {loss:.3e}"));
            let done = self.step == self.options.steps;
            if done || every(self.step, run.eval_every) {
                let line = self.log_line(&bar)?;
                if run.verbose {
                    // A hidden bar swallows println.
                    if bar.is_hidden() {
                        eprintln!("{}", describe(&line));
                    } else {
                        bar.println(describe(&line));
                    }
                }
                last = Some(line);
            }
            if done || every(self.step, run.checkpoint_every) {
                self.checkpoint()?;
            }
        }
        bar.finish_and_clear();
        let model_dir = self.out.join("model");
        if self.step == self.options.steps {
            let mut model = self.model.clone();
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
    pub fn run(&mut self, run: &RunOptions) -> Result<TrainSummary> {
        self.run_until(self.options.steps, run)
    }

    /// Evaluates (when there is held-out data), appends the log line and resets the running loss.
    fn log_line(&mut self, bar: &ProgressBar) -> Result<LogLine> {
        bar.set_message("evaluating");
        let evaluate = |set: &Option<EvalSet>| -> Result<Option<EvalReport>> {
            set.as_ref()
                .map(|set| set.evaluate(&self.model, || {}))
                .transpose()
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
        let path = self.log_path();
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(PipelineError::io(&path))?;
        let mut text = serde_json::to_string(&line).map_err(PipelineError::json(&path))?;
        text.push('\n');
        // One write: a kill leaves the line whole or cut short, never split across writes.
        file.write_all(text.as_bytes())
            .map_err(PipelineError::io(&path))?;
        Ok(line)
    }

    /// `out/train-log.jsonl`.
    pub fn log_path(&self) -> PathBuf {
        self.out.join("train-log.jsonl")
    }

    /// Drops log lines past the current step (written after the checkpoint a resumed run
    /// starts from), so the log of a resumed run equals an uninterrupted one's, and a last line
    /// cut short by a kill during its append. The log is rewritten atomically (temporary file +
    /// rename), so a kill here loses nothing either.
    fn truncate_log(&self) -> Result<()> {
        let path = self.log_path();
        if !path.exists() {
            return Ok(());
        }
        let text = std::fs::read_to_string(&path).map_err(PipelineError::io(&path))?;
        let complete = text.rfind('\n').map_or("", |end| &text[..=end]);
        let mut kept = String::new();
        for line in complete.lines().filter(|l| !l.trim().is_empty()) {
            let parsed: LogLine = serde_json::from_str(line).map_err(PipelineError::json(&path))?;
            if parsed.step <= self.step {
                kept.push_str(line);
                kept.push('\n');
            }
        }
        if kept == text {
            return Ok(());
        }
        let tmp = self.out.join(".train-log.jsonl.tmp");
        std::fs::write(&tmp, kept).map_err(PipelineError::io(&tmp))?;
        std::fs::rename(&tmp, &path).map_err(PipelineError::io(&path))
    }

    /// Writes `out/checkpoints/step-NNNNNNNN/` and points `latest` at it.
    fn checkpoint(&self) -> Result<()> {
        let root = self.out.join("checkpoints");
        std::fs::create_dir_all(&root).map_err(PipelineError::io(&root))?;
        let name = format!("step-{:08}", self.step);
        write_dir_atomically(&root.join(&name), |tmp| {
            self.model.nets().save(&tmp.join("nets.safetensors"))?;
            self.adam.save(&tmp.join("adam.safetensors"))?;
            write_json(
                &tmp.join("state.json"),
                &State {
                    format: STATE_FORMAT.into(),
                    step: self.step,
                    options: self.options,
                    data: self.data,
                    train_seconds: self.train_seconds,
                    loss_sum: self.loss_sum,
                    loss_count: self.loss_count,
                },
            )
        })?;
        let pointer = root.join("latest");
        let tmp = root.join(".latest.tmp");
        std::fs::write(&tmp, &name).map_err(PipelineError::io(&tmp))?;
        std::fs::rename(&tmp, &pointer).map_err(PipelineError::io(&pointer))?;
        // Keep the two newest checkpoints.
        let mut dirs: Vec<String> = std::fs::read_dir(&root)
            .map_err(PipelineError::io(&root))?
            .filter_map(|e| e.ok()?.file_name().into_string().ok())
            .filter(|n| n.starts_with("step-"))
            .collect();
        dirs.sort();
        for old in dirs.iter().rev().skip(2) {
            let path = root.join(old);
            std::fs::remove_dir_all(&path).map_err(PipelineError::io(&path))?;
        }
        Ok(())
    }
}

fn every(step: u64, period: u64) -> bool {
    period > 0 && step.is_multiple_of(period)
}

/// One evaluation as a line of text (PMD ×10⁻³ in unit-cube frames).
pub fn describe(line: &LogLine) -> String {
    let mut s = format!(
        "step {:>6}  epoch {:>6.2}  lr {:.2e}  train loss {:.3e}",
        line.step, line.epoch, line.lr, line.train_loss
    );
    if let Some(eval) = &line.eval {
        s.push_str(&format!(
            "  held-out PMD {:.4}e-3",
            eval.reconstruction.pmd * 1e3
        ));
        if !eval.targets.is_empty() {
            s.push_str(&format!(
                "  transfer PMD {:.4}e-3 (no transfer {:.4}e-3)",
                eval.transfer().pmd * 1e3,
                eval.no_transfer().pmd * 1e3
            ));
        }
    }
    if let Some(ood) = &line.out_of_distribution {
        s.push_str(&format!(
            "  out-of-distribution PMD {:.4}e-3",
            ood.reconstruction.pmd * 1e3
        ));
        if !ood.targets.is_empty() {
            s.push_str(&format!(" (transfer {:.4}e-3)", ood.transfer().pmd * 1e3));
        }
    }
    s
}

fn prepare_example(
    model: &PoseModel,
    pose: &npr_geom::TriMesh,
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
    Ok(Example {
        tokens,
        plan,
        target: points_tensor(&target, device)?,
    })
}

/// The newest checkpoint folder under `out/checkpoints`, if any.
fn latest_checkpoint(out: &Path) -> Result<Option<PathBuf>> {
    let root = out.join("checkpoints");
    let pointer = root.join("latest");
    if !pointer.is_file() {
        return Ok(None);
    }
    let name = std::fs::read_to_string(&pointer).map_err(PipelineError::io(&pointer))?;
    let dir = root.join(name.trim());
    recover_dir(&dir)?;
    if !dir.join("state.json").is_file() {
        return Err(PipelineError::BadCheckpoint {
            path: dir,
            message: "`latest` names a checkpoint that is missing or incomplete; pass --fresh to \
                      start over"
                .into(),
        });
    }
    Ok(Some(dir))
}

fn check_resume(
    path: &Path,
    state: &State,
    options: &TrainOptions,
    data: &DataFingerprint,
) -> Result<()> {
    let mismatch = |field, stored: String, requested: String| {
        Err(PipelineError::ResumeMismatch {
            path: path.to_path_buf(),
            field,
            stored,
            requested,
        })
    };
    if state.format != STATE_FORMAT {
        return Err(PipelineError::BadCheckpoint {
            path: path.to_path_buf(),
            message: format!(
                "state format {:?}, this version reads {STATE_FORMAT:?}; pass --fresh",
                state.format
            ),
        });
    }
    if state.data != *data {
        return mismatch("data", format!("{:?}", state.data), format!("{data:?}"));
    }
    let (s, o) = (&state.options, options);
    if s.config != o.config {
        return mismatch(
            "config",
            format!("{:?}", s.config),
            format!("{:?}", o.config),
        );
    }
    for (field, a, b) in [
        ("steps", s.steps.to_string(), o.steps.to_string()),
        ("batch", s.batch.to_string(), o.batch.to_string()),
        ("lr", s.lr.to_string(), o.lr.to_string()),
        ("lr_final", s.lr_final.to_string(), o.lr_final.to_string()),
        ("seed", s.seed.to_string(), o.seed.to_string()),
        (
            "anchor_jitter",
            s.anchor_jitter.to_string(),
            o.anchor_jitter.to_string(),
        ),
        ("adam", format!("{:?}", s.adam), format!("{:?}", o.adam)),
    ] {
        if a != b {
            return mismatch(field, a, b);
        }
    }
    Ok(())
}
