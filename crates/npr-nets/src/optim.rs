//! Adam whose state can be saved and restored exactly, so a resumed run continues bit for bit.
//!
//! candle-nn's `AdamW` keeps its moments private; a checkpoint needs them. Used by the trainer of
//! g and h (npr-pipeline) and by the per-identity refinement (npr-refine), so it lives here,
//! below both.

use std::collections::BTreeMap;
use std::path::Path;

use candle_core::backprop::GradStore;
use candle_core::{Tensor, Var};
use candle_nn::VarMap;
use serde::{Deserialize, Serialize};

use crate::{NetsError, Result};

/// Adam's hyper-parameters (Kingma & Ba; no weight decay, as the authors train).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// β₁.
    pub beta1: f64,
    /// β₂.
    pub beta2: f64,
    /// ε added to √v̂.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

struct Slot {
    var: Var,
    m: Tensor,
    v: Tensor,
}

/// Adam over every parameter of a [`VarMap`], keyed by parameter name.
pub struct Adam {
    config: AdamConfig,
    slots: BTreeMap<String, Slot>,
    steps: u64,
}

impl std::fmt::Debug for Adam {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Adam")
            .field("config", &self.config)
            .field("parameters", &self.slots.len())
            .field("steps", &self.steps)
            .finish()
    }
}

impl Adam {
    /// Zero moments for every variable of `varmap`.
    pub fn new(varmap: &VarMap, config: AdamConfig) -> Result<Self> {
        let vars = varmap
            .data()
            .lock()
            .map_err(|_| crate::error::poisoned_lock())?;
        let slots = vars
            .iter()
            .map(|(name, var)| {
                let zeros = var.as_tensor().zeros_like()?;
                Ok((
                    name.clone(),
                    Slot {
                        var: var.clone(),
                        m: zeros.clone(),
                        v: zeros,
                    },
                ))
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            config,
            slots,
            steps: 0,
        })
    }

    /// Updates made so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// One update with learning rate `lr`. Parameters without a gradient (they took no part in
    /// the loss) keep their value and their moments.
    pub fn step(&mut self, grads: &GradStore, lr: f64) -> Result<()> {
        self.steps += 1;
        let AdamConfig { beta1, beta2, eps } = self.config;
        let t = self.steps as i32;
        let (c1, c2) = (1.0 - beta1.powi(t), 1.0 - beta2.powi(t));
        for slot in self.slots.values_mut() {
            let Some(g) = grads.get(slot.var.as_tensor()) else {
                continue;
            };
            slot.m = ((&slot.m * beta1)? + (g * (1.0 - beta1))?)?;
            slot.v = ((&slot.v * beta2)? + (g.sqr()? * (1.0 - beta2))?)?;
            let m_hat = (&slot.m / c1)?;
            let v_hat = (&slot.v / c2)?;
            let update = (m_hat / (v_hat.sqrt()? + eps)?)?;
            slot.var.set(&(slot.var.as_tensor() - (update * lr)?)?)?;
        }
        Ok(())
    }

    /// Writes the moments (`m.<name>`, `v.<name>`) to a safetensors file; the step count goes in
    /// the caller's state file.
    pub fn save(&self, path: &Path) -> Result<()> {
        let mut tensors = std::collections::HashMap::new();
        for (name, slot) in &self.slots {
            tensors.insert(format!("m.{name}"), slot.m.clone());
            tensors.insert(format!("v.{name}"), slot.v.clone());
        }
        crate::save_tensors(&tensors, path)
    }

    /// Restores moments saved by [`Adam::save`] and the step count; every parameter must be
    /// present with its shape and dtype and nothing else may be stored, or the error is
    /// [`NetsError::MomentsMismatch`] (the state of other networks) and nothing changes.
    pub fn load(&mut self, path: &Path, steps: u64) -> Result<()> {
        let device = match self.slots.values().next() {
            Some(slot) => slot.var.device().clone(),
            None => return Ok(()),
        };
        crate::verify_tensors(path)?;
        let mut stored: BTreeMap<String, Tensor> = candle_core::safetensors::load(path, &device)?
            .into_iter()
            .collect();
        let expected = self.slots.iter().flat_map(|(name, slot)| {
            [("m", &slot.m), ("v", &slot.v)]
                .map(|(prefix, moment)| (format!("{prefix}.{name}"), moment))
        });
        if let Some(tensors) = crate::TensorMismatch::between(expected, &stored) {
            // The optimizer state of other networks: the caller's checkpoint must be discarded.
            return Err(NetsError::MomentsMismatch {
                path: path.to_path_buf(),
                tensors: Box::new(tensors),
            });
        }
        for (name, slot) in self.slots.iter_mut() {
            for (prefix, moment) in [("m", &mut slot.m), ("v", &mut slot.v)] {
                *moment = stored
                    .remove(&format!("{prefix}.{name}"))
                    .expect("checked present");
            }
        }
        self.steps = steps;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};

    /// Adam on f(x) = Σ (x − 3)² from zeros approaches 3, and a save / load round trip
    /// continues exactly like an uninterrupted run.
    #[test]
    fn converges_and_resumes_exactly() {
        let run = |split: Option<usize>| -> Vec<f32> {
            let dir = tempfile::tempdir().unwrap();
            let varmap = VarMap::new();
            let x = varmap
                .get(
                    (4,),
                    "x",
                    candle_nn::Init::Const(0.0),
                    DType::F32,
                    &Device::Cpu,
                )
                .unwrap();
            let mut adam = Adam::new(&varmap, AdamConfig::default()).unwrap();
            for i in 0..300 {
                if split == Some(i) {
                    let path = dir.path().join("adam.safetensors");
                    adam.save(&path).unwrap();
                    let steps = adam.steps();
                    adam = Adam::new(&varmap, AdamConfig::default()).unwrap();
                    adam.load(&path, steps).unwrap();
                }
                let loss = (&x - 3.0).unwrap().sqr().unwrap().sum_all().unwrap();
                adam.step(&loss.backward().unwrap(), 0.05).unwrap();
            }
            x.to_vec1::<f32>().unwrap()
        };
        let straight = run(None);
        assert!(
            straight.iter().all(|v| (v - 3.0).abs() < 0.05),
            "{straight:?}"
        );
        assert_eq!(straight, run(Some(117)));
    }

    /// The moments of other networks are refused, naming what differs.
    #[test]
    fn refuses_other_parameters() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("adam.safetensors");
        let make = |name: &str, n: usize| {
            let varmap = VarMap::new();
            varmap
                .get(
                    (n,),
                    name,
                    candle_nn::Init::Const(0.0),
                    DType::F32,
                    &Device::Cpu,
                )
                .unwrap();
            Adam::new(&varmap, AdamConfig::default()).unwrap()
        };
        make("x", 4).save(&path).unwrap();
        match make("x", 5).load(&path, 3) {
            Err(NetsError::MomentsMismatch { tensors, .. }) => {
                assert_eq!(tensors.mismatched.len(), 2, "{tensors:?}")
            }
            other => panic!("expected a shape mismatch, got {other:?}"),
        }
        match make("y", 4).load(&path, 3) {
            Err(NetsError::MomentsMismatch { tensors, .. }) => {
                assert_eq!(tensors.missing, ["m.y", "v.y"]);
                assert_eq!(tensors.unexpected, ["m.x", "v.x"]);
            }
            other => panic!("expected missing moments, got {other:?}"),
        }
    }
}
