//! One training step (forward, Poisson solve, backward, Adam) and one transfer (extract, decode,
//! map back) on the embedded body (1229 vertices, 2454 faces), small configuration, both
//! variants. Run with `cargo bench -p npr-pipeline` on a quiet machine.

use std::time::Duration;

use candle_core::Device;
use criterion::{Criterion, criterion_group, criterion_main};
use npr_data::TransferSet;
use npr_pipeline::{TargetTemplate, TrainOptions, Trainer, Variant};

fn pipeline(c: &mut Criterion) {
    let body = npr_data::embedded::default_body().expect("assets/body is committed");
    let data = TransferSet::new(
        "body",
        body.train().select(&(0..8).collect::<Vec<_>>()).unwrap(),
    );
    let test = body.eval().expect("the embedded body has test poses");
    let out = tempfile::tempdir().unwrap();
    let mut group = c.benchmark_group("pipeline_small_body");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(8));
    for variant in Variant::ALL {
        let options = TrainOptions {
            steps: u64::MAX,
            ..TrainOptions::small(variant)
        };
        let dir = out.path().join(variant.name());
        let mut trainer = Trainer::new(&data, options, &dir, true, &Device::Cpu).unwrap();
        group.bench_function(format!("train_step_{variant}"), |b| {
            b.iter(|| trainer.train_step().unwrap())
        });
        let model = trainer.model().clone();
        let target = TargetTemplate::new(test.targets()[0].template(), variant).unwrap();
        let pose = &test.source().poses()[0];
        group.bench_function(format!("transfer_{variant}"), |b| {
            b.iter(|| model.transfer(pose, &target).unwrap())
        });
        group.bench_function(format!("prepare_target_{variant}"), |b| {
            b.iter(|| TargetTemplate::new(test.targets()[0].template(), variant).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, pipeline);
criterion_main!(benches);
