//! End-to-end behaviour of the cascade on tiny synthetic latent sets: it learns two separated
//! modes (and, for anchored latents, the per-anchor layout), samples reproducibly, stores and
//! reloads, and resumes training bit for bit.

/// candle allocates a buffer per op; mimalloc reuses them (see the workspace `Cargo.toml`).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

use candle_core::{DType, Device, Tensor};
use candle_nn::VarMap;
use npr_diffusion::{
    CheckpointPolicy, DenoiserConfig, DiffusionConfig, DiffusionError, LatentDiffusion, Prediction,
    SampleOptions, Sampler, ScheduleConfig, Standardization, TrainOptions, Trainer, train,
};
use npr_nets::{NetsConfig, PoseExtractor, PoseLatent, SeededInit};

const K: usize = 4;
const D: usize = 4;
const SHIFT: f32 = 0.5;

/// Fixed rest positions of the `K` keypoints.
fn anchor(k: usize) -> [f32; 3] {
    let a = k as f32 * std::f32::consts::FRAC_PI_2;
    [0.1 * a.cos(), 0.3 * a.sin(), 0.1 * (k as f32 - 1.5)]
}

/// Latent `i` of the two-mode set: every keypoint at its anchor moved by `±SHIFT` along x (mode
/// by the parity of `i`) plus a small jitter, features `±1` by mode.
fn two_modes(n: usize, anchored: bool) -> Vec<PoseLatent> {
    let dev = Device::Cpu;
    (0..n)
        .map(|i| {
            let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
            let jitter = |j: usize| 0.02 * ((i * 13 + j * 7) as f32 * 1.3).sin();
            let z: Vec<f32> = (0..K)
                .flat_map(|k| {
                    let a = anchor(k);
                    [
                        a[0] + sign * SHIFT + jitter(3 * k),
                        a[1] + jitter(3 * k + 1),
                        a[2] + jitter(3 * k + 2),
                    ]
                })
                .collect();
            let h: Vec<f32> = (0..K * D).map(|j| sign + 0.05 * jitter(j + 40)).collect();
            let latent = PoseLatent::new(
                Tensor::from_vec(z, (K, 3), &dev).unwrap(),
                Tensor::from_vec(h, (K, D), &dev).unwrap(),
                Tensor::zeros(D, DType::F32, &dev).unwrap(),
                D,
            )
            .unwrap();
            if anchored {
                let a: Vec<f32> = (0..K).flat_map(anchor).collect();
                latent
                    .with_anchors(Tensor::from_vec(a, (K, 3), &dev).unwrap())
                    .unwrap()
            } else {
                latent
            }
        })
        .collect()
}

fn tiny_options(steps: u64) -> TrainOptions {
    let denoiser = DenoiserConfig {
        width: 32,
        depth: 2,
        heads: 2,
        mlp_hidden: 64,
        time_features: 16,
    };
    TrainOptions {
        config: DiffusionConfig {
            keypoint_denoiser: denoiser,
            feature_denoiser: denoiser,
            schedule: ScheduleConfig::default(),
            standardization: Standardization::PerChannel,
            prediction: Prediction::Noise,
        },
        steps,
        batch: 16,
        lr: 2e-3,
        lr_final: 1e-4,
        seed: 11,
        ..TrainOptions::small()
    }
}

/// A pose extractor with latents of `D` channels, for the global code of samples.
fn extractor() -> PoseExtractor {
    let mut config = NetsConfig::small().extractor;
    config.latent_dim = D;
    let varmap = VarMap::new();
    PoseExtractor::new(
        npr_nets::Variant::Jacobian,
        config,
        SeededInit::var_builder(&varmap, 0, &Device::Cpu),
    )
    .unwrap()
}

fn rows(t: &Tensor) -> Vec<Vec<f32>> {
    t.to_vec2().unwrap()
}

fn bits(latents: &[PoseLatent]) -> Vec<u32> {
    latents
        .iter()
        .flat_map(|l| {
            [l.keypoints(), l.features(), l.global()]
                .map(|t| t.flatten_all().unwrap().to_vec1::<f32>().unwrap())
                .concat()
        })
        .map(f32::to_bits)
        .collect()
}

/// Trains on the two-mode set and checks that samples fall in both modes and nowhere between:
/// every sample's keypoints sit at their anchors shifted by `±SHIFT` (one sign per sample), its
/// features have the sign of its mode, and anchored samples carry the training anchors.
fn learns_both_modes(anchored: bool, standardization: Standardization, prediction: Prediction) {
    let data = two_modes(32, anchored);
    // Velocity prediction learns this toy more slowly: at 800 steps one keypoint of one of the
    // 40 samples lay 0.32 from its mode (slack 0.3), still on its mode's side.
    let steps = match prediction {
        Prediction::Noise => 800,
        Prediction::Velocity => 1200,
    };
    let mut options = tiny_options(steps);
    options.config.standardization = standardization;
    options.config.prediction = prediction;
    let trained = train(&data, options, None, |_| {}).unwrap();
    let log = &trained.log;
    let early: f32 = log[..50].iter().map(|l| l.keypoints + l.features).sum();
    let late: f32 = log[log.len() - 50..]
        .iter()
        .map(|l| l.keypoints + l.features)
        .sum();
    // A velocity target keeps an irreducible part at high noise (v → −x_0 where x_t carries no
    // signal: the data's variance, about 1 per value), so its loss falls by less.
    let fall = match prediction {
        Prediction::Noise => 0.5,
        Prediction::Velocity => 0.75,
    };
    assert!(late < fall * early, "loss {early} -> {late}");

    let g = extractor();
    let options = SampleOptions {
        seed: 5,
        ..SampleOptions::default()
    };
    let samples = trained.model.sample(40, &options, &g, |_| {}).unwrap();
    let mut modes = [0usize; 2];
    for (s, latent) in samples.iter().enumerate() {
        let z = rows(latent.keypoints());
        // x relative to the keypoint's own anchor (anchored), or raw x (the anchors' mean x is
        // 0; an unanchored model generates the keypoints as a set, in no particular order).
        let offsets: Vec<f32> = (0..K)
            .map(|k| z[k][0] - if anchored { anchor(k)[0] } else { 0.0 })
            .collect();
        let mean = offsets.iter().sum::<f32>() / K as f32;
        let sign = mean.signum();
        let slack = if anchored { 0.3 } else { 0.35 };
        assert!(
            (mean - sign * SHIFT).abs() < 0.2
                && offsets.iter().all(|o| (o - sign * SHIFT).abs() < slack),
            "sample {s}: x offsets {offsets:?} are not all at {}",
            sign * SHIFT
        );
        let h = rows(latent.features());
        assert!(
            h.iter().flatten().all(|v| (v - sign).abs() < 0.5),
            "sample {s}: features {h:?} do not match its mode {sign}"
        );
        modes[usize::from(sign > 0.0)] += 1;
        match latent.separate_anchors() {
            Some(a) => {
                assert!(anchored);
                assert_eq!(rows(a), rows(data[0].separate_anchors().unwrap()));
            }
            None => assert!(!anchored),
        }
        let global = g.global_code(latent.features()).unwrap();
        assert_eq!(
            rows(&global.unsqueeze(0).unwrap()),
            rows(&latent.global().unsqueeze(0).unwrap())
        );
    }
    assert!(
        modes.iter().all(|&m| m >= 8),
        "modes {modes:?} of 40 samples"
    );

    // Deterministic DDIM is not checked here: on this tiny model (800 steps) it leaves some
    // samples between the modes even with all 1000 steps (the probability-flow ODE has no noise
    // to correct the network's errors); DDPM's ancestral noise does.
}

#[test]
fn learns_two_modes_without_anchors() {
    learns_both_modes(false, Standardization::PerChannel, Prediction::Noise);
}

#[test]
fn learns_two_modes_per_anchor() {
    learns_both_modes(true, Standardization::PerChannel, Prediction::Noise);
}

#[test]
fn learns_two_modes_standardized_per_anchor() {
    learns_both_modes(true, Standardization::PerAnchor, Prediction::Noise);
}

#[test]
fn learns_two_modes_predicting_velocity() {
    learns_both_modes(true, Standardization::PerAnchor, Prediction::Velocity);
}

/// Per-anchor standardization needs anchors; without them it is refused naming the fix.
#[test]
fn per_anchor_standardization_needs_anchors() {
    let mut options = tiny_options(2);
    options.config.standardization = Standardization::PerAnchor;
    match train(&two_modes(4, false), options, None, |_| {}) {
        Err(DiffusionError::InvalidOption { field, message }) => {
            assert_eq!(field, "standardization");
            assert!(message.contains("per-channel"), "{message}");
        }
        r => panic!("expected InvalidOption, got {:?}", r.map(|_| ())),
    }
}

/// The same seed gives the same latents bit for bit (also after a save and load), another seed
/// other latents.
#[test]
fn sampling_is_reproducible_and_stored_models_sample_the_same() {
    let data = two_modes(8, true);
    let trained = train(&data, tiny_options(20), None, |_| {}).unwrap();
    let g = extractor();
    let options = SampleOptions {
        sampler: Sampler::Ddim { steps: 20 },
        seed: 3,
        batch: 4,
        ..SampleOptions::default()
    };
    let a = trained.model.sample(6, &options, &g, |_| {}).unwrap();
    let b = trained.model.sample(6, &options, &g, |_| {}).unwrap();
    assert_eq!(bits(&a), bits(&b));
    let other = SampleOptions { seed: 4, ..options };
    assert_ne!(
        bits(&a),
        bits(&trained.model.sample(6, &other, &g, |_| {}).unwrap())
    );

    let dir = tempfile::tempdir().unwrap();
    trained.model.save(dir.path()).unwrap();
    let loaded = LatentDiffusion::load(dir.path(), &Device::Cpu).unwrap();
    assert_eq!(loaded.shape(), trained.model.shape());
    assert_eq!(
        bits(&a),
        bits(&loaded.sample(6, &options, &g, |_| {}).unwrap())
    );
    assert!(matches!(
        LatentDiffusion::load(&dir.path().join("missing"), &Device::Cpu),
        Err(DiffusionError::BadCheckpoint { .. })
    ));
}

/// Both samplers end on the clamped clean estimate, so `clip` bounds every standardized value
/// of the samples; a bound that is not positive is refused by name.
#[test]
fn clip_bounds_the_standardized_samples() {
    let data = two_modes(8, true);
    let trained = train(&data, tiny_options(20), None, |_| {}).unwrap();
    for sampler in [Sampler::Ddim { steps: 10 }, Sampler::Ddpm] {
        let options = SampleOptions {
            sampler,
            clip: 0.25,
            ..SampleOptions::default()
        };
        let (z, h) = trained
            .model
            .sample_standardized(0..3, &options, |_, _, _| {})
            .unwrap();
        for t in [z, h] {
            let max = t.abs().unwrap().flatten_all().unwrap().max(0).unwrap();
            let max = max.to_scalar::<f32>().unwrap();
            assert!(max <= 0.25 + 1e-6, "{sampler:?}: {max}");
        }
    }
    for clip in [0.0, -1.0, f64::NAN] {
        let options = SampleOptions {
            clip,
            ..SampleOptions::default()
        };
        match trained
            .model
            .sample_standardized(0..1, &options, |_, _, _| {})
        {
            Err(DiffusionError::InvalidOption { field, .. }) => assert_eq!(field, "clip"),
            r => panic!(
                "clip {clip}: expected InvalidOption, got {:?}",
                r.map(|_| ())
            ),
        }
    }
}

/// A run killed after step 25 with checkpoints every 10 resumes from step 20 and ends with the
/// weights and log of an uninterrupted run, bit for bit; a resume with other options is refused.
#[test]
fn resume_is_exact() {
    let data = two_modes(8, false);
    let options = tiny_options(40);
    let straight = train(&data, options, None, |_| {}).unwrap();

    let dir = tempfile::tempdir().unwrap();
    let policy = CheckpointPolicy {
        dir: dir.path().join("checkpoint"),
        every: 10,
        fresh: false,
    };
    let mut killed = Trainer::new(&data, options, Some(policy.clone())).unwrap();
    killed.run_until(25, |_| {}).unwrap();
    drop(killed);
    let resumed = train(&data, options, Some(policy.clone()), |_| {}).unwrap();
    assert_eq!(resumed.resumed_from, 20);
    assert_eq!(resumed.log, straight.log);
    let weights = |m: &LatentDiffusion| -> Vec<(String, Vec<u32>)> {
        let data = m.varmap().data().lock().unwrap();
        let mut all: Vec<_> = data
            .iter()
            .map(|(n, v)| {
                let values = v
                    .as_tensor()
                    .flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap();
                (n.clone(), values.into_iter().map(f32::to_bits).collect())
            })
            .collect();
        all.sort();
        all
    };
    assert_eq!(weights(&resumed.model), weights(&straight.model));

    let other = TrainOptions {
        lr: 1e-3,
        ..options
    };
    match Trainer::new(&data, other, Some(policy.clone())) {
        Err(DiffusionError::ResumeMismatch {
            field: "options", ..
        }) => {}
        r => panic!("expected ResumeMismatch, got {r:?}"),
    }
    let fewer = &data[..7];
    match Trainer::new(fewer, options, Some(policy)) {
        Err(DiffusionError::ResumeMismatch { field, .. }) => assert!(field.starts_with("latents")),
        r => panic!("expected ResumeMismatch, got {r:?}"),
    }
}
