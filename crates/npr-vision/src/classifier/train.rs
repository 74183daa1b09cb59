//! Training the identity classifier from scratch, with per-epoch atomic checkpoints and exact
//! resume.
//!
//! Each epoch draws its shuffle and augmentation from a ChaCha8 stream keyed by the seed and
//! the epoch number, so an epoch's randomness does not depend on where a run started; a
//! checkpoint holds the weights (batch-norm running statistics included), Adam's moments and
//! step count, and the per-epoch summaries. A run killed at any point and started again with the
//! same data, configuration and options re-runs the unfinished epoch from the last checkpoint
//! and ends with the same weights, bit for bit, as an uninterrupted run.
//!
//! Optimizer: Adam (β = 0.9, 0.999, ε = 1e-8) with decoupled weight decay on the convolution
//! and linear weights (AdamW; not on batch-norm parameters or biases), learning rate on a
//! cosine schedule from `learning_rate` to 0 over all steps; loss: cross-entropy.
//!
//! Cost: at the default configuration one step of 64 images took 2.4–4.4 s of CPU time and
//! 1.6–4.6 s of wall time in two runs of `tests/budget.rs` on the 2-core development machine
//! (shared with other builds, load 3–5), so 10,000 images × the default 4 epochs (624 steps)
//! take 12–23 minutes of two cores, plus ≈ 1 s per 100 validation images per epoch. Time
//! scales with images × epochs: 2,000 renders
//! can have 20 epochs in the same time.

use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use candle_core::{D, Device, ModuleT, Tensor, Var};
use candle_nn::VarMap;
use npr_nets::{Adam, AdamConfig, SeededInit};
use npr_render::Image;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{
    Augmentation, CLASSIFIER_FORMAT, Classifier, ClassifierInfo, PREDICT_BATCH, Preprocessing,
    argmax, candle, check_set, eval_logits, load_weights, read_json, save_weights, share_correct,
    write_json,
};
use crate::resnet::{ResNet18, ResNet18Config};
use crate::{Result, VisionError};

/// `format` of a checkpoint's `state.json`.
const CHECKPOINT_FORMAT: &str = "npr-vision-resnet18-checkpoint-1";

/// Images with one label (class index) each.
#[derive(Clone, Copy, Debug)]
pub struct LabelledImages<'a> {
    /// The renders.
    pub images: &'a [Image],
    /// Class of each render.
    pub labels: &'a [usize],
}

/// What a classifier is trained on: a training set, a validation set split from it by pose (the
/// caller guarantees that no pose is in both; the validation set may be empty), and the class
/// names (`labels < class_names.len()`).
#[derive(Clone, Copy, Debug)]
pub struct TrainingData<'a> {
    /// Images the weights are fitted to.
    pub train: LabelledImages<'a>,
    /// Images the accuracy is measured on after each epoch.
    pub validation: LabelledImages<'a>,
    /// Name of each class, by label.
    pub class_names: &'a [String],
}

/// Options of [`train_classifier`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainOptions {
    /// Passes over the training set.
    pub epochs: usize,
    /// Images per step (≥ 2, batch norm needs a batch); an epoch is `⌊n / batch_size⌋` steps
    /// over a fresh shuffle (the remainder waits for another epoch), or one step of all `n`
    /// images when `n < batch_size`.
    pub batch_size: usize,
    /// Peak learning rate of the cosine schedule.
    pub learning_rate: f64,
    /// Decoupled weight decay (AdamW's λ) of the convolution and linear weights.
    pub weight_decay: f64,
    /// Seed of the initialization, shuffles and augmentation.
    pub seed: u64,
    /// Random geometric augmentation of the training images.
    pub augmentation: Augmentation,
}

impl Default for TrainOptions {
    /// 4 epochs of batches of 64 at learning rate 2e-3, weight decay 5e-2, seed 0, the
    /// default augmentation: ≈ 23 minutes for 10,000 images on two CPU cores (the 30-minute
    /// budget with room for validation and a slower machine).
    fn default() -> Self {
        Self {
            epochs: 4,
            batch_size: 64,
            learning_rate: 2e-3,
            weight_decay: 5e-2,
            seed: 0,
            augmentation: Augmentation::default(),
        }
    }
}

/// What [`train_classifier`] reports to its callback.
#[derive(Clone, Debug, PartialEq)]
pub enum Progress {
    /// After each optimizer step.
    Step {
        /// 0-based epoch.
        epoch: usize,
        /// 0-based step within the epoch.
        step: usize,
        /// Steps per epoch.
        steps: usize,
        /// Cross-entropy of this batch.
        loss: f32,
        /// Share of the epoch's training images so far that the network (in train mode, with
        /// augmentation) labelled right.
        running_accuracy: f64,
    },
    /// After each epoch, once its checkpoint is written.
    Epoch(EpochSummary),
}

/// The record of one epoch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochSummary {
    /// 0-based epoch.
    pub epoch: usize,
    /// Mean training cross-entropy over its steps.
    pub loss: f64,
    /// Training accuracy over its steps (train mode, augmented).
    pub train_accuracy: f64,
    /// Accuracy on the validation set after the epoch (evaluation mode), `None` without one.
    pub validation_accuracy: Option<f64>,
}

/// What identifies a training run, so a checkpoint is only resumed by the run that wrote it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct RunKey {
    config: ResNet18Config,
    options: TrainOptions,
    class_names: Vec<String>,
    train_images: usize,
    validation_images: usize,
    /// CRC-32 of the preprocessed planes and the labels of both sets.
    data_crc32: u32,
}

/// `state.json` of a checkpoint.
#[derive(Debug, Serialize, Deserialize)]
struct CheckpointState {
    format: String,
    run: RunKey,
    epochs_done: usize,
    adam_steps: u64,
    history: Vec<EpochSummary>,
}

/// Trains a ResNet-18 of `config` (its `classes` = `data.class_names.len()`) from scratch on
/// `data.train`, checkpointing into the folder `checkpoint` after every epoch and resuming from
/// it when it holds a checkpoint of the same run (same data, configuration and options; another
/// run's checkpoint is refused with [`VisionError::CheckpointMismatch`]). `protocol` describes
/// the renders and is stored in the classifier.
///
/// `progress` is called after every step and epoch; returning `ControlFlow::Break(())` stops the
/// run with [`VisionError::Interrupted`] (the last checkpoint stays, the next call resumes).
/// The checkpoint folder is left in place when training ends; calling again returns the
/// finished classifier at once. The final weights are those after the last epoch.
pub fn train_classifier(
    data: &TrainingData<'_>,
    config: ResNet18Config,
    options: &TrainOptions,
    protocol: serde_json::Value,
    checkpoint: &Path,
    mut progress: impl FnMut(&Progress) -> ControlFlow<()>,
) -> Result<Classifier> {
    validate(data, &config, options)?;
    let pre = Preprocessing::new(config.input_size);
    let train = Planes::new(&pre, data.train);
    let validation = Planes::new(&pre, data.validation);
    let run = RunKey {
        config,
        options: options.clone(),
        class_names: data.class_names.to_vec(),
        train_images: train.labels.len(),
        validation_images: validation.labels.len(),
        data_crc32: data_crc32(&[&train, &validation]),
    };

    let device = Device::Cpu;
    let varmap = VarMap::new();
    let net = ResNet18::new(
        config,
        SeededInit::var_builder(&varmap, options.seed, &device),
    )?;
    let mut adam = Adam::new(&varmap, AdamConfig::default()).map_err(nets("creating Adam"))?;
    let (epochs_done, mut history) = resume(checkpoint, &run, &varmap, &mut adam)?;
    let decayed = decayed_weights(&varmap);

    let n = train.labels.len();
    let batch = options.batch_size.min(n);
    let steps = n / batch;
    let total_steps = (steps * options.epochs) as f64;
    let plane = train.plane;
    let mut inputs = vec![0f32; batch * plane];
    for epoch in epochs_done..options.epochs {
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
        rng.set_stream(epoch as u64 + 1);
        let mut order: Vec<usize> = (0..n).collect();
        order.shuffle(&mut rng);
        let (mut loss_sum, mut correct) = (0f64, 0usize);
        for (step, ids) in order.chunks_exact(batch).enumerate() {
            for (slot, &i) in inputs.chunks_exact_mut(plane).zip(ids) {
                let src = &train.values[i * plane..(i + 1) * plane];
                options.augmentation.apply(src, pre.size, &mut rng, slot);
            }
            let labels: Vec<u32> = ids.iter().map(|&i| train.labels[i] as u32).collect();
            let t = (epoch * steps + step) as f64;
            let lr = options.learning_rate
                * 0.5
                * (1.0 + (std::f64::consts::PI * t / total_steps).cos());
            let x = pre.planes_to_tensor(inputs.clone(), &device)?;
            let (loss, hits) = train_step(&net, &x, &labels, &decayed, options.weight_decay * lr)
                .and_then(|(loss, grads, hits)| {
                    adam.step(&grads, lr)
                        .map_err(|e| candle_core::Error::Msg(e.to_string()))?;
                    Ok((loss, hits))
                })
                .map_err(|source| {
                    candle(&format!("training step {step} of epoch {epoch}"), source)
                })?;
            loss_sum += f64::from(loss);
            correct += hits;
            let report = Progress::Step {
                epoch,
                step,
                steps,
                loss,
                running_accuracy: correct as f64 / ((step + 1) * batch) as f64,
            };
            if progress(&report).is_break() {
                return Err(interrupted(epoch, checkpoint));
            }
        }
        let summary = EpochSummary {
            epoch,
            loss: loss_sum / steps as f64,
            train_accuracy: correct as f64 / (steps * batch) as f64,
            validation_accuracy: validation.accuracy(&net, &pre)?,
        };
        history.push(summary.clone());
        let state = CheckpointState {
            format: CHECKPOINT_FORMAT.into(),
            run: run.clone(),
            epochs_done: epoch + 1,
            adam_steps: adam.steps(),
            history: history.clone(),
        };
        npr_fs::write_dir_atomically(checkpoint, |dir| {
            save_weights(&varmap, &dir.join("model.safetensors"))?;
            adam.save(&dir.join("adam.safetensors"))
                .map_err(nets("writing Adam's moments"))?;
            write_json(&dir.join("state.json"), &state)
        })?;
        if progress(&Progress::Epoch(summary)).is_break() {
            return Err(interrupted(epoch + 1, checkpoint));
        }
    }
    let validation_accuracy = history.last().and_then(|s| s.validation_accuracy);
    Ok(Classifier {
        net,
        varmap,
        info: ClassifierInfo {
            format: CLASSIFIER_FORMAT.into(),
            config,
            class_names: data.class_names.to_vec(),
            preprocessing: pre,
            training: options.clone(),
            history,
            validation_accuracy,
            protocol,
        },
    })
}

/// One forward and backward pass in train mode, with the decoupled weight decay applied
/// (`w ← w · (1 − decay)`) before the caller's Adam step: the loss, the gradients and the
/// number of correctly labelled images.
fn train_step(
    net: &ResNet18,
    x: &Tensor,
    labels: &[u32],
    decayed: &[Var],
    decay: f64,
) -> candle_core::Result<(f32, candle_core::backprop::GradStore, usize)> {
    let targets = Tensor::new(labels, x.device())?;
    let logits = net.forward_t(x, true)?;
    let loss = candle_nn::loss::cross_entropy(&logits, &targets)?;
    let grads = loss.backward()?;
    let predicted = logits.argmax(D::Minus1)?.to_vec1::<u32>()?;
    let hits = predicted.iter().zip(labels).filter(|(p, l)| p == l).count();
    if decay > 0.0 {
        for w in decayed {
            w.set(&(w.as_tensor() * (1.0 - decay))?)?;
        }
    }
    Ok((loss.to_scalar::<f32>()?, grads, hits))
}

/// The convolution and linear weights (rank ≥ 2), which weight decay applies to.
fn decayed_weights(varmap: &VarMap) -> Vec<Var> {
    let vars = varmap.data().lock().expect("parameter map lock");
    let mut named: Vec<(&String, &Var)> = vars.iter().filter(|(_, v)| v.rank() >= 2).collect();
    named.sort_by_key(|(name, _)| *name);
    named.into_iter().map(|(_, v)| v.clone()).collect()
}

/// Restores the checkpoint in `dir` if there is one: the number of epochs it holds and their
/// summaries (0 and none without a checkpoint).
fn resume(
    dir: &Path,
    run: &RunKey,
    varmap: &VarMap,
    adam: &mut Adam,
) -> Result<(usize, Vec<EpochSummary>)> {
    npr_fs::recover_dir(dir)?;
    let state_path = dir.join("state.json");
    if !state_path.exists() {
        return Ok((0, Vec::new()));
    }
    let state: CheckpointState = read_json(&state_path)?;
    let mismatch = |what: String| VisionError::CheckpointMismatch {
        path: dir.to_path_buf(),
        what,
    };
    if state.format != CHECKPOINT_FORMAT {
        return Err(mismatch(format!("the format ({:?})", state.format)));
    }
    if state.run != *run {
        let what = [
            (state.run.config != run.config, "the network configuration"),
            (state.run.options != run.options, "the training options"),
            (state.run.class_names != run.class_names, "the class names"),
            (
                (
                    state.run.train_images,
                    state.run.validation_images,
                    state.run.data_crc32,
                ) != (run.train_images, run.validation_images, run.data_crc32),
                "the images or labels",
            ),
        ]
        .into_iter()
        .filter_map(|(differs, what)| differs.then_some(what))
        .collect::<Vec<_>>()
        .join(", ");
        return Err(mismatch(what));
    }
    load_weights(varmap, &dir.join("model.safetensors"))?;
    adam.load(&dir.join("adam.safetensors"), state.adam_steps)
        .map_err(nets("restoring Adam's moments"))?;
    Ok((state.epochs_done, state.history))
}

fn validate(
    data: &TrainingData<'_>,
    config: &ResNet18Config,
    options: &TrainOptions,
) -> Result<()> {
    config.validate()?;
    let classes = data.class_names.len();
    if classes != config.classes {
        return Err(VisionError::InvalidArgument {
            name: "class_names",
            message: format!(
                "{classes} names for a network of {} classes; give one name per class",
                config.classes
            ),
        });
    }
    check_set("train", data.train.images.len(), data.train.labels, classes)?;
    let validation = data.validation;
    if !(validation.images.is_empty() && validation.labels.is_empty()) {
        check_set(
            "validation",
            validation.images.len(),
            validation.labels,
            classes,
        )?;
    }
    let invalid = |message: String| {
        Err(VisionError::InvalidArgument {
            name: "TrainOptions",
            message,
        })
    };
    if options.epochs == 0 {
        return invalid("epochs is 0; train for at least 1 epoch".into());
    }
    if options.batch_size < 2 {
        return invalid(format!(
            "batch_size is {}; batch norm needs at least 2 images per step (64 is the default)",
            options.batch_size
        ));
    }
    if !(options.learning_rate.is_finite() && options.learning_rate > 0.0) {
        return invalid(format!(
            "learning_rate is {}; use a positive value such as 2e-3",
            options.learning_rate
        ));
    }
    if !(options.weight_decay.is_finite() && options.weight_decay >= 0.0) {
        return invalid(format!(
            "weight_decay is {}; use 0 or a positive value such as 5e-2",
            options.weight_decay
        ));
    }
    let a = options.augmentation;
    if !(0.0..0.5).contains(&a.max_shift) || !(0.0..0.5).contains(&a.max_scale) {
        return invalid(format!(
            "augmentation shift {} or scale {} outside [0, 0.5); the defaults are 0.0625 and 0.1",
            a.max_shift, a.max_scale
        ));
    }
    Ok(())
}

/// A set's images resized once (`N · 3 · S · S` values in `[0, 1]`) with their labels.
struct Planes {
    values: Vec<f32>,
    labels: Vec<usize>,
    plane: usize,
}

impl Planes {
    fn new(pre: &Preprocessing, set: LabelledImages<'_>) -> Self {
        Self {
            values: set.images.iter().flat_map(|i| pre.resize(i)).collect(),
            labels: set.labels.to_vec(),
            plane: 3 * pre.size * pre.size,
        }
    }

    /// Accuracy of `net` in evaluation mode, `None` for an empty set.
    fn accuracy(&self, net: &ResNet18, pre: &Preprocessing) -> Result<Option<f64>> {
        if self.labels.is_empty() {
            return Ok(None);
        }
        let mut predicted = Vec::with_capacity(self.labels.len());
        for chunk in self.values.chunks(PREDICT_BATCH * self.plane) {
            let logits = eval_logits(net, pre, chunk.to_vec())
                .and_then(|l| l.to_vec2::<f32>())
                .map_err(|source| candle("measuring the validation accuracy", source))?;
            predicted.extend(logits.iter().map(|row| argmax(row)));
        }
        Ok(Some(share_correct(&predicted, &self.labels)))
    }
}

fn data_crc32(sets: &[&Planes]) -> u32 {
    let mut hasher = crc32fast::Hasher::new();
    for set in sets {
        for v in &set.values {
            hasher.update(&v.to_le_bytes());
        }
        for &l in &set.labels {
            hasher.update(&(l as u64).to_le_bytes());
        }
    }
    hasher.finalize()
}

fn interrupted(epochs_done: usize, checkpoint: &Path) -> VisionError {
    VisionError::Interrupted {
        epochs_done,
        checkpoint: PathBuf::from(checkpoint),
    }
}

fn nets(context: &'static str) -> impl FnOnce(npr_nets::NetsError) -> VisionError {
    move |source| VisionError::Nets {
        context: context.into(),
        source: Box::new(source),
    }
}
