//! PMD of a 100k-vertex mesh pair (the evaluation loops run it per transferred pose).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use npr_eval::VertexErrors;
use npr_geom::DVec3;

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

criterion_group!(benches, eval);
criterion_main!(benches);
