//! An exponential moving average of a parameter map (as `tf.train.ExponentialMovingAverage`
//! and most diffusion trainers keep one), saveable so a resumed run continues bit for bit.
//!
//! Training g and h on one pose per step leaves the weights wherever the last steps pushed them:
//! on the embedded body two evaluations 200 steps apart near the end of a 6000-step run differ by
//! up to 1.8× in held-out PMD (docs/results.md, "Averaged weights"). The average of the recent
//! iterates sits nearer the middle of the region they wander in.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use candle_core::{Tensor, Var};
use candle_nn::VarMap;

use crate::{NetsError, Result};

/// A shadow copy of every parameter of a [`VarMap`], moved after each optimizer step toward the
/// live values: `shadow ← d · shadow + (1 − d) · value`, with
/// `d = min(decay, (1 + t) / (10 + t))` at the `t`-th update (0-based), so the first updates
/// follow the weights closely instead of keeping the initialization for `1 / (1 − decay)` steps;
/// until the warm-up term reaches `decay` the average spans about the last ninth of the updates.
pub struct ParameterAverage {
    decay: f64,
    vars: BTreeMap<String, Var>,
    shadow: BTreeMap<String, Tensor>,
    updates: u64,
}

impl std::fmt::Debug for ParameterAverage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ParameterAverage")
            .field("decay", &self.decay)
            .field("parameters", &self.vars.len())
            .field("updates", &self.updates)
            .finish()
    }
}

impl ParameterAverage {
    /// Starts the average at the current values of every variable of `varmap` (deep copies).
    /// `decay` must lie in [0, 1); 0 makes the average the live values.
    pub fn new(varmap: &VarMap, decay: f64) -> Result<Self> {
        if !(0.0..1.0).contains(&decay) {
            return Err(NetsError::InvalidConfig(format!(
                "parameter average decay {decay}: use a value in [0, 1) such as 0.999 (at most \
                 about the last 1000 steps; the last ninth of a shorter run)"
            )));
        }
        let vars: BTreeMap<String, Var> = varmap
            .data()
            .lock()
            .map_err(|_| crate::error::poisoned_lock())?
            .iter()
            .map(|(name, var)| (name.clone(), var.clone()))
            .collect();
        let shadow = vars
            .iter()
            .map(|(name, var)| Ok((name.clone(), var.as_tensor().detach().copy()?)))
            .collect::<Result<_>>()?;
        Ok(Self {
            decay,
            vars,
            shadow,
            updates: 0,
        })
    }

    /// Updates made so far.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// The decay the `t`-th update (0-based) uses.
    pub fn decay_at(&self, t: u64) -> f64 {
        self.decay.min((1.0 + t as f64) / (10.0 + t as f64))
    }

    /// Moves every shadow value toward its variable's current value (call after each optimizer
    /// step).
    pub fn update(&mut self) -> Result<()> {
        let d = self.decay_at(self.updates);
        for (name, shadow) in self.shadow.iter_mut() {
            // Detached: an op on the variable itself would record a graph node holding the
            // previous shadow, and the chain would keep every average since the start alive.
            let value = self.vars[name].as_tensor().detach();
            *shadow = ((&*shadow * d)? + (value * (1.0 - d))?)?;
        }
        self.updates += 1;
        Ok(())
    }

    /// The averaged value of every parameter, by name.
    pub fn values(&self) -> &BTreeMap<String, Tensor> {
        &self.shadow
    }

    /// Writes the averaged values to a safetensors file; the update count goes in the caller's
    /// state file.
    pub fn save(&self, path: &Path) -> Result<()> {
        let tensors: HashMap<String, Tensor> = self
            .shadow
            .iter()
            .map(|(name, t)| (name.clone(), t.clone()))
            .collect();
        crate::save_tensors(&tensors, path)
    }

    /// Restores values saved by [`ParameterAverage::save`] and the update count; every
    /// parameter must be present with its shape and nothing else stored, or the error is
    /// [`NetsError::AverageMismatch`] (the average of other networks) and nothing changes.
    pub fn load(&mut self, path: &Path, updates: u64) -> Result<()> {
        let Some(device) = self.vars.values().next().map(|v| v.device().clone()) else {
            self.updates = updates;
            return Ok(());
        };
        crate::verify_tensors(path)?;
        let stored: BTreeMap<String, Tensor> = candle_core::safetensors::load(path, &device)?
            .into_iter()
            .collect();
        let expected = self.shadow.iter().map(|(name, t)| (name.clone(), t));
        if let Some(tensors) = crate::TensorMismatch::between(expected, &stored) {
            return Err(NetsError::AverageMismatch {
                path: path.to_path_buf(),
                tensors: Box::new(tensors),
            });
        }
        self.shadow = stored;
        self.updates = updates;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{DType, Device};
    use proptest::prelude::*;

    /// A map holding one parameter `x` of three entries, all `value`, and that parameter.
    fn scalar_map(value: f32) -> (VarMap, Var) {
        let varmap = VarMap::new();
        varmap
            .get(
                (3,),
                "x",
                candle_nn::Init::Const(value as f64),
                DType::F32,
                &Device::Cpu,
            )
            .unwrap();
        let var = varmap.data().lock().unwrap()["x"].clone();
        (varmap, var)
    }

    /// The average of a variable that alternates between two values settles between them, where
    /// the live value never does.
    #[test]
    fn averages_an_oscillating_parameter() {
        let (varmap, var) = scalar_map(0.0);
        let mut average = ParameterAverage::new(&varmap, 0.99).unwrap();
        for i in 0..2000 {
            let v = if i % 2 == 0 { 1.0f32 } else { 3.0 };
            var.set(&Tensor::new(&[v, v, v], &Device::Cpu).unwrap())
                .unwrap();
            average.update().unwrap();
        }
        let mean = &average.values()["x"];
        // No graph back through 2000 earlier averages (each would stay allocated).
        assert!(!mean.track_op());
        let mean = mean.to_vec1::<f32>().unwrap();
        assert!(mean.iter().all(|m| (m - 2.0).abs() < 0.02), "{mean:?}");
        assert_eq!(var.to_vec1::<f32>().unwrap(), vec![3.0; 3]);
        assert_eq!(average.updates(), 2000);
    }

    /// The first update keeps only a tenth of the initial value (the warm-up), and the decay
    /// reaches the one asked for once `(1 + t) / (10 + t)` exceeds it.
    #[test]
    fn warm_up_then_the_requested_decay() {
        let (varmap, _) = scalar_map(0.0);
        let average = ParameterAverage::new(&varmap, 0.999).unwrap();
        assert!((average.decay_at(0) - 0.1).abs() < 1e-12);
        assert!((average.decay_at(90) - 91.0 / 100.0).abs() < 1e-12);
        assert_eq!(average.decay_at(9_000), 0.999);
        assert_eq!(average.decay_at(100_000), 0.999);
    }

    /// A save / load round trip continues exactly like an uninterrupted average, and the
    /// average of other parameters is refused.
    #[test]
    fn resumes_exactly_and_refuses_other_parameters() {
        let run = |split: Option<u64>| -> Vec<f32> {
            let dir = tempfile::tempdir().unwrap();
            let (varmap, var) = scalar_map(0.5);
            let mut average = ParameterAverage::new(&varmap, 0.9).unwrap();
            for i in 0..50u64 {
                if split == Some(i) {
                    let path = dir.path().join("average.safetensors");
                    average.save(&path).unwrap();
                    let updates = average.updates();
                    average = ParameterAverage::new(&varmap, 0.9).unwrap();
                    average.load(&path, updates).unwrap();
                }
                let v = (i as f32 * 0.37).sin();
                var.set(&Tensor::new(&[v, -v, 2.0 * v], &Device::Cpu).unwrap())
                    .unwrap();
                average.update().unwrap();
            }
            average.values()["x"].to_vec1::<f32>().unwrap()
        };
        assert_eq!(run(None), run(Some(23)));

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("average.safetensors");
        let (varmap, _) = scalar_map(1.0);
        ParameterAverage::new(&varmap, 0.9)
            .unwrap()
            .save(&path)
            .unwrap();
        let other = VarMap::new();
        other
            .get(
                (2,),
                "y",
                candle_nn::Init::Const(0.0),
                DType::F32,
                &Device::Cpu,
            )
            .unwrap();
        let mut average = ParameterAverage::new(&other, 0.9).unwrap();
        let err = average.load(&path, 3).unwrap_err();
        assert!(matches!(err, NetsError::AverageMismatch { .. }), "{err}");
        assert!(err.to_string().contains("--fresh"), "{err}");
        assert_eq!(average.updates(), 0);
    }

    #[test]
    fn refuses_a_decay_outside_zero_one() {
        let (varmap, _) = scalar_map(0.0);
        for decay in [1.0, 1.5, -0.1, f64::NAN] {
            let err = ParameterAverage::new(&varmap, decay).unwrap_err();
            assert!(err.to_string().contains("0.999"), "{err}");
        }
    }

    proptest! {
        /// Every averaged value stays within the range the live value took (a convex
        /// combination), whatever the decay and the sequence.
        #[test]
        fn stays_within_the_values_seen(
            decay in 0.0f64..0.9999,
            values in proptest::collection::vec(-10.0f32..10.0, 1..60),
        ) {
            let (varmap, var) = scalar_map(values[0]);
            let mut average = ParameterAverage::new(&varmap, decay).unwrap();
            for &v in &values {
                var.set(&Tensor::new(&[v, v, v], &Device::Cpu).unwrap()).unwrap();
                average.update().unwrap();
            }
            let lo = values.iter().cloned().fold(f32::INFINITY, f32::min);
            let hi = values.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
            for m in average.values()["x"].to_vec1::<f32>().unwrap() {
                prop_assert!(m >= lo - 1e-4 && m <= hi + 1e-4, "{m} outside [{lo}, {hi}]");
            }
        }
    }
}
