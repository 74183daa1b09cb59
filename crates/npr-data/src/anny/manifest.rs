//! `benchmark.json`, the manifest of a generated body benchmark: what was generated, how, and
//! which file holds which set. One type, written by [`super::benchmark::make_benchmark`] and
//! read by the evaluation protocols.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::benchmark::{BenchmarkConfig, EXTENSION, ood_stem, test_stem, train_stem};
use super::identity_sampler::{CLOSE_SIGMA, WIDE_SIGMA};
use super::macros::MacroParams;
use super::pose_sampler::SamplerKind;
use super::retopology::REDUCED_TOPOLOGY;
use crate::{DataError, EvalPoses, PoseSet, Result, TransferSet};

/// The manifest's file name inside a benchmark folder.
pub const MANIFEST_FILE: &str = "benchmark.json";

/// The name of a benchmark's [`TransferSet`] ([`BenchmarkManifest::transfer_set`]).
pub const BENCHMARK_SET: &str = "body-benchmark";

/// The manifest of a body benchmark folder. File names are relative to the folder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchmarkManifest {
    /// What wrote the folder.
    pub generator: String,
    /// Where the body model came from, with its licence.
    pub source: String,
    /// The mesh topology (the full body group or the reduced retopology).
    pub topology: String,
    /// Vertices of every mesh.
    pub vertices: usize,
    /// Faces of every mesh.
    pub faces: usize,
    /// Training poses of the source identity.
    pub train_poses: usize,
    /// Test poses, the same on the source and every test identity.
    pub test_poses: usize,
    /// Out-of-distribution poses (another sampler), likewise (0 in benchmarks made before
    /// the out-of-distribution sets, as are the other `ood` fields empty).
    #[serde(default)]
    pub ood_poses: usize,
    /// The out-of-distribution sampler in words.
    #[serde(default)]
    pub ood_sampler: String,
    /// Every seed of the generation.
    pub seeds: BenchmarkSeeds,
    /// The source identity's macro parameters.
    pub default_identity: MacroParams,
    /// The source identity's training poses.
    pub train: String,
    /// The source identity in the test poses.
    pub test_source: String,
    /// The source identity in the out-of-distribution poses.
    #[serde(default)]
    pub ood_source: String,
    /// The test identities, close ones first.
    pub test_identities: Vec<BenchmarkIdentity>,
}

/// The seeds a benchmark was generated with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BenchmarkSeeds {
    /// Training poses.
    pub train: u64,
    /// Test poses.
    pub test: u64,
    /// Test identities.
    pub identities: u64,
    /// Out-of-distribution poses.
    #[serde(default)]
    pub ood: u64,
}

/// One test identity of a benchmark.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BenchmarkIdentity {
    /// The identity in the test poses.
    pub file: String,
    /// The identity in the out-of-distribution poses.
    #[serde(default)]
    pub ood_file: String,
    /// The identity in the source's training poses (empty in benchmarks made before
    /// 2026-12-21).
    #[serde(default)]
    pub train_file: String,
    /// Its macro parameters.
    pub params: MacroParams,
    /// The standard deviation its parameters were drawn with around the source's: close
    /// ([`CLOSE_SIGMA`]) or wide ([`WIDE_SIGMA`]).
    pub spread: f64,
}

impl BenchmarkManifest {
    /// The manifest of a benchmark generated with `config`, whose test identities are
    /// `identities` (close first) and whose meshes have `vertices` and `faces`.
    pub fn new(
        config: &BenchmarkConfig,
        identities: &[MacroParams],
        vertices: usize,
        faces: usize,
    ) -> Self {
        let file = |stem: &str| format!("{stem}.{EXTENSION}");
        Self {
            generator: "npr-data anny::benchmark (cargo xtask make-body-benchmark)".into(),
            source: "anny 0.6.2 wheel, MakeHuman/MPFB2 assets (CC0 1.0)".into(),
            topology: if config.reduced {
                REDUCED_TOPOLOGY
            } else {
                "hm08 body group"
            }
            .into(),
            vertices,
            faces,
            train_poses: config.train_poses,
            test_poses: config.test_poses,
            ood_poses: config.ood_poses,
            ood_sampler: SamplerKind::Wide.description().into(),
            seeds: BenchmarkSeeds {
                train: config.train_seed,
                test: config.test_seed,
                identities: config.identity_seed,
                ood: config.ood_seed,
            },
            default_identity: MacroParams::default(),
            train: file("train"),
            test_source: file("test-source"),
            ood_source: file("ood-source"),
            test_identities: identities
                .iter()
                .enumerate()
                .map(|(i, &params)| BenchmarkIdentity {
                    file: file(&test_stem(i)),
                    ood_file: file(&ood_stem(i)),
                    train_file: file(&train_stem(i)),
                    params,
                    spread: if i < config.close {
                        CLOSE_SIGMA
                    } else {
                        WIDE_SIGMA
                    },
                })
                .collect(),
        }
    }

    /// Writes the manifest into the benchmark folder `dir` (atomically); returns its path.
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        let path = dir.join(MANIFEST_FILE);
        let json = serde_json::to_string_pretty(self).expect("the manifest serializes");
        npr_fs::write_bytes_atomically(&path, json.as_bytes())?;
        Ok(path)
    }

    /// Reads the manifest of the benchmark folder `dir`; fails with [`DataError::Missing`]
    /// (saying how to make one) when there is none, and with [`DataError::Parse`] naming the
    /// file when it is not a manifest.
    pub fn read(dir: &Path) -> Result<Self> {
        let path = dir.join(MANIFEST_FILE);
        if !path.is_file() {
            return Err(DataError::Missing {
                path,
                hint: "no body benchmark there; make it with `cargo xtask fetch-data && cargo \
                       xtask make-body-benchmark --reduced` (about 400 MB)"
                    .into(),
            });
        }
        let text = std::fs::read_to_string(&path).map_err(DataError::io(&path))?;
        serde_json::from_str(&text).map_err(|e| {
            DataError::parse(
                &path,
                e.line(),
                format!("not a body benchmark manifest: {e}; make the benchmark again"),
            )
        })
    }

    /// The benchmark in `dir` as one transfer set named `body-benchmark`: the source
    /// identity's training poses, its test poses (held out) with every test identity in them as
    /// references, in the manifest's order (close first), then, where the benchmark has the
    /// test identities in the training poses, the first `seen` training poses likewise (marked
    /// seen: the paper's protocol); and, when `out_of_distribution` and the benchmark has them,
    /// the out-of-distribution poses. Fails naming the file that is missing or unreadable.
    pub fn transfer_set(
        &self,
        dir: &Path,
        seen: usize,
        out_of_distribution: bool,
    ) -> Result<TransferSet> {
        let load = |file: &str| PoseSet::read_cache(dir.join(file));
        let targets = |file: fn(&BenchmarkIdentity) -> &str| {
            self.test_identities
                .iter()
                .map(|identity| load(file(identity)))
                .collect::<Result<Vec<_>>>()
        };
        let train = load(&self.train)?;
        let test = EvalPoses::new(load(&self.test_source)?, targets(|i| &i.file)?)?;
        let has_seen = !self.test_identities.is_empty()
            && self
                .test_identities
                .iter()
                .all(|i| !i.train_file.is_empty());
        let seen = if has_seen { seen.min(train.len()) } else { 0 };
        let (eval, held_out) = if seen > 0 {
            let first: Vec<usize> = (0..seen).collect();
            let seen_targets = self
                .test_identities
                .iter()
                .map(|i| load(&i.train_file)?.select(&first))
                .collect::<Result<Vec<_>>>()?;
            let (test_source, test_targets) = test.into_parts();
            let source = concat(&test_source, &train.select(&first)?)?;
            let targets = test_targets
                .iter()
                .zip(&seen_targets)
                .map(|(a, b)| concat(a, b))
                .collect::<Result<Vec<_>>>()?;
            let marks = (0..source.len()).map(|i| i < test_source.len()).collect();
            (EvalPoses::new(source, targets)?, marks)
        } else {
            let marks = vec![true; test.len()];
            (test, marks)
        };
        let mut set = TransferSet::new(BENCHMARK_SET, train).with_eval_marked(eval, held_out)?;
        if out_of_distribution && self.ood_poses > 0 {
            set = set.with_out_of_distribution(EvalPoses::new(
                load(&self.ood_source)?,
                targets(|i| &i.ood_file)?,
            )?)?;
        }
        Ok(set)
    }
}

/// The poses of `a` then those of `b` (same template), named after `a`.
fn concat(a: &PoseSet, b: &PoseSet) -> Result<PoseSet> {
    a.template().check_same_connectivity(b.template())?;
    let poses = a.poses().iter().chain(b.poses()).cloned().collect();
    PoseSet::new(a.name(), a.template().clone(), poses)
}
