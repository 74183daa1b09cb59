//! The small body data set committed under `assets/body/`, so training runs offline on a fresh
//! machine (MakeHuman/MPFB2 assets, CC0 1.0, via anny 0.6.2; see `assets/README.md`).
//!
//! A subset of the reduced body benchmark ([`crate::anny::benchmark`], default seeds), on the
//! 1229-vertex topology, positions rounded to f32 precision (relative error ≤ 6e-8) and stored
//! as gzip pose caches:
//!
//! | file | template | poses |
//! | --- | --- | --- |
//! | `train.poseset.gz` | default identity at rest | the first [`TRAIN_POSES`] training poses, then [`TRAIN_WIDE_POSES`] poses of the wide sampler drawn with [`TRAIN_WIDE_SEED`] |
//! | `test-source.poseset.gz` | default identity at rest | the first [`TEST_POSES`] test poses |
//! | `test-00.poseset.gz` | test identity 00 (close) at rest | the same test poses (ground truth) |
//! | `test-10.poseset.gz` | test identity 10 (first wide one) at rest | the same test poses |
//! | `ood-source.poseset.gz` | default identity at rest | the first [`OOD_POSES`] out-of-distribution poses ([`SamplerKind::Wide`]) |
//! | `ood-00.poseset.gz`, `ood-10.poseset.gz` | test identities 00 and 10 at rest | the same out-of-distribution poses (ground truth) |
//!
//! [`default_body`] returns them as one [`TransferSet`] named [`BODY_SET`]: training on
//! `train`, evaluating on the test poses (all held out) with the two identities as references,
//! and on the out-of-distribution poses likewise.
//!
//! Why the training set mixes two samplers: trained on main poses alone, the default's model
//! reconstructs the wide sampler's poses with 10× its held-out error (joints bent past any
//! training pose collapse); half main and half wide poses cut that error 3× and lower the
//! held-out error too, at the same steps (`docs/results.md`, "Pose coverage"), and 128 + 128
//! instead of 64 + 64 poses lower both errors again by a seventh and a quarter ("Training
//! knobs"); with the per-face Jacobian term, 128 + 256 instead of 128 + 128 keep the held-out
//! error (mean of three seeds) and lower the out-of-distribution one by a sixth ("The per-face
//! Jacobian term"). The wide
//! training poses are drawn with their own seed, so the out-of-distribution set stays unseen,
//! but it is then held out from a sampler the model was trained on: the check measures
//! generalization to new poses of the wide ranges, no longer extrapolation beyond them.
//!
//! `identities.json` lists the seeds and the two identities' parameters.
//! `cargo xtask make-body-benchmark --assets` regenerates it all. With the feature
//! `embedded-body` (default) the seven caches are compiled into the crate and
//! [`default_body`] decodes them from memory: a binary built from it runs anywhere.

use std::path::{Path, PathBuf};

use npr_geom::DVec3;

use crate::anny::benchmark::{
    BenchmarkConfig, BenchmarkPoses, Resolution, WrittenFile, ood_stem, test_stem,
};
use crate::anny::{AnnyModel, SamplerKind};
use crate::{DataError, EvalPoses, PoseSet, Result, TransferSet};

/// Training poses of the main sampler stored (the benchmark's first ones).
pub const TRAIN_POSES: usize = 128;
/// Training poses of the wide sampler ([`SamplerKind::Wide`]) stored after them.
pub const TRAIN_WIDE_POSES: usize = 256;
/// Seed of the wide training poses (not the benchmark's out-of-distribution seed).
pub const TRAIN_WIDE_SEED: u64 = 0x7472_7764;
/// Test poses stored per identity.
pub const TEST_POSES: usize = 16;
/// Out-of-distribution poses stored per identity.
pub const OOD_POSES: usize = 16;
/// Test identities stored (indices into the benchmark's 40).
pub const TEST_IDENTITIES: [usize; 2] = [0, 10];
/// The name of the embedded body's [`TransferSet`].
pub const BODY_SET: &str = "body";

fn gz_path(dir: &Path, stem: &str) -> PathBuf {
    dir.join(format!("{stem}.poseset.gz"))
}

/// The committed files, compiled into the crate (feature `embedded-body`, on by default: about
/// 5.7 MB), so a binary finds them wherever it runs, without the repository beside it.
#[cfg(feature = "embedded-body")]
mod files {
    /// `(stem, gzip cache)` of every set of the embedded body.
    pub(super) const SETS: [(&str, &[u8]); 7] = [
        (
            "train",
            include_bytes!("../../../assets/body/train.poseset.gz"),
        ),
        (
            "test-source",
            include_bytes!("../../../assets/body/test-source.poseset.gz"),
        ),
        (
            "test-00",
            include_bytes!("../../../assets/body/test-00.poseset.gz"),
        ),
        (
            "test-10",
            include_bytes!("../../../assets/body/test-10.poseset.gz"),
        ),
        (
            "ood-source",
            include_bytes!("../../../assets/body/ood-source.poseset.gz"),
        ),
        (
            "ood-00",
            include_bytes!("../../../assets/body/ood-00.poseset.gz"),
        ),
        (
            "ood-10",
            include_bytes!("../../../assets/body/ood-10.poseset.gz"),
        ),
    ];
}

/// The embedded body, decoded from the files compiled into the crate (`assets/body/` of the
/// repository when it was built; feature `embedded-body`).
#[cfg(feature = "embedded-body")]
pub fn default_body() -> Result<TransferSet> {
    assemble(|stem| {
        let (_, bytes) = files::SETS
            .iter()
            .find(|(s, _)| *s == stem)
            .expect("every stem of the embedded body is compiled in");
        PoseSet::from_cache_gz_bytes(format!("assets/body/{stem}.poseset.gz (embedded)"), bytes)
    })
}

/// Loads the sets from a folder laid out as `assets/body/` (for example one that
/// [`write_default_body`] wrote).
pub fn load_from(dir: &Path) -> Result<TransferSet> {
    assemble(|stem| {
        let path = gz_path(dir, stem);
        if !path.is_file() {
            return Err(DataError::Missing {
                path,
                hint: "the embedded body is committed under assets/body/; regenerate it with \
                       `cargo xtask make-body-benchmark --assets`"
                    .into(),
            });
        }
        PoseSet::read_cache_gz(path)
    })
}

/// The body's sets, each read by `read(stem)`.
fn assemble(read: impl Fn(&str) -> Result<PoseSet>) -> Result<TransferSet> {
    let identities = |stem: fn(usize) -> String| {
        TEST_IDENTITIES
            .iter()
            .map(|&i| read(&stem(i)))
            .collect::<Result<_>>()
    };
    TransferSet::new(BODY_SET, read("train")?)
        .with_eval(EvalPoses::new(
            read("test-source")?,
            identities(test_stem)?,
        )?)?
        .with_out_of_distribution(EvalPoses::new(read("ood-source")?, identities(ood_stem)?)?)
}

/// The set with every coordinate rounded to the nearest f32.
fn rounded(set: &PoseSet) -> Result<PoseSet> {
    let round = |m: &npr_geom::TriMesh| {
        let p: Vec<DVec3> = m
            .positions()
            .iter()
            .map(|p| p.as_vec3().as_dvec3())
            .collect();
        m.with_positions(m.name().to_owned(), p)
    };
    let poses = set
        .poses()
        .iter()
        .map(round)
        .collect::<npr_geom::Result<Vec<_>>>()?;
    PoseSet::new(set.name(), round(set.template())?, poses)
}

/// The benchmark configuration the embedded sets are drawn with (reduced topology, default
/// seeds, [`TRAIN_POSES`], [`TEST_POSES`] and [`OOD_POSES`]).
pub fn config() -> BenchmarkConfig {
    BenchmarkConfig {
        train_poses: TRAIN_POSES,
        test_poses: TEST_POSES,
        ood_poses: OOD_POSES,
        reduced: true,
        ..BenchmarkConfig::default()
    }
}

/// The embedded body's poses (local rotations): the benchmark's of [`config`], with the
/// [`TRAIN_WIDE_POSES`] wide poses of [`TRAIN_WIDE_SEED`] after the main training poses.
pub fn poses(model: &AnnyModel) -> Result<BenchmarkPoses> {
    let mut poses = BenchmarkPoses::new(model, &config())?;
    let (wide, _) = model.plausible_poses(SamplerKind::Wide, TRAIN_WIDE_SEED, TRAIN_WIDE_POSES)?;
    poses.train.extend(wide);
    Ok(poses)
}

/// Generates the embedded sets from the model into `dir`.
pub fn write_default_body(model: &AnnyModel, dir: &Path) -> Result<Vec<WrittenFile>> {
    std::fs::create_dir_all(dir).map_err(DataError::io(dir))?;
    let config = config();
    let resolution = Resolution::of(model, &config)?;
    let poses = poses(model)?;
    let identities = config.identities();
    let tests: Vec<_> = TEST_IDENTITIES
        .iter()
        .map(|&i| (i, identities[i]))
        .collect();
    let mut out = Vec::new();
    let ids: Vec<_> = TEST_IDENTITIES
        .iter()
        .map(|&i| {
            serde_json::json!({
                "file": format!("{}.poseset.gz", test_stem(i)),
                "ood_file": format!("{}.poseset.gz", ood_stem(i)),
                "benchmark_index": i,
                "params": identities[i],
            })
        })
        .collect();
    let manifest = dir.join("identities.json");
    let json = serde_json::to_string_pretty(&serde_json::json!({
        "source": "anny 0.6.2 wheel, MakeHuman/MPFB2 assets (CC0 1.0); cargo xtask make-body-benchmark --assets",
        "seeds": {
            "train": config.train_seed, "test": config.test_seed,
            "identities": config.identity_seed, "ood": config.ood_seed,
            "train_wide": TRAIN_WIDE_SEED,
        },
        "train_samplers": [
            format!("{TRAIN_POSES} poses of {}", SamplerKind::Main.description()),
            format!("{TRAIN_WIDE_POSES} poses of {}", SamplerKind::Wide.description()),
        ],
        "ood_source": "ood-source.poseset.gz",
        "ood_sampler": SamplerKind::Wide.description(),
        "test_identities": ids,
    }))
    .expect("JSON values serialize");
    std::fs::write(&manifest, json).map_err(DataError::io(&manifest))?;
    for spec in poses.sets(&tests) {
        let set = rounded(&resolution.posed_set(model, &spec.stem, &spec.params, spec.poses)?)?;
        let path = gz_path(dir, &spec.stem);
        set.write_cache_gz(&path)?;
        let bytes = std::fs::metadata(&path)
            .map_err(DataError::io(&path))?
            .len();
        out.push(WrittenFile { path, bytes });
    }
    Ok(out)
}
