//! One training step (forward in train mode, cross-entropy, backward, Adam with decoupled weight
//! decay; what `train_classifier` runs per batch) of 64 images and one inference batch of 128
//! images (evaluation mode) of the default ResNet-18 (ImageNet stem, width 64, 64 by 64 inputs,
//! 16 classes). Run with `cargo bench -p npr-vision --bench resnet` on a quiet machine;
//! `scripts/bench/resnet_torch.py` times the same step in PyTorch.

use std::hint::black_box;
use std::time::Duration;

use candle_core::{DType, Device, ModuleT, Tensor};
use candle_nn::VarMap;
use criterion::Criterion;
use npr_nets::{Adam, AdamConfig, SeededInit};
use npr_vision::{ResNet18, ResNet18Config};

/// The allocator of the binaries that run the networks (npr, xtask): with glibc's, every freed
/// block of a large op is unmapped and faulted in again.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

const CLASSES: usize = 16;

fn bench(c: &mut Criterion) {
    let device = Device::Cpu;
    let config = ResNet18Config::new(CLASSES);
    let s = config.input_size;
    let varmap = VarMap::new();
    let net = ResNet18::new(config, SeededInit::var_builder(&varmap, 0, &device)).unwrap();
    let mut adam = Adam::new(&varmap, AdamConfig::default()).unwrap();
    let batch = |n: usize| {
        let x = Tensor::randn(0f32, 1.0, (n, 3, s, s), &device).unwrap();
        let labels: Vec<u32> = (0..n as u32).map(|i| i % CLASSES as u32).collect();
        (x, Tensor::new(labels.as_slice(), &device).unwrap())
    };
    let (x, y) = batch(64);
    let mut group = c.benchmark_group("resnet18_64px");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    group.bench_function("train_step_batch64", |b| {
        b.iter(|| {
            let logits = net.forward_t(&x, true).unwrap();
            let loss = candle_nn::loss::cross_entropy(&logits, &y).unwrap();
            let grads = loss.backward().unwrap();
            adam.step(&grads, 1e-3).unwrap();
            black_box(loss.to_dtype(DType::F32).unwrap());
        })
    });
    let (x, _) = batch(128);
    group.bench_function("inference_batch128", |b| {
        b.iter(|| black_box(net.forward_t(&x, false).unwrap().to_vec2::<f32>().unwrap()))
    });
    group.finish();
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c);
    c.final_summary();
}
