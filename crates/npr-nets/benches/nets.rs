//! Forward and forward+backward of the pose extractor g and the pose applier h, for the small
//! and the default configuration, on generated tori of 2k and 14k faces (face tokens, Jacobian
//! output). Run with `cargo bench -p npr-nets` on a quiet machine.

use std::hint::black_box;
use std::time::Duration;

use candle_core::{Device, Tensor};
use criterion::{Criterion, criterion_group, criterion_main};
use npr_geom::ops::{FaceGradients, face_centroids};
use npr_geom::primitives::torus;
use npr_geom::{DVec3, UnitCubeTransform};
use npr_nets::{NetsConfig, PoseLatent, PoseNets, Tokens};

struct Case {
    tokens: Tokens,
    queries: Vec<DVec3>,
}

/// A unit-cube torus with `2·n²` faces; its own tokens (the Jacobians are the tangent
/// projectors, which costs the same as any pose).
fn case(n: usize) -> Case {
    let mesh = torus(n, n, 1.0, 0.35, 0.1, 1).expect("valid torus");
    let mesh = UnitCubeTransform::of_mesh(&mesh)
        .and_then(|t| t.apply_mesh(&mesh))
        .expect("normalizes");
    let grads = FaceGradients::new(&mesh).expect("gradients");
    Case {
        tokens: Tokens::faces(&grads, &mesh).expect("tokens"),
        queries: face_centroids(&mesh),
    }
}

fn squared_sum(t: &Tensor) -> Tensor {
    t.sqr().unwrap().sum_all().unwrap()
}

fn nets(c: &mut Criterion) {
    let cases = [("2k", case(32)), ("14k", case(84))];
    for (config_name, config) in [
        ("small", NetsConfig::small()),
        ("default", NetsConfig::default()),
    ] {
        let nets = PoseNets::new(config, 0, &Device::Cpu).expect("builds");
        let (g, h) = (nets.extractor(), nets.applier());
        let mut group = c.benchmark_group(format!("nets_{config_name}"));
        group
            .sample_size(10)
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(5));
        for (faces, case) in &cases {
            let plan = g.plan(case.tokens.positions(), 0).expect("plan");
            group.bench_function(format!("g_forward_{faces}"), |b| {
                b.iter(|| g.forward(black_box(&case.tokens), &plan).unwrap())
            });
            group.bench_function(format!("g_forward_backward_{faces}"), |b| {
                b.iter(|| {
                    let z = g.forward(&case.tokens, &plan).unwrap();
                    let loss = (squared_sum(z.features()) + squared_sum(z.global())).unwrap();
                    loss.backward().unwrap()
                })
            });
            let z = g.forward(&case.tokens, &plan).unwrap();
            let z = PoseLatent::new(
                z.keypoints().detach(),
                z.features().detach(),
                z.global().detach(),
                config.extractor.latent_dim,
            )
            .unwrap();
            group.bench_function(format!("h_forward_{faces}"), |b| {
                b.iter(|| h.forward(black_box(&z), &case.queries).unwrap())
            });
            group.bench_function(format!("h_forward_backward_{faces}"), |b| {
                b.iter(|| {
                    squared_sum(&h.forward(&z, &case.queries).unwrap())
                        .backward()
                        .unwrap()
                })
            });
        }
        group.finish();
    }
}

criterion_group!(benches, nets);
criterion_main!(benches);
