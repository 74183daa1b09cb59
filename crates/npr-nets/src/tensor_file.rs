//! Safetensors files that say when they are damaged, and writes whose errors name the file.
//!
//! The safetensors format has no checksum: a flipped bit in a weight is read back as a slightly
//! different weight. [`save_tensors`] stores a CRC-32 of every tensor's bytes (in name order) in
//! the header's metadata (`npr.crc32`), and [`verify_tensors`] checks it before a loader trusts
//! the file; files written without one (before this format) are accepted unchecked. Every
//! checkpoint, model, refinement and diffusion file of the workspace goes through here.

use std::collections::HashMap;
use std::path::Path;

use candle_core::Tensor;
use candle_nn::VarMap;
use safetensors::View;

use crate::NetsError;

/// The metadata key of the checksum.
pub const CHECKSUM_KEY: &str = "npr.crc32";

/// CRC-32 of the tensors' bytes, visited in name order.
fn checksum<'a, V: View + 'a>(tensors: impl IntoIterator<Item = (&'a str, V)>) -> String {
    let mut sorted: Vec<(&str, V)> = tensors.into_iter().collect();
    sorted.sort_by(|a, b| a.0.cmp(b.0));
    let mut crc = crc32fast::Hasher::new();
    for (name, view) in &sorted {
        crc.update(name.as_bytes());
        crc.update(&view.data());
    }
    format!("{:08x}", crc.finalize())
}

/// Writes `tensors` to `path` with their checksum; a failure (a full disk, a read-only folder)
/// is [`NetsError::Write`] naming the file.
pub fn save_tensors(tensors: &HashMap<String, Tensor>, path: &Path) -> Result<(), NetsError> {
    let sum = checksum(tensors.iter().map(|(n, t)| (n.as_str(), t)));
    let metadata = HashMap::from([(CHECKSUM_KEY.to_string(), sum)]);
    safetensors::serialize_to_file(tensors.iter(), Some(metadata), path).map_err(|source| {
        NetsError::Write {
            path: path.to_path_buf(),
            message: source.to_string(),
        }
    })
}

/// [`save_tensors`] of every variable of `varmap`, under its name.
pub fn save_varmap(varmap: &VarMap, path: &Path) -> Result<(), NetsError> {
    let tensors = varmap
        .data()
        .lock()
        .expect("a VarMap's lock is never poisoned: no code panics while holding it")
        .iter()
        .map(|(name, var)| (name.clone(), var.as_tensor().clone()))
        .collect();
    save_tensors(&tensors, path)
}

/// Fails with [`NetsError::CorruptFile`] when `path` is not a complete safetensors file, or
/// its stored checksum does not match its tensors.
pub fn verify_tensors(path: &Path) -> Result<(), NetsError> {
    let bytes = std::fs::read(path).map_err(|source| NetsError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let corrupt = |message: String| NetsError::CorruptFile {
        path: path.to_path_buf(),
        message,
    };
    let (_, header) = safetensors::SafeTensors::read_metadata(&bytes)
        .map_err(|e| corrupt(format!("not a complete safetensors file ({e})")))?;
    let stored = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get(CHECKSUM_KEY).cloned());
    let tensors = safetensors::SafeTensors::deserialize(&bytes)
        .map_err(|e| corrupt(format!("not a complete safetensors file ({e})")))?;
    let Some(stored) = stored else {
        return Ok(());
    };
    let views = tensors.tensors();
    let actual = checksum(views.iter().map(|(n, v)| (n.as_str(), v)));
    if actual != stored {
        return Err(corrupt(format!(
            "checksum {actual} does not match the stored {stored}: the file was damaged after it \
             was written"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use candle_core::Device;

    use super::*;

    fn tensors() -> HashMap<String, Tensor> {
        let dev = Device::Cpu;
        HashMap::from([
            (
                "a.weight".into(),
                Tensor::arange(0f32, 12.0, &dev)
                    .unwrap()
                    .reshape((3, 4))
                    .unwrap(),
            ),
            ("b".into(), Tensor::new(&[1.5f32, -2.0], &dev).unwrap()),
        ])
    }

    #[test]
    fn a_saved_file_verifies_and_loads_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.safetensors");
        save_tensors(&tensors(), &path).unwrap();
        verify_tensors(&path).unwrap();
        let back = candle_core::safetensors::load(&path, &Device::Cpu).unwrap();
        assert_eq!(
            back["a.weight"].to_vec2::<f32>().unwrap(),
            tensors()["a.weight"].to_vec2::<f32>().unwrap()
        );
    }

    /// Every single-bit flip in the data section and every truncation is caught.
    #[test]
    fn every_flipped_bit_and_every_truncation_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.safetensors");
        save_tensors(&tensors(), &path).unwrap();
        let good = std::fs::read(&path).unwrap();
        let header = 8 + u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
        let bad = dir.path().join("bad.safetensors");
        for byte in header..good.len() {
            for bit in 0..8 {
                let mut flipped = good.clone();
                flipped[byte] ^= 1 << bit;
                std::fs::write(&bad, &flipped).unwrap();
                let err = verify_tensors(&bad).unwrap_err();
                assert!(matches!(err, NetsError::CorruptFile { .. }), "{err}");
            }
        }
        for len in 0..good.len() {
            std::fs::write(&bad, &good[..len]).unwrap();
            let err = verify_tensors(&bad).unwrap_err();
            assert!(err.to_string().contains("bad.safetensors"), "{err}");
        }
    }

    #[test]
    fn a_file_without_a_checksum_is_accepted() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("old.safetensors");
        candle_core::safetensors::save(&tensors(), &path).unwrap();
        verify_tensors(&path).unwrap();
    }

    #[test]
    fn a_write_that_fails_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing-folder/t.safetensors");
        let err = save_tensors(&tensors(), &path).unwrap_err();
        assert!(matches!(err, NetsError::Write { .. }), "{err}");
        assert!(
            err.to_string().contains("missing-folder/t.safetensors"),
            "{err}"
        );
    }
}
