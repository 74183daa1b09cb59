//! g∘h overfits one posed Fox frame (bundled glTF, ~290 vertices) with the small configuration.

mod common;

use std::sync::Mutex;
use std::time::Instant;

use candle_core::{Device, Tensor};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use npr_geom::ops::{FaceGradients, face_centroids};
use npr_nets::{NetsConfig, PoseNets, Tokens};
use npr_poisson::{NullSpace, PoissonSolver};

use common::{centred, fox_frame, mse, vertices_tensor};

/// The two overfits each use both cores; run side by side they take three times as long.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// Trains for `steps` Adam steps; returns (initial error, final error, seconds per step), the
/// error being the mean squared per-coordinate vertex error.
fn overfit(config: NetsConfig, steps: usize, lr: f64) -> (f32, f32, f64) {
    let _serial = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (template, pose) = fox_frame();
    let jacobian = config.variant == npr_nets::Variant::Jacobian;
    let (tokens, queries, solver, target) = if jacobian {
        let grads = FaceGradients::new(&template).unwrap();
        let solver = PoissonSolver::new(&template, NullSpace::default()).unwrap();
        let target = vertices_tensor(&centred(pose.positions()));
        (
            Tokens::faces(&grads, &pose).unwrap(),
            face_centroids(&template),
            Some(solver),
            target,
        )
    } else {
        let target = vertices_tensor(pose.positions());
        (
            Tokens::vertices(&pose),
            template.positions().to_vec(),
            None,
            target,
        )
    };
    // Length scales measured on the template at rest, as training does.
    let config = config.with_length_scales_of(&queries).unwrap();
    let nets = PoseNets::new(config, 42, &Device::Cpu).unwrap();
    let plan = nets.extractor().plan(&tokens, 0).unwrap();
    let predict = || -> Tensor {
        let latent = nets.extractor().forward(&tokens, &plan).unwrap();
        let out = nets.applier().forward(&latent, &queries).unwrap();
        match &solver {
            Some(s) => s.solve_tensor(&out).unwrap(),
            None => out,
        }
    };
    let before = mse(&predict(), &target);
    let params = ParamsAdamW {
        lr,
        weight_decay: 0.0,
        ..Default::default()
    };
    let mut opt = AdamW::new(nets.varmap().all_vars(), params).unwrap();
    let t = Instant::now();
    for _ in 0..steps {
        let loss = (predict() - &target)
            .unwrap()
            .sqr()
            .unwrap()
            .mean_all()
            .unwrap();
        opt.backward_step(&loss).unwrap();
    }
    let per_step = t.elapsed().as_secs_f64() / steps as f64;
    let after = mse(&predict(), &target);
    eprintln!(
        "{} variant: {} vertices, error {before:.3e} -> {after:.3e} ({:.0}x) in {steps} steps, {:.1} ms/step",
        if jacobian { "Jacobian" } else { "vertex" },
        template.vertex_count(),
        before / after,
        per_step * 1e3
    );
    (before, after, per_step)
}

#[test]
fn overfits_one_fox_frame_vertex_variant() {
    let (before, after, _) = overfit(
        NetsConfig::small().with_variant(npr_nets::Variant::Vertex),
        200,
        1e-3,
    );
    assert!(before / after >= 50.0, "error {before} -> {after}");
}

#[test]
fn overfits_one_fox_frame_jacobian_variant() {
    let (before, after, _) = overfit(NetsConfig::small(), 300, 1e-3);
    assert!(before / after >= 50.0, "error {before} -> {after}");
}
