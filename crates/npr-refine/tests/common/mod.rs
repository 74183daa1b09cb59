//! A tiny synthetic refinement problem: a torus source bent into a few poses, networks of a
//! few thousand parameters whose pose applier is given a non-zero output layer (as training would
//! leave it), and a thicker, finer torus as the target.

#![allow(dead_code)]

use candle_core::{Device, Tensor};
use npr_geom::ops::{FaceGradients, face_centroids};
use npr_geom::primitives::torus;
use npr_geom::{DVec3, TriMesh};
use npr_nets::{NetsConfig, PoseLatent, PoseNets, SamplingFrame, Tokens};
use npr_refine::{FitOptions, RefineTarget};

/// The source template: 16 × 8 vertices, 256 faces.
pub fn source() -> TriMesh {
    torus(16, 8, 0.3, 0.1, 0.05, 1).unwrap()
}

/// The target template: a thicker torus at another resolution (20 × 8, 320 faces).
pub fn target_mesh() -> TriMesh {
    torus(20, 8, 0.3, 0.14, 0.05, 2).unwrap()
}

/// Pose `i`: the torus bent about the y axis by an angle growing with x.
pub fn pose(template: &TriMesh, i: usize) -> TriMesh {
    let amount = 0.4 + 0.35 * i as f64;
    let positions: Vec<DVec3> = template
        .positions()
        .iter()
        .map(|p| {
            let a = amount * p.x;
            DVec3::new(
                p.x * a.cos() - p.z * a.sin(),
                p.y,
                p.x * a.sin() + p.z * a.cos(),
            )
        })
        .collect();
    template
        .with_positions(format!("pose {i}"), positions)
        .unwrap()
}

/// Networks small enough for a test: 16 keypoints of 16 channels.
pub fn config(jacobian: bool) -> NetsConfig {
    let mut c = NetsConfig::small();
    c.extractor.max_input_tokens = None;
    c.extractor.token_width = 8;
    c.extractor.latent_dim = 16;
    c.extractor.mid_points = 48;
    c.extractor.keypoints = 16;
    c.extractor.k_block = 8;
    c.extractor.k_down = 8;
    c.applier.latent_dim = 16;
    c.applier.width = 16;
    c.applier.head_width = 16;
    c.applier.head_blocks = 1;
    if !jacobian {
        c = c.with_variant(npr_nets::Variant::Vertex);
    }
    c
}

/// Everything a fit needs.
pub struct Problem {
    /// g and h.
    pub nets: PoseNets,
    /// The latents of the source poses.
    pub latents: Vec<PoseLatent>,
    /// The target.
    pub target: RefineTarget,
}

/// `poses` latents of the bent source, networks seeded with 3, the applier's zero output layer
/// replaced by a small deterministic one (so h depends on the latent and gradients reach α).
pub fn problem(jacobian: bool, poses: usize) -> Problem {
    problem_sampled(jacobian, poses, SamplingFrame::Posed)
}

/// [`problem`] with g sampling its keypoints in `sampling`'s frame.
pub fn problem_sampled(jacobian: bool, poses: usize, sampling: SamplingFrame) -> Problem {
    let mut config = config(jacobian);
    config.extractor.sampling = sampling;
    problem_of(config, poses, target_mesh())
}

/// [`problem`] with networks of `config` (its variant decides tokens and target) and
/// `target` as the target template.
pub fn problem_of(config: NetsConfig, poses: usize, target: TriMesh) -> Problem {
    let jacobian = config.variant == npr_nets::Variant::Jacobian;
    let source = source();
    let rest = if jacobian {
        face_centroids(&source)
    } else {
        source.positions().to_vec()
    };
    let config = config.with_length_scales_of(&rest).unwrap();
    let nets = PoseNets::new(config, 3, &Device::Cpu).unwrap();
    for (name, var) in nets.varmap().data().lock().unwrap().iter() {
        if name.starts_with("applier.out.") {
            let n = var.elem_count();
            let values: Vec<f32> = (0..n)
                .map(|i| 0.05 * (1.7 * i as f32 + 0.3).sin())
                .collect();
            var.set(&Tensor::from_vec(values, var.shape(), &Device::Cpu).unwrap())
                .unwrap();
        }
    }
    let grads = FaceGradients::new(&source).unwrap();
    let latents = (0..poses)
        .map(|i| {
            let posed = pose(&source, i);
            let tokens = if jacobian {
                Tokens::faces(&grads, &posed).unwrap()
            } else {
                Tokens::vertices(&posed)
            };
            let tokens = tokens.with_rest(rest.clone()).unwrap();
            nets.extractor().extract(&tokens, 0).unwrap()
        })
        .collect();
    let target = if jacobian {
        RefineTarget::jacobian(target).unwrap()
    } else {
        RefineTarget::vertex(target).unwrap()
    };
    Problem {
        nets,
        latents,
        target,
    }
}

/// The default options for the problem's networks with `steps` steps.
pub fn options(p: &Problem, steps: u64) -> FitOptions {
    FitOptions {
        steps,
        ..FitOptions::for_nets(p.nets.config())
    }
}

/// Every value of a tensor as bits.
pub fn bits(t: &Tensor) -> Vec<u32> {
    t.flatten_all()
        .unwrap()
        .to_vec1::<f32>()
        .unwrap()
        .into_iter()
        .map(f32::to_bits)
        .collect()
}

/// Every parameter of a parameter map as (name, bits), sorted by name.
pub fn parameter_bits(varmap: &candle_nn::VarMap) -> Vec<(String, Vec<u32>)> {
    let mut all: Vec<(String, Vec<u32>)> = varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(n, v)| (n.clone(), bits(v.as_tensor())))
        .collect();
    all.sort();
    all
}

/// The largest absolute value of a tensor.
pub fn max_abs(t: &Tensor) -> f32 {
    t.abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}
