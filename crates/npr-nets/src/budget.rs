//! Checking that a configuration read from a file fits the weight file beside it, before any
//! of its parameters is allocated.
//!
//! A damaged or hand-edited configuration (`head_blocks: 1000000000000`) would otherwise make a
//! loader build a network of that size first and only then find that the weights do not match.
//! [`check_fits`] builds the network once with placeholder parameters that own no storage (a
//! zero broadcast to the asked-for shape) and counts their elements; as soon as they exceed
//! what the weight file can hold, the dry run stops with [`NetsError::ConfigExceedsWeights`].

use std::path::Path;
use std::sync::{Arc, Mutex};

use candle_core::{DType, Device, Shape, Tensor};
use candle_nn::{Init, VarBuilder, var_builder::SimpleBackend};

use crate::{NetsError, Result};

/// A `VarBuilder` backend handing out storage-free placeholders and counting their elements,
/// failing once the count passes `budget`.
struct ParameterBudget {
    budget: usize,
    used: Arc<Mutex<usize>>,
}

impl SimpleBackend for ParameterBudget {
    fn get(
        &self,
        shape: Shape,
        name: &str,
        _: Init,
        dtype: DType,
        device: &Device,
    ) -> candle_core::Result<Tensor> {
        let mut used = self
            .used
            .lock()
            .map_err(|_| candle_core::Error::Msg("parameter budget lock poisoned".into()))?;
        *used = used.saturating_add(shape.elem_count());
        if *used > self.budget {
            candle_core::bail!(
                "parameter {name} takes the network past the {} elements its file holds",
                self.budget
            );
        }
        Tensor::zeros((), dtype, device)?.broadcast_as(shape)
    }

    fn get_unchecked(&self, name: &str, _: DType, _: &Device) -> candle_core::Result<Tensor> {
        candle_core::bail!("parameter {name} requested without a shape")
    }

    fn contains_tensor(&self, _: &str) -> bool {
        false
    }
}

/// Runs `build` (the constructor of the network that the file `config` describes) on
/// placeholder parameters and fails with [`NetsError::ConfigExceedsWeights`] when it asks for
/// more f32 parameters than `weights` (a safetensors file) can hold: its length over 4 bytes. Any other failure of `build` is
/// left to the real construction, which reports it with its own error.
pub fn check_fits<T, E>(
    config: &Path,
    weights: &Path,
    device: &Device,
    build: impl FnOnce(VarBuilder<'static>) -> std::result::Result<T, E>,
) -> Result<()> {
    let len = std::fs::metadata(weights)
        .map_err(|source| NetsError::Io {
            path: weights.to_path_buf(),
            source,
        })?
        .len();
    let budget = usize::try_from(len / 4).unwrap_or(usize::MAX);
    let used = Arc::new(Mutex::new(0));
    let backend = ParameterBudget {
        budget,
        used: Arc::clone(&used),
    };
    let built = build(VarBuilder::from_backend(
        Box::new(backend),
        DType::F32,
        device.clone(),
    ));
    let used = *used
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner);
    if built.is_err() && used > budget {
        return Err(NetsError::ConfigExceedsWeights {
            config: config.to_path_buf(),
            path: weights.to_path_buf(),
            holds: budget,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn build(vb: VarBuilder<'static>, layers: usize) -> candle_core::Result<Vec<Tensor>> {
        (0..layers)
            .map(|i| vb.get((64, 64), &format!("layer{i}")))
            .collect()
    }

    #[test]
    fn a_network_larger_than_its_file_is_refused_before_allocating() {
        let dir = tempfile::tempdir().unwrap();
        let weights = dir.path().join("w.safetensors");
        // Room for two 64 × 64 f32 matrices and a header.
        std::fs::write(&weights, vec![0u8; 2 * 64 * 64 * 4 + 100]).unwrap();
        let config = dir.path().join("w.json");
        check_fits(&config, &weights, &Device::Cpu, |vb| build(vb, 2)).unwrap();
        // A billion layers: refused after the third, in no time and no memory.
        let err = check_fits(&config, &weights, &Device::Cpu, |vb| {
            build(vb, 1_000_000_000)
        })
        .unwrap_err();
        assert!(
            matches!(err, NetsError::ConfigExceedsWeights { .. }),
            "{err}"
        );
        let message = err.to_string();
        assert!(
            message.contains("w.json") && message.contains("w.safetensors"),
            "{err}"
        );
    }

    #[test]
    fn placeholders_own_no_storage() {
        let dir = tempfile::tempdir().unwrap();
        let weights = dir.path().join("w.safetensors");
        std::fs::write(&weights, vec![0u8; 1 << 20]).unwrap();
        check_fits(&dir.path().join("w.json"), &weights, &Device::Cpu, |vb| {
            let t = vb.get((512, 512), "w")?;
            assert_eq!(t.dims(), [512, 512]);
            assert_eq!(t.stride(), [0, 0], "a broadcast, not a buffer");
            candle_core::Result::Ok(())
        })
        .unwrap();
    }
}
