//! The identity classifier: a [`ResNet18`] trained from scratch on renders of each identity,
//! stored as a folder, used to score pose transfers (the share of renders of shapes transferred
//! onto target T that it labels T).
//!
//! A classifier folder holds `model.safetensors` (the network's tensors, torchvision names,
//! batch-norm running statistics included) and `classifier.json` ([`ClassifierInfo`]: the
//! configuration, class names, preprocessing, training options, validation accuracy and the
//! caller's render protocol). Training is [`train_classifier`].

mod preprocess;
mod train;

use std::collections::HashMap;
use std::path::Path;

use candle_core::{D, DType, Device, ModuleT, Tensor};
use candle_nn::{VarBuilder, VarMap};
use npr_render::Image;
use serde::{Deserialize, Serialize};

pub use preprocess::{Augmentation, Preprocessing};
pub use train::{
    EpochSummary, LabelledImages, Progress, TrainOptions, TrainingData, train_classifier,
};

use crate::resnet::{ResNet18, ResNet18Config};
use crate::{Result, VisionError};

/// `format` of a classifier folder's JSON.
pub const CLASSIFIER_FORMAT: &str = "npr-vision-resnet18-classifier-1";

/// Images per forward pass when predicting.
const PREDICT_BATCH: usize = 128;

/// What `classifier.json` holds besides the weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClassifierInfo {
    /// [`CLASSIFIER_FORMAT`].
    pub format: String,
    /// The network.
    pub config: ResNet18Config,
    /// Name of each class, by label.
    pub class_names: Vec<String>,
    /// How images become inputs.
    pub preprocessing: Preprocessing,
    /// The options it was trained with.
    pub training: TrainOptions,
    /// Accuracy on the validation set after each epoch (empty without a validation set).
    pub history: Vec<EpochSummary>,
    /// Accuracy of the final weights on the validation set, `None` without one.
    pub validation_accuracy: Option<f64>,
    /// The render protocol of its training images, as the caller described it (camera, light,
    /// resolution, …); opaque here, compared by [`Classifier::check_protocol`].
    pub protocol: serde_json::Value,
}

/// A trained ResNet-18 identity classifier (weights in evaluation mode plus [`ClassifierInfo`]).
pub struct Classifier {
    net: ResNet18,
    varmap: VarMap,
    info: ClassifierInfo,
}

impl std::fmt::Debug for Classifier {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Classifier")
            .field("info", &self.info)
            .finish()
    }
}

impl Classifier {
    /// Loads the folder written by [`Classifier::save`]; fails with
    /// [`VisionError::WeightsMismatch`] when the weights are not those of the JSON's
    /// configuration.
    pub fn load(dir: &Path) -> Result<Self> {
        npr_fs::recover_dir(dir)?;
        let info: ClassifierInfo = read_json(&dir.join("classifier.json"))?;
        if info.format != CLASSIFIER_FORMAT {
            return Err(VisionError::UnsupportedFolder {
                path: dir.to_path_buf(),
                message: format!(
                    "format {:?}, this version reads {CLASSIFIER_FORMAT:?}; train the classifier again",
                    info.format
                ),
            });
        }
        check_info(&info, dir)?;
        let (varmap, net) = build(info.config, &Device::Cpu)?;
        load_weights(&varmap, &dir.join("model.safetensors"))?;
        Ok(Self { net, varmap, info })
    }

    /// Writes `model.safetensors` and `classifier.json` into `dir` atomically (a reader sees
    /// the previous folder or this one).
    pub fn save(&self, dir: &Path) -> Result<()> {
        npr_fs::write_dir_atomically(dir, |tmp| {
            save_weights(&self.varmap, &tmp.join("model.safetensors"))?;
            write_json(&tmp.join("classifier.json"), &self.info)
        })
    }

    /// Everything but the weights.
    pub fn info(&self) -> &ClassifierInfo {
        &self.info
    }

    /// Fails with [`VisionError::ProtocolMismatch`] unless `protocol` equals the one the
    /// classifier was trained with.
    pub fn check_protocol(&self, protocol: &serde_json::Value) -> Result<()> {
        if &self.info.protocol == protocol {
            Ok(())
        } else {
            Err(VisionError::ProtocolMismatch {
                trained: self.info.protocol.to_string(),
                requested: protocol.to_string(),
            })
        }
    }

    /// Class probabilities, `images.len()` rows of C (softmax of the logits).
    pub fn probabilities(&self, images: &[Image]) -> Result<Vec<Vec<f32>>> {
        let mut rows = Vec::with_capacity(images.len());
        for chunk in images.chunks(PREDICT_BATCH) {
            let probs = self
                .logits(chunk)
                .and_then(|l| candle_nn::ops::softmax(&l, D::Minus1)?.to_vec2::<f32>())
                .map_err(|source| candle("classifying images", source))?;
            rows.extend(probs);
        }
        Ok(rows)
    }

    /// The most probable class of each image (the first on a tie).
    pub fn predict(&self, images: &[Image]) -> Result<Vec<usize>> {
        Ok(self
            .probabilities(images)?
            .iter()
            .map(|p| argmax(p))
            .collect())
    }

    /// Share of `images` predicted as their label.
    pub fn accuracy(&self, images: &[Image], labels: &[usize]) -> Result<f64> {
        check_set(
            "evaluation",
            images.len(),
            labels,
            self.info.class_names.len(),
        )?;
        let predicted = self.predict(images)?;
        Ok(share_correct(&predicted, labels))
    }

    fn logits(&self, images: &[Image]) -> candle_core::Result<Tensor> {
        let pre = &self.info.preprocessing;
        eval_logits(
            &self.net,
            pre,
            images.iter().flat_map(|i| pre.resize(i)).collect(),
        )
    }
}

/// Logits `N by C` in evaluation mode of resized planes (`N · 3 · S · S` values in `[0, 1]`).
fn eval_logits(
    net: &ResNet18,
    pre: &Preprocessing,
    planes: Vec<f32>,
) -> candle_core::Result<Tensor> {
    let x = pre
        .planes_to_tensor(planes, &Device::Cpu)
        .map_err(|e| candle_core::Error::Msg(e.to_string()))?;
    net.forward_t(&x, false)
}

/// The network of `config` with its parameters in a fresh map (values to be loaded).
fn build(config: ResNet18Config, device: &Device) -> Result<(VarMap, ResNet18)> {
    let varmap = VarMap::new();
    let net = ResNet18::new(config, VarBuilder::from_varmap(&varmap, DType::F32, device))?;
    Ok((varmap, net))
}

fn check_info(info: &ClassifierInfo, dir: &Path) -> Result<()> {
    info.config.validate()?;
    if info.class_names.len() != info.config.classes
        || info.preprocessing.size != info.config.input_size
    {
        return Err(VisionError::UnsupportedFolder {
            path: dir.to_path_buf(),
            message: format!(
                "{} class names and input side {} for a network of {} classes and side {}; the JSON was edited by hand: restore it",
                info.class_names.len(),
                info.preprocessing.size,
                info.config.classes,
                info.config.input_size
            ),
        });
    }
    Ok(())
}

/// Checks a labelled set: not empty, one label per image, every label below `classes`.
fn check_set(set: &'static str, images: usize, labels: &[usize], classes: usize) -> Result<()> {
    if images == 0 {
        return Err(VisionError::EmptySet { set });
    }
    if labels.len() != images {
        return Err(VisionError::LabelCount {
            set,
            images,
            labels: labels.len(),
        });
    }
    match labels.iter().position(|&l| l >= classes) {
        Some(index) => Err(VisionError::LabelOutOfRange {
            set,
            index,
            label: labels[index],
            classes,
        }),
        None => Ok(()),
    }
}

fn argmax(row: &[f32]) -> usize {
    row.iter()
        .enumerate()
        .fold((0, f32::NEG_INFINITY), |best, (i, &v)| {
            if v > best.1 { (i, v) } else { best }
        })
        .0
}

fn share_correct(predicted: &[usize], labels: &[usize]) -> f64 {
    let correct = predicted.iter().zip(labels).filter(|(p, l)| p == l).count();
    correct as f64 / labels.len() as f64
}

fn candle(context: &str, source: candle_core::Error) -> VisionError {
    VisionError::Candle {
        context: context.into(),
        source,
    }
}

fn save_weights(varmap: &VarMap, path: &Path) -> Result<()> {
    varmap
        .save(path)
        .map_err(|source| candle(&format!("writing {}", path.display()), source))
}

/// Sets every variable of `varmap` from `path`, which must hold exactly those names and shapes.
fn load_weights(varmap: &VarMap, path: &Path) -> Result<()> {
    let mut stored: HashMap<String, Tensor> = candle_core::safetensors::load(path, &Device::Cpu)
        .map_err(|source| candle(&format!("reading {}", path.display()), source))?;
    let vars = varmap.data().lock().expect("parameter map lock");
    let (mut missing, mut mismatched) = (Vec::new(), Vec::new());
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    let mut found = Vec::with_capacity(names.len());
    for name in names {
        let var = &vars[name];
        match stored.remove(name) {
            None => missing.push(name.clone()),
            Some(t) if t.dims() != var.dims() => mismatched.push(format!(
                "{name}: expected {:?}, found {:?}",
                var.dims(),
                t.dims()
            )),
            Some(t) => found.push((var, t)),
        }
    }
    let mut unexpected: Vec<String> = stored.into_keys().collect();
    unexpected.sort();
    if !(missing.is_empty() && mismatched.is_empty() && unexpected.is_empty()) {
        return Err(VisionError::WeightsMismatch {
            path: path.to_path_buf(),
            missing,
            unexpected,
            mismatched,
        });
    }
    for (var, t) in found {
        var.set(&t).map_err(|source| {
            candle(&format!("setting weights from {}", path.display()), source)
        })?;
    }
    Ok(())
}

fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|source| VisionError::Json {
        path: path.to_path_buf(),
        source,
    })?;
    std::fs::write(path, text).map_err(|source| VisionError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|source| VisionError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|source| VisionError::Json {
        path: path.to_path_buf(),
        source,
    })
}
