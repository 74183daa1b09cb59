//! The seeded body benchmark: one source identity to train on, test identities to transfer to,
//! with ground truth.
//!
//! Contents (every random choice from a fixed seed, see [`BenchmarkConfig::default`]):
//!
//! - `train.poseset`: the default identity ([`MacroParams::default`]) at rest (template) and
//!   in `train_poses` poses drawn with `train_seed`
//! - `test-source.poseset`: the default identity in `test_poses` poses drawn with `test_seed`
//!   (a different stream): the poses to transfer
//! - `test-NN.poseset`, `NN = 00..`: test identity `NN` at rest (template) and in the same
//!   `test_poses` poses: the ground truth of transferring `test-source` pose `i` to identity
//!   `NN` is its pose `i`. Identities `00..close` are drawn with
//!   [`CLOSE_SIGMA`](super::CLOSE_SIGMA), the next `wide` with
//!   [`WIDE_SIGMA`](super::WIDE_SIGMA), from `identity_seed` ([`IdentitySampler`]).
//! - `ood-source.poseset`: the default identity in `ood_poses` out-of-distribution poses of
//!   [`SamplerKind::Wide`] (wider ranges, uniform angles) drawn with `ood_seed`
//! - `ood-NN.poseset`: test identity `NN` at rest and in the same out-of-distribution poses
//!   (ground truth of `ood-source`, as `test-NN` is of `test-source`)
//! - `benchmark.json`: the configuration, resolution, counts and every identity's parameters
//!
//! Every file is an npr-data pose cache ([`PoseSet::write_cache`]); all files share one face
//! list: the full body (`13380` vertices, `26756` faces) or, `reduced`, the
//! [`REDUCED_TOPOLOGY`] (`1229` vertices).

use std::path::{Path, PathBuf};
use std::time::Instant;

use glam::DMat3;
use rayon::prelude::*;

use super::identity_sampler::IdentitySampler;
use super::macros::MacroParams;
use super::model::{AnnyModel, BODY_VERTICES};
use super::pose_sampler::SamplerKind;
use super::retopology::{REDUCED_TOPOLOGY, Retopology};
use super::rig::Joints;
use crate::{DataError, PoseSet, Result};

pub use super::manifest::{
    BENCHMARK_SET, BenchmarkIdentity, BenchmarkManifest, BenchmarkSeeds, MANIFEST_FILE,
};

/// File extension of the benchmark's pose caches.
pub const EXTENSION: &str = "poseset";

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchmarkConfig {
    /// Training poses of the default identity (300).
    pub train_poses: usize,
    /// Test poses, shared by every test identity (300).
    pub test_poses: usize,
    /// Test identities close to the default (10).
    pub close: usize,
    /// Test identities with the wide spread (30).
    pub wide: usize,
    /// Seed of the training poses.
    pub train_seed: u64,
    /// Seed of the test poses.
    pub test_seed: u64,
    /// Seed of the test identities.
    pub identity_seed: u64,
    /// Out-of-distribution poses ([`SamplerKind::Wide`]), shared by every test identity (30).
    pub ood_poses: usize,
    /// Seed of the out-of-distribution poses.
    pub ood_seed: u64,
    /// Use the 1229-vertex [`REDUCED_TOPOLOGY`] instead of the full body.
    pub reduced: bool,
}

impl Default for BenchmarkConfig {
    fn default() -> Self {
        Self {
            train_poses: 300,
            test_poses: 300,
            close: 10,
            wide: 30,
            train_seed: 0x7261_696e,
            test_seed: 0x7465_7374,
            identity_seed: 0x6964_656e,
            ood_poses: 30,
            ood_seed: 0x7769_6465,
            reduced: false,
        }
    }
}

impl BenchmarkConfig {
    /// The `close + wide` test identities.
    pub fn identities(&self) -> Vec<MacroParams> {
        IdentitySampler::new(self.identity_seed).test_identities(self.close, self.wide)
    }

    /// The training poses (local rotations, [`AnnyModel::plausible_poses`] of
    /// [`SamplerKind::Main`]).
    pub fn train_rotations(&self, model: &AnnyModel) -> Result<Vec<Vec<DMat3>>> {
        Ok(model
            .plausible_poses(SamplerKind::Main, self.train_seed, self.train_poses)?
            .0)
    }

    /// The test poses (local rotations, [`AnnyModel::plausible_poses`] of
    /// [`SamplerKind::Main`]).
    pub fn test_rotations(&self, model: &AnnyModel) -> Result<Vec<Vec<DMat3>>> {
        Ok(model
            .plausible_poses(SamplerKind::Main, self.test_seed, self.test_poses)?
            .0)
    }

    /// The out-of-distribution poses (local rotations, [`AnnyModel::plausible_poses`] of
    /// [`SamplerKind::Wide`]).
    pub fn ood_rotations(&self, model: &AnnyModel) -> Result<Vec<Vec<DMat3>>> {
        Ok(model
            .plausible_poses(SamplerKind::Wide, self.ood_seed, self.ood_poses)?
            .0)
    }
}

/// The three pose streams of a benchmark: `#poses` rows of `#B` local rotations each.
#[derive(Clone, Debug)]
pub struct BenchmarkPoses {
    /// [`BenchmarkConfig::train_rotations`].
    pub train: Vec<Vec<DMat3>>,
    /// [`BenchmarkConfig::test_rotations`].
    pub test: Vec<Vec<DMat3>>,
    /// [`BenchmarkConfig::ood_rotations`].
    pub ood: Vec<Vec<DMat3>>,
}

/// One pose set to generate: the identity `params` at rest and in `poses`, saved as `stem`.
#[derive(Clone, Debug)]
pub struct SetSpec<'a> {
    /// File stem (`train`, `test-00`, …).
    pub stem: String,
    /// The identity.
    pub params: MacroParams,
    /// Its poses (local rotations).
    pub poses: &'a [Vec<DMat3>],
}

impl BenchmarkPoses {
    /// The poses of `config`.
    pub fn new(model: &AnnyModel, config: &BenchmarkConfig) -> Result<Self> {
        Ok(Self {
            train: config.train_rotations(model)?,
            test: config.test_rotations(model)?,
            ood: config.ood_rotations(model)?,
        })
    }

    /// The sets of a benchmark: `train`, `test-source` and `ood-source` of the default identity,
    /// then `test-NN` and `ood-NN` for each `(NN, identity)` of `tests`.
    pub fn sets(&self, tests: &[(usize, MacroParams)]) -> Vec<SetSpec<'_>> {
        let default = MacroParams::default();
        let mut out: Vec<SetSpec<'_>> = [
            ("train", &self.train),
            ("test-source", &self.test),
            ("ood-source", &self.ood),
        ]
        .into_iter()
        .map(|(stem, poses)| SetSpec {
            stem: stem.into(),
            params: default,
            poses,
        })
        .collect();
        for &(i, params) in tests {
            for (stem, poses) in [(test_stem(i), &self.test), (ood_stem(i), &self.ood)] {
                out.push(SetSpec {
                    stem,
                    params,
                    poses,
                });
            }
        }
        out
    }
}

/// The mesh a benchmark is generated on.
#[derive(Debug)]
pub enum Resolution {
    /// The full body, [`AnnyModel::body`].
    Full,
    /// A low-resolution topology.
    Reduced(Box<Retopology>),
}

impl Resolution {
    /// The resolution of `config` (loads and maps [`REDUCED_TOPOLOGY`] when reduced).
    pub fn of(model: &AnnyModel, config: &BenchmarkConfig) -> Result<Self> {
        Ok(if config.reduced {
            Self::Reduced(Box::new(Retopology::load(model, REDUCED_TOPOLOGY)?))
        } else {
            Self::Full
        })
    }

    /// Identity `params` at rest (template) and in each of `poses`, on this resolution.
    pub fn posed_set(
        &self,
        model: &AnnyModel,
        name: &str,
        params: &MacroParams,
        poses: &[Vec<DMat3>],
    ) -> Result<PoseSet> {
        let retopo = match self {
            Self::Full => return model.posed_set(name, params, poses),
            Self::Reduced(r) => r,
        };
        let all = model.identity_positions(params)?;
        let joints = Joints::new(model, &all)?;
        let rest_positions = retopo.map_positions(&all[..BODY_VERTICES])?;
        let rest = retopo
            .mesh()
            .with_positions(format!("{name} rest"), rest_positions)?;
        let meshes = poses
            .iter()
            .enumerate()
            .map(|(i, rot)| {
                let p = joints.pose(model.rig(), rest.positions(), retopo.weights(), rot)?;
                Ok(rest.with_positions(format!("{name} pose {i}"), p)?)
            })
            .collect::<Result<Vec<_>>>()?;
        PoseSet::new(name, rest, meshes)
    }
}

/// One file written.
#[derive(Clone, Debug, PartialEq)]
pub struct WrittenFile {
    /// Its path.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: u64,
}

/// What [`make_benchmark`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchmarkReport {
    /// Vertices of every mesh.
    pub vertices: usize,
    /// Faces of every mesh.
    pub faces: usize,
    /// The pose caches and `benchmark.json`.
    pub files: Vec<WrittenFile>,
    /// Wall-clock seconds.
    pub seconds: f64,
}

impl BenchmarkReport {
    /// Total bytes written.
    pub fn total_bytes(&self) -> u64 {
        self.files.iter().map(|f| f.bytes).sum()
    }
}

/// `test-NN.poseset` etc. inside `dir`.
pub fn file_path(dir: &Path, stem: &str) -> PathBuf {
    dir.join(format!("{stem}.{EXTENSION}"))
}

/// Stem of test identity `i` in the test poses.
pub fn test_stem(i: usize) -> String {
    format!("test-{i:02}")
}

/// Stem of test identity `i` in the out-of-distribution poses.
pub fn ood_stem(i: usize) -> String {
    format!("ood-{i:02}")
}

/// Stem of test identity `i` in the source's training poses (the paper's protocol transfers
/// training poses to the test identities).
pub fn train_stem(i: usize) -> String {
    format!("train-{i:02}")
}

/// Generates the benchmark of `config` into `out` (created if needed): the sets of
/// [`BenchmarkPoses::sets`] and every test identity in the training poses ([`train_stem`]);
/// identities are generated in parallel. Overwrites existing files.
pub fn make_benchmark(
    model: &AnnyModel,
    config: &BenchmarkConfig,
    out: &Path,
) -> Result<BenchmarkReport> {
    let start = Instant::now();
    std::fs::create_dir_all(out).map_err(DataError::io(out))?;
    let resolution = Resolution::of(model, config)?;
    let poses = BenchmarkPoses::new(model, config)?;
    let identities = config.identities();
    let tests: Vec<(usize, MacroParams)> = identities.iter().copied().enumerate().collect();
    let mut specs = poses.sets(&tests);
    specs.extend(tests.iter().map(|&(i, params)| SetSpec {
        stem: train_stem(i),
        params,
        poses: &poses.train,
    }));
    let written = specs
        .par_iter()
        .map(|spec| {
            let set = resolution.posed_set(model, &spec.stem, &spec.params, spec.poses)?;
            let path = file_path(out, &spec.stem);
            set.write_cache(&path)?;
            Ok((set.vertex_count(), set.face_count(), file_info(path)?))
        })
        .collect::<Result<Vec<_>>>()?;
    let manifest =
        BenchmarkManifest::new(config, &identities, written[0].0, written[0].1).write(out)?;
    let mut files: Vec<WrittenFile> = written.iter().map(|w| w.2.clone()).collect();
    files.push(file_info(manifest)?);
    Ok(BenchmarkReport {
        vertices: written[0].0,
        faces: written[0].1,
        files,
        seconds: start.elapsed().as_secs_f64(),
    })
}

fn file_info(path: PathBuf) -> Result<WrittenFile> {
    let bytes = std::fs::metadata(&path)
        .map_err(DataError::io(&path))?
        .len();
    Ok(WrittenFile { path, bytes })
}
