//! One fit step of α (refine, decode with the frozen h and the Poisson solve, loss, backward,
//! Adam) on the synthetic torus problem of the tests, Jacobian variant.

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{Criterion, criterion_group, criterion_main};
use npr_refine::{FitOptions, Fitter};

fn fit_step(c: &mut Criterion) {
    let p = common::problem(true, 4);
    let options = FitOptions {
        batch: 2,
        ..common::options(&p, u64::MAX)
    };
    let mut fitter = Fitter::new(&p.nets, &p.latents, &p.target, options, None).unwrap();
    c.bench_function("fit step (torus 320 faces, batch 2)", |b| {
        b.iter(|| fitter.train_step().unwrap())
    });
}

criterion_group!(benches, fit_step);
criterion_main!(benches);
