//! Checkpoints of a training run: `out/checkpoints/step-NNNNNNNN/` folders written atomically
//! (networks, Adam's moments, the parameter average when there is one, `state.json`), the
//! `latest` pointer, and the checks that make a resumed run continue the same run or refuse.

use std::path::{Path, PathBuf};

use candle_core::Device;
use npr_data::PoseSet;
use npr_nets::{Adam, ParameterAverage, PoseNets};
use serde::{Deserialize, Serialize};

use super::TrainOptions;
use crate::model::{read_json, write_json};
use crate::{PipelineError, Result};

/// Format tag of a training state file.
pub const STATE_FORMAT: &str = "npr-train-state/2";

/// `state.json` of a checkpoint: what the run was asked to do, on what, and where it stood.
#[derive(Serialize, Deserialize)]
pub(super) struct State {
    pub(super) format: String,
    pub(super) step: u64,
    pub(super) options: TrainOptions,
    pub(super) data: DataFingerprint,
    pub(super) train_seconds: f64,
    pub(super) loss_sum: f64,
    pub(super) loss_count: u64,
}

/// Identifies a training set cheaply (sizes and a CRC of the coordinates).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(super) struct DataFingerprint {
    poses: usize,
    vertices: usize,
    faces: usize,
    crc32: u32,
}

impl DataFingerprint {
    pub(super) fn of(set: &PoseSet) -> Self {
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

/// The parameter average's file in a checkpoint folder.
pub(super) const AVERAGE_FILE: &str = "average.safetensors";

/// Writes `out/checkpoints/step-NNNNNNNN/` (the networks, Adam's moments, the parameter average
/// when there is one, and `state`), points `out/checkpoints/latest` at it and keeps the two
/// newest checkpoints.
pub(super) fn save(
    out: &Path,
    nets: &PoseNets,
    adam: &Adam,
    average: Option<&ParameterAverage>,
    state: &State,
) -> Result<()> {
    let root = out.join("checkpoints");
    std::fs::create_dir_all(&root).map_err(PipelineError::io(&root))?;
    let name = format!("step-{:08}", state.step);
    npr_fs::write_dir_atomically(&root.join(&name), |tmp| {
        nets.save(&tmp.join("nets.safetensors"))?;
        adam.save(&tmp.join("adam.safetensors"))?;
        if let Some(average) = average {
            average.save(&tmp.join(AVERAGE_FILE))?;
        }
        write_json(&tmp.join("state.json"), state)
    })?;
    npr_fs::write_bytes_atomically(&root.join("latest"), name.as_bytes())?;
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

/// Reads a checkpoint folder's `state.json` and networks (Adam's moments are loaded into the
/// optimizer built on these networks, [`npr_nets::Adam::load`]).
pub(super) fn load(dir: &Path, device: &Device) -> Result<(State, PoseNets)> {
    let state: State = read_json(&dir.join("state.json"))?;
    let nets = PoseNets::load(&dir.join("nets.safetensors"), device)?;
    Ok((state, nets))
}

/// The newest checkpoint folder under `out/checkpoints`, if any.
pub(super) fn latest(out: &Path) -> Result<Option<PathBuf>> {
    let root = out.join("checkpoints");
    let pointer = root.join("latest");
    if !pointer.is_file() {
        return Ok(None);
    }
    let name = std::fs::read_to_string(&pointer).map_err(PipelineError::io(&pointer))?;
    let dir = root.join(name.trim());
    npr_fs::recover_dir(&dir)?;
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

/// Refuses to resume from `state` (read from `path`) when it was written with other options or
/// data than `options` and `data`, naming the first field that differs.
pub(super) fn check_resume(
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
        (
            "jacobian_loss",
            s.jacobian_loss.to_string(),
            o.jacobian_loss.to_string(),
        ),
        (
            "average_decay",
            s.average_decay.to_string(),
            o.average_decay.to_string(),
        ),
        ("adam", format!("{:?}", s.adam), format!("{:?}", o.adam)),
    ] {
        if a != b {
            return mismatch(field, a, b);
        }
    }
    Ok(())
}
