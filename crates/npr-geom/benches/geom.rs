//! Hot paths of npr-geom: farthest point sampling, kNN, operator assembly, face Jacobians, and
//! the morph-target glTF export of a motion sequence.
//!
//! The inputs are generated tori (see `npr_geom::primitives::torus`), identical to the OBJ files
//! `cargo xtask export-bench-meshes` writes for the peer script `scripts/bench/geom_peers.py`, so
//! both sides measure the same data. Run everything with `bash scripts/bench/geom.sh`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use npr_geom::io::gltf::{MorphExportOptions, morph_animation_glb};
use npr_geom::ops::{FaceGradients, FaceJacobians, GradLayout, cotmatrix};
use npr_geom::primitives::torus;
use npr_geom::sampling::{KnnIndex, farthest_point_sampling};

/// A benchmark torus with `major · minor` vertices and twice as many faces; the parameters must
/// match `BENCH_TORI` in xtask, which writes the same meshes for the peer script.
fn mesh(major: usize, minor: usize) -> npr_geom::TriMesh {
    torus(major, minor, 1.0, 0.35, 0.1, 1).expect("valid torus")
}

fn fps(c: &mut Criterion) {
    let small = mesh(64, 64);
    let large = mesh(250, 200);
    let mut g = c.benchmark_group("fps");
    g.sample_size(20);
    g.bench_function("1024_of_4096", |b| {
        b.iter(|| farthest_point_sampling(black_box(small.positions()), 1024, 0).unwrap())
    });
    g.bench_function("4096_of_50k", |b| {
        b.iter(|| farthest_point_sampling(black_box(large.positions()), 4096, 0).unwrap())
    });
    g.finish();
}

fn knn(c: &mut Criterion) {
    let large = mesh(250, 200);
    let mut g = c.benchmark_group("knn");
    g.sample_size(20);
    g.bench_function("build_and_query_16_of_50k_in_50k", |b| {
        b.iter(|| {
            let index = KnnIndex::new(black_box(large.positions())).unwrap();
            index.query(large.positions(), 16).unwrap()
        })
    });
    g.finish();
}

fn assembly(c: &mut Criterion) {
    let mut g = c.benchmark_group("assembly");
    g.sample_size(20);
    for (name, major, minor) in [("10kf", 100, 50), ("100kf", 250, 200)] {
        let m = mesh(major, minor);
        g.bench_function(format!("grad_{name}"), |b| {
            b.iter(|| {
                FaceGradients::new(black_box(&m))
                    .unwrap()
                    .matrix(GradLayout::Blocked)
            })
        });
        g.bench_function(format!("cotmatrix_{name}"), |b| {
            b.iter(|| cotmatrix(black_box(&m)).unwrap())
        });
        let grads = FaceGradients::new(&m).unwrap();
        g.bench_function(format!("jacobians_{name}"), |b| {
            b.iter(|| FaceJacobians::of_pose(&grads, black_box(&m)).unwrap())
        });
    }
    g.finish();
}

fn export(c: &mut Criterion) {
    // 48 frames (two seconds at 24 fps) of a 10k-vertex torus bending about the x axis.
    let base = mesh(100, 100);
    let frames: Vec<_> = (0..48)
        .map(|k| {
            let angle = 0.02 * k as f64;
            let positions = base
                .positions()
                .iter()
                .map(|p| {
                    let (sin, cos) = (angle * p.x).sin_cos();
                    npr_geom::DVec3::new(p.x, cos * p.y - sin * p.z, sin * p.y + cos * p.z)
                })
                .collect();
            base.with_positions(format!("frame {k}"), positions)
                .expect("same vertex count")
        })
        .collect();
    let options = MorphExportOptions {
        frame_rate: 24.0,
        ..MorphExportOptions::default()
    };
    let mut g = c.benchmark_group("export");
    g.sample_size(20);
    g.bench_function("glb_48_frames_of_10k", |b| {
        b.iter(|| morph_animation_glb(black_box(&base), black_box(&frames), &options).unwrap())
    });
    g.finish();
}

criterion_group!(benches, fps, knn, assembly, export);
criterion_main!(benches);
