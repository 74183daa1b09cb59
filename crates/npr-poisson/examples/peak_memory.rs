//! Builds the solver of a generated 100k-vertex torus and solves 8 poses, for measuring peak
//! memory (no dense `#V by #V` matrix is ever formed):
//!
//! ```text
//! cargo build --release -p npr-poisson --example peak_memory
//! /usr/bin/time -v target/release/examples/peak_memory
//! ```

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::Instant;

use npr_geom::ops::{FaceGradients, FaceJacobians};
use npr_poisson::{NullSpace, PoissonSolver};

fn main() {
    let t = Instant::now();
    let template = common::torus(400, 250);
    let poses: Vec<_> = (0..8)
        .map(|i| common::deform(&template, 0.1 * i as f64))
        .collect();
    let grads = FaceGradients::new(&template).unwrap();
    let jac: Vec<f32> = FaceJacobians::of_poses(&grads, &poses)
        .unwrap()
        .iter()
        .flat_map(|j| j.to_f32_flat())
        .collect();
    drop(grads);
    eprintln!("mesh and 8 f32 Jacobian fields: {:.2?}", t.elapsed());
    let t = Instant::now();
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    eprintln!("{solver:?}: built in {:.2?}", t.elapsed());
    let t = Instant::now();
    let v = solver.solve_flat_to_vec(&jac).unwrap();
    let g = solver.adjoint_flat_to_vec(&v).unwrap();
    eprintln!(
        "8 poses forward + adjoint: {:.2?} ({} vertex values, {} gradient values)",
        t.elapsed(),
        v.len(),
        g.len()
    );
    let worst = poses
        .iter()
        .enumerate()
        .map(|(b, pose)| {
            let solved: Vec<_> = v
                [b * 3 * template.vertex_count()..(b + 1) * 3 * template.vertex_count()]
                .chunks_exact(3)
                .map(|p| npr_geom::DVec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
                .collect();
            common::max_error_up_to_translation(pose.positions(), &solved) / common::size(pose)
        })
        .fold(0.0, f64::max);
    eprintln!("relative max error (f32 output): {worst:.2e}");
}
