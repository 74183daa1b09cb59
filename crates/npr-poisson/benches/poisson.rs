//! Benchmarks of npr-poisson: factorization, solves of 1 and 8 Jacobian fields, and a candle
//! forward + backward pass.
//!
//! ```text
//! cargo bench -p npr-poisson --bench poisson
//! ```
//!
//! Meshes: the Sumner cat (7207 vertices) and elephant (42321, unpacked once into
//! `target/shared-data/`) when `../shared/data` exists, and a generated 100k-vertex torus.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Duration;

use candle_core::{Device, Tensor, Var};
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use npr_geom::TriMesh;
use npr_geom::ops::{FaceGradients, FaceJacobians};
use npr_poisson::{NullSpace, PoissonSolver};

/// `(name, template, 8 poses)` of every benchmark mesh that is available.
fn meshes() -> Vec<(&'static str, TriMesh, Vec<TriMesh>)> {
    let mut out = Vec::new();
    if let Some((t, p)) = common::sumner_set("cat") {
        out.push(("cat", t, p[..8].to_vec()));
    }
    if let Some((t, p)) = common::elephant() {
        out.push(("elephant", t, p[..8].to_vec()));
    }
    let torus = common::torus(400, 250);
    let poses = (0..8)
        .map(|i| common::deform(&torus, 0.1 * i as f64))
        .collect();
    out.push(("torus100k", torus, poses));
    out
}

fn flat_jacobians(template: &TriMesh, poses: &[TriMesh]) -> Vec<f64> {
    let grads = FaceGradients::new(template).unwrap();
    FaceJacobians::of_poses(&grads, poses)
        .unwrap()
        .iter()
        .flat_map(|j| j.as_flat().iter().copied())
        .collect()
}

fn benches(c: &mut Criterion) {
    let meshes = meshes();
    for (name, template, poses) in &meshes {
        let n = template.vertex_count();
        let mut group = c.benchmark_group(format!("poisson/{name}"));
        group
            .sample_size(if n > 20_000 { 10 } else { 30 })
            .warm_up_time(Duration::from_secs(1))
            .measurement_time(Duration::from_secs(if n > 20_000 { 6 } else { 3 }));
        group.bench_function("factorize (PoissonSolver::new)", |b| {
            b.iter(|| PoissonSolver::new(template, NullSpace::PinVertexZero).unwrap())
        });
        let solver = PoissonSolver::new(template, NullSpace::PinVertexZero).unwrap();
        let jac = flat_jacobians(template, poses);
        let per_pose = 9 * template.face_count();
        for batch in [1, 8] {
            let mut out = vec![0.0; batch * 3 * n];
            group.bench_function(format!("solve {batch} pose(s), f64 J -> V"), |b| {
                b.iter(|| {
                    solver
                        .solve_flat(&jac[..batch * per_pose], &mut out)
                        .unwrap()
                })
            });
            let rows = solver.system_matrix().nrows();
            let rhs: Vec<f64> = common::Rng::new(batch as u64).vec(3 * batch * rows);
            group.bench_function(format!("system solve, {} columns", 3 * batch), |b| {
                b.iter_batched_ref(
                    || rhs.clone(),
                    |x| solver.solve_system_in_place(x).unwrap(),
                    BatchSize::LargeInput,
                )
            });
        }
        group.finish();
    }
}

/// Forward + backward through the candle operation at about 7k vertices (the cat, or a generated
/// 7200-vertex torus without the shared data).
fn candle_bench(c: &mut Criterion) {
    let template = common::sumner_set("cat").map_or_else(|| common::torus(120, 60), |(t, _)| t);
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    let pose = common::deform(&template, 0.5);
    let j32: Vec<f32> = flat_jacobians(&template, &[pose])
        .iter()
        .map(|&x| x as f32)
        .collect();
    let j = Var::from_tensor(
        &Tensor::from_vec(j32, (1, template.face_count(), 3, 3), &Device::Cpu).unwrap(),
    )
    .unwrap();
    let mut group = c.benchmark_group(format!("poisson/candle {} V", template.vertex_count()));
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(3));
    group.bench_function("f32 forward", |b| {
        b.iter(|| solver.solve_tensor(j.as_tensor()).unwrap())
    });
    group.bench_function("f32 forward + backward", |b| {
        b.iter(|| {
            let v = solver.solve_tensor(j.as_tensor()).unwrap();
            let grads = v.sqr().unwrap().sum_all().unwrap().backward().unwrap();
            grads.get(j.as_tensor()).unwrap().dims().len()
        })
    });
    group.finish();
}

criterion_group!(poisson, benches, candle_bench);
criterion_main!(poisson);
