//! PMD of a 100k-vertex mesh pair, flip counts and self-intersections of an 85k-face pose (the
//! evaluation loops run them per transferred pose).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use npr_eval::{FlipCounter, VertexErrors, flipped_faces, self_intersections};
use npr_geom::DVec3;
use npr_geom::primitives::torus;

fn eval(c: &mut Criterion) {
    let n = 100_000;
    let a: Vec<DVec3> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.001;
            DVec3::new(t.sin(), t.cos(), t * 0.01)
        })
        .collect();
    let b: Vec<DVec3> = a.iter().map(|p| *p * 1.01 + DVec3::splat(0.2)).collect();
    c.bench_function("vertex_errors_100k", |bench| {
        bench.iter(|| VertexErrors::between_points(("a", black_box(&a)), ("b", &b)).unwrap())
    });
}

fn flips(c: &mut Criterion) {
    // 300 × 142 torus: 42,600 vertices, 85,200 faces; the pose twists it about the x axis by up
    // to 1.5 rad across its width and moves it.
    let template = torus(300, 142, 1.0, 0.3, 0.1, 7).unwrap();
    let posed = template
        .with_positions(
            "twisted",
            template
                .positions()
                .iter()
                .map(|p| {
                    let (s, c) = (1.5 * p.x / 1.3).sin_cos();
                    DVec3::new(p.x + 2.0, c * p.y - s * p.z, s * p.y + c * p.z - 1.0)
                })
                .collect(),
        )
        .unwrap();
    let counter = FlipCounter::new(&template);
    c.bench_function("flip_report_85k_faces", |bench| {
        bench.iter(|| counter.report(black_box(&posed)).unwrap())
    });
    c.bench_function("flipped_faces_85k_faces_with_setup", |bench| {
        bench.iter(|| flipped_faces(&template, black_box(&posed)).unwrap())
    });
    // The same 85k faces with the tube's jitter: the broad phase's cells are full, few pairs
    // cross (the elephant's size).
    c.bench_function("self_intersections_85k_faces", |bench| {
        bench.iter(|| self_intersections(black_box(&posed)))
    });
}

/// FID and KID at the size of one target's table cell: 2048-d Inception features of 600 renders
/// against 600 (deterministic pseudo-random values; the cost does not depend on them).
fn image_metrics(c: &mut Criterion) {
    let rows = |n: usize, salt: u64| -> Vec<Vec<f32>> {
        (0..n)
            .map(|i| {
                (0..2048)
                    .map(|j| {
                        let h = (i as u64 * 2654435761 + j as u64 * 40503 + salt) % 1000;
                        h as f32 / 1000.0
                    })
                    .collect()
            })
            .collect()
    };
    let x = npr_eval::Features::from_rows("x", &rows(600, 1)).unwrap();
    let y = npr_eval::Features::from_rows("y", &rows(600, 2)).unwrap();
    let mut group = c.benchmark_group("image_metrics");
    group.sample_size(10);
    group.bench_function("fid_2048d_600_vs_600", |bench| {
        bench.iter(|| npr_eval::fid(black_box(&x), black_box(&y)).unwrap())
    });
    group.bench_function("kid_2048d_600_vs_600_100_subsets", |bench| {
        bench.iter(|| {
            npr_eval::kid(
                black_box(&x),
                black_box(&y),
                &npr_eval::KidOptions::default(),
            )
            .unwrap()
        })
    });
    group.finish();
}

criterion_group!(benches, eval, flips, image_metrics);
criterion_main!(benches);
