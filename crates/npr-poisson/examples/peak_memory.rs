//! Builds the solver of a generated 100k-vertex torus and solves 8 poses forward and backward in
//! f32, for measuring peak memory (no dense `#V by #V` matrix is ever formed). The inputs alone
//! (8 posed meshes, 8 × 200k f32 Jacobians, 8 × 200k f32 Jacobian gradients) are about 130 MB.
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

/// Peak resident memory so far (`VmHWM`), as reported by the kernel.
fn peak() -> String {
    std::fs::read_to_string("/proc/self/status")
        .unwrap_or_default()
        .lines()
        .find(|l| l.starts_with("VmHWM"))
        .map_or_else(
            || "unknown".into(),
            |l| l.split_whitespace().skip(1).collect::<Vec<_>>().join(" "),
        )
}

fn main() {
    let t = Instant::now();
    let template = common::torus(400, 250);
    let poses: Vec<_> = (0..8)
        .map(|i| common::deform(&template, 0.1 * i as f64))
        .collect();
    let grads = FaceGradients::new(&template).unwrap();
    // Pose by pose, so that the f64 Jacobians of all poses never exist at once.
    let jac: Vec<f32> = poses
        .iter()
        .flat_map(|p| FaceJacobians::of_pose(&grads, p).unwrap().to_f32_flat())
        .collect();
    drop(grads);
    eprintln!(
        "mesh and 8 f32 Jacobian fields: {:.2?}, peak RSS {}",
        t.elapsed(),
        peak()
    );
    let t = Instant::now();
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    eprintln!(
        "{solver:?}: built in {:.2?}, peak RSS {}",
        t.elapsed(),
        peak()
    );
    let t = Instant::now();
    let v = solver.solve_flat_to_vec(&jac).unwrap();
    let g = solver.adjoint_flat_to_vec(&v).unwrap();
    eprintln!(
        "8 poses forward + adjoint: {:.2?} ({} vertex values, {} gradient values), peak RSS {}",
        t.elapsed(),
        v.len(),
        g.len(),
        peak()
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
