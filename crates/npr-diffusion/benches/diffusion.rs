//! The hot paths of the diffusion model at the CPU default sizes (K = 100 keypoints, D = 64,
//! [`DiffusionConfig::small`]): one training step (both denoisers forward and backward, Adam)
//! at batch 16, and one reverse step of sampling (one network evaluation) for 64 samples.

use candle_core::{Device, Tensor};
use criterion::{Criterion, criterion_group, criterion_main};
use npr_diffusion::{LatentDiffusion, LatentSet, TrainOptions, Trainer};
use npr_nets::PoseLatent;

const K: usize = 100;
const D: usize = 64;

fn latents(n: usize) -> Vec<PoseLatent> {
    let dev = Device::Cpu;
    (0..n)
        .map(|i| {
            let z: Vec<f32> = (0..K * 3)
                .map(|j| ((i * 31 + j) as f32 * 0.37).sin() * 0.4)
                .collect();
            let h: Vec<f32> = (0..K * D)
                .map(|j| ((i * 17 + j) as f32 * 0.11).cos())
                .collect();
            PoseLatent::new(
                Tensor::from_vec(z, (K, 3), &dev).unwrap(),
                Tensor::from_vec(h, (K, D), &dev).unwrap(),
                Tensor::zeros(D, candle_core::DType::F32, &dev).unwrap(),
                D,
            )
            .unwrap()
        })
        .collect()
}

fn train_step(c: &mut Criterion) {
    let options = TrainOptions {
        steps: u64::MAX,
        ..TrainOptions::small()
    };
    let mut trainer = Trainer::new(&latents(16), options, None).unwrap();
    c.bench_function("train step (K 100, D 64, batch 16, both stages)", |b| {
        b.iter(|| trainer.train_step().unwrap())
    });
}

fn sampling_step(c: &mut Criterion) {
    let set = LatentSet::new(&latents(4)).unwrap();
    let model = LatentDiffusion::new(TrainOptions::small().config, &set, 0).unwrap();
    let dev = Device::Cpu;
    let z = Tensor::randn(0f32, 1.0, (64, K, 3), &dev).unwrap();
    let h = Tensor::randn(0f32, 1.0, (64, K, D), &dev).unwrap();
    let t = vec![500; 64];
    c.bench_function("sampling step, keypoints (64 samples)", |b| {
        b.iter(|| model.keypoint_noise(&z, &t).unwrap().detach())
    });
    c.bench_function("sampling step, features (64 samples)", |b| {
        b.iter(|| model.feature_noise(&h, &z, &t).unwrap().detach())
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = train_step, sampling_step
}
criterion_main!(benches);
