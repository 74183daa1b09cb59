//! Hot paths of npr-geom: farthest point sampling, kNN, closest points on a mesh, opposite
//! points across thin parts, operator assembly and face Jacobians
//! (the morph-target glTF export is npr-io's bench).
//!
//! The inputs are generated tori (see `npr_geom::primitives::torus`), identical to the OBJ files
//! `cargo xtask export-bench-meshes` writes for the peer script `scripts/bench/geom_peers.py`, so
//! both sides measure the same data. Run everything with `bash scripts/bench/geom.sh`.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use npr_geom::ops::{FaceGradients, FaceJacobians, GradLayout, cotmatrix};
use npr_geom::primitives::{slab, torus};
use npr_geom::sampling::{
    ClosestPointIndex, KnnIndex, THIN_PART, farthest_point_sampling, opposite_points,
};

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

/// The body retopology's query: every vertex of a coarse mesh near a fine one (here a coarser
/// torus of the same shape, whose vertices lie off the fine surface), after building the BVH.
fn closest_points(c: &mut Criterion) {
    let fine = mesh(250, 200);
    let coarse = mesh(40, 30);
    let mut g = c.benchmark_group("closest_points");
    g.sample_size(20);
    g.bench_function("build_50k_and_query_1200", |b| {
        b.iter(|| ClosestPointIndex::new(black_box(&fine)).closest_all(coarse.positions()))
    });
    g.finish();
}

/// The α thickness term's set-up on a target of the elephant's size: a thin slab of 45,602
/// vertices and 91,200 faces, every vertex paired with the sheet across (BVH build included).
fn opposite(c: &mut Criterion) {
    let flap = slab(150, 1.0, 0.02).unwrap();
    let mut g = c.benchmark_group("opposite_points");
    g.sample_size(10);
    g.bench_function("slab_45k_vertices", |b| {
        b.iter(|| opposite_points(black_box(&flap), THIN_PART))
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

criterion_group!(benches, fps, knn, closest_points, opposite, assembly);
criterion_main!(benches);
