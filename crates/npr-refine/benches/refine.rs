//! One fit step of α (refine, decode with the frozen h and the Poisson solve, loss, backward,
//! Adam) on the synthetic torus problem of the tests, Jacobian variant; and the two gradient
//! paths of a step (`GradientPath`) at the small configuration's real widths on targets of the
//! lion's and the elephant's size; and the thickness term's value and gradient on an
//! elephant-sized thin slab with its top sheet pushed through the bottom one.

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{Criterion, criterion_group, criterion_main};
use npr_geom::primitives::torus;
use npr_nets::NetsConfig;
use npr_refine::{FitOptions, Fitter, GradientPath, ThicknessTerm};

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

fn gradient_paths(c: &mut Criterion) {
    // A lion-sized and an elephant-sized target (14,400 and 85,200 faces).
    for (rings, sides) in [(120, 60), (300, 142)] {
        let p = common::problem_of(
            NetsConfig::small(),
            2,
            torus(rings, sides, 0.3, 0.14, 0.05, 2).unwrap(),
        );
        let fitter = Fitter::new(
            &p.nets,
            &p.latents,
            &p.target,
            common::options(&p, u64::MAX),
            None,
        )
        .unwrap();
        let mut group = c.benchmark_group(format!(
            "gradients (small config, torus {} faces, batch 2)",
            2 * rings * sides
        ));
        group.sample_size(10);
        for path in [GradientPath::WholeGraph, GradientPath::Blocked] {
            group.bench_function(format!("{path:?}"), |b| {
                b.iter(|| fitter.gradients_along(&[0, 1], path).unwrap())
            });
        }
        group.finish();
    }
}

fn thickness(c: &mut Criterion) {
    let flap = npr_geom::primitives::slab(150, 1.0, 0.02).unwrap();
    let device = candle_core::Device::Cpu;
    let term = ThicknessTerm::new(&flap, &device).unwrap();
    let crossed: Vec<npr_geom::DVec3> = flap
        .positions()
        .iter()
        .map(|p| {
            if p.z > 0.0 {
                *p - npr_geom::DVec3::Z * 0.03
            } else {
                *p
            }
        })
        .collect();
    let v = candle_core::Var::from_tensor(&npr_nets::positions_tensor(&crossed, &device).unwrap())
        .unwrap();
    c.bench_function(
        "thickness term + backward (slab 45k vertices, all crossed)",
        |b| b.iter(|| term.penalty(v.as_tensor()).unwrap().backward().unwrap()),
    );
}

criterion_group!(benches, fit_step, gradient_paths, thickness);
criterion_main!(benches);
