//! Shapes, order invariance, gradients, seeding and checkpoints.

mod common;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use npr_geom::DVec3;
use npr_geom::ops::{FaceGradients, face_centroids};
use npr_nets::layers::{NormKind, Pooling};
use npr_nets::{NetsConfig, NetsError, PoseLatent, PoseNets, TokenKind, Tokens};
use rand::SeedableRng;
use rand::seq::SliceRandom;

use common::{fox_frame, vertices_tensor};

fn tokens_for(kind: TokenKind) -> (Tokens, Vec<DVec3>) {
    let (template, pose) = fox_frame();
    match kind {
        TokenKind::Faces => {
            let grads = FaceGradients::new(&template).unwrap();
            (
                Tokens::faces(&grads, &pose).unwrap(),
                face_centroids(&template),
            )
        }
        TokenKind::Vertices => (Tokens::vertices(&pose), template.positions().to_vec()),
    }
}

#[test]
fn output_shapes_small_and_default() {
    for config in [
        NetsConfig::small(),
        NetsConfig::small().vertex_variant(),
        NetsConfig::default(),
    ] {
        let nets = PoseNets::new(config, 1, &Device::Cpu).unwrap();
        let (tokens, queries) = tokens_for(config.extractor.tokens);
        let latent = nets.extractor().extract(&tokens, 0).unwrap();
        let (k, d) = (config.extractor.keypoints, config.extractor.latent_dim);
        assert_eq!(latent.keypoints().dims(), [k, 3]);
        assert_eq!(latent.features().dims(), [k, d]);
        assert_eq!(latent.global().dims(), [d]);
        let out = nets.applier().forward(&latent, &queries).unwrap();
        match config.extractor.tokens {
            TokenKind::Faces => assert_eq!(out.dims(), [queries.len(), 3, 3]),
            TokenKind::Vertices => assert_eq!(out.dims(), [queries.len(), 3]),
        }
    }
}

#[test]
fn zero_initialized_head_starts_at_the_template() {
    let config = NetsConfig::small().vertex_variant();
    let nets = PoseNets::new(config, 2, &Device::Cpu).unwrap();
    let (tokens, queries) = tokens_for(TokenKind::Vertices);
    let latent = nets.extractor().extract(&tokens, 0).unwrap();
    let out = nets.applier().forward(&latent, &queries).unwrap();
    assert_eq!(common::mse(&out, &vertices_tensor(&queries)), 0.0);
}

/// Every max-abs difference between two tensors of the same shape.
fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar()
        .unwrap()
}

#[test]
fn latent_does_not_depend_on_token_order() {
    for (kind, subsample) in [
        (TokenKind::Faces, None),
        (TokenKind::Faces, Some(400)),
        (TokenKind::Vertices, None),
    ] {
        let mut config = NetsConfig::small();
        config.extractor.tokens = kind;
        config.extractor.max_input_tokens = subsample;
        let nets = PoseNets::new(config, 3, &Device::Cpu).unwrap();
        let (tokens, _) = tokens_for(kind);
        let c = kind.channels();
        let mut perm: Vec<usize> = (0..tokens.len()).collect();
        perm.shuffle(&mut rand_chacha::ChaCha8Rng::seed_from_u64(7));
        let permuted = Tokens::from_parts(
            kind,
            perm.iter().map(|&i| tokens.positions()[i]).collect(),
            perm.iter()
                .flat_map(|&i| tokens.features()[i * c..(i + 1) * c].iter().copied())
                .collect(),
        )
        .unwrap();
        // FPS starts at the same physical token: token 5 now sits where perm maps it.
        let start = 5;
        let moved = perm.iter().position(|&i| i == start).unwrap();
        let a = nets.extractor().extract(&tokens, start).unwrap();
        let b = nets.extractor().extract(&permuted, moved).unwrap();
        assert_eq!(max_diff(a.keypoints(), b.keypoints()), 0.0, "{kind:?}");
        let df = max_diff(a.features(), b.features());
        let dg = max_diff(a.global(), b.global());
        assert!(
            df < 1e-4 && dg < 1e-4,
            "{kind:?} {subsample:?}: features {df}, global {dg}"
        );
    }
}

#[test]
fn global_code_is_recomputable() {
    let nets = PoseNets::new(NetsConfig::small(), 4, &Device::Cpu).unwrap();
    let (tokens, _) = tokens_for(TokenKind::Faces);
    let latent = nets.extractor().extract(&tokens, 0).unwrap();
    let again = latent.recompute_global(nets.extractor()).unwrap();
    assert_eq!(max_diff(latent.global(), again.global()), 0.0);
    let bad = PoseLatent::new(
        latent.keypoints().clone(),
        latent.features().clone(),
        Tensor::zeros(3, DType::F32, &Device::Cpu).unwrap(),
        64,
    );
    assert!(matches!(bad, Err(NetsError::LatentShape { .. })));
}

/// Runs one Adam step (the zero-initialized last layer blocks every other gradient until it
/// moves), then checks that a second backward pass reaches every parameter.
fn assert_every_parameter_learns(config: NetsConfig) {
    let nets = PoseNets::new(config, 5, &Device::Cpu).unwrap();
    let (template, pose) = fox_frame();
    let (tokens, queries) = tokens_for(config.extractor.tokens);
    let plan = nets.extractor().plan(tokens.positions(), 0).unwrap();
    let target = match config.extractor.tokens {
        TokenKind::Faces => {
            let grads = FaceGradients::new(&template).unwrap();
            let j = npr_geom::ops::FaceJacobians::of_pose(&grads, &pose)
                .unwrap()
                .to_f32_flat();
            Tensor::from_vec(j, (queries.len(), 3, 3), &Device::Cpu).unwrap()
        }
        TokenKind::Vertices => vertices_tensor(pose.positions()),
    };
    let loss = || {
        let latent = nets.extractor().forward(&tokens, &plan).unwrap();
        let out = nets.applier().forward(&latent, &queries).unwrap();
        (out - &target).unwrap().sqr().unwrap().mean_all().unwrap()
    };
    let vars: Vec<Var> = nets.varmap().all_vars();
    let mut opt = AdamW::new(
        vars,
        ParamsAdamW {
            lr: 1e-2,
            weight_decay: 0.0,
            ..Default::default()
        },
    )
    .unwrap();
    opt.backward_step(&loss()).unwrap();
    let grads = loss().backward().unwrap();
    let data = nets.varmap().data().lock().unwrap();
    let mut names: Vec<&String> = data.keys().collect();
    names.sort();
    let dead: Vec<&String> = names
        .into_iter()
        .filter(|n| {
            grads.get(data[*n].as_tensor()).is_none_or(|g| {
                g.abs()
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap()
                    == 0.0
            })
        })
        .collect();
    assert!(dead.is_empty(), "parameters without gradient: {dead:?}");
}

#[test]
fn gradients_reach_every_parameter() {
    assert_every_parameter_learns(NetsConfig::small());
    assert_every_parameter_learns(NetsConfig::small().vertex_variant());
    let mut other = NetsConfig::small();
    other.extractor.norm = NormKind::Instance;
    other.extractor.pooling = Pooling::Max;
    assert_every_parameter_learns(other);
}

/// Every parameter (sorted by name) and the latent of a fixed input, flattened.
fn weights_and_latent(seed: u64, tokens: &Tokens) -> (Vec<(String, Vec<f32>)>, Vec<f32>) {
    let nets = PoseNets::new(NetsConfig::small(), seed, &Device::Cpu).unwrap();
    let mut weights: Vec<(String, Vec<f32>)> = nets
        .varmap()
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(n, v)| (n.clone(), v.flatten_all().unwrap().to_vec1().unwrap()))
        .collect();
    weights.sort_by(|a, b| a.0.cmp(&b.0));
    let latent = nets.extractor().extract(tokens, 0).unwrap();
    let out = Tensor::cat(
        &[
            latent.features().flatten_all().unwrap(),
            latent.global().clone(),
        ],
        0,
    )
    .unwrap();
    (weights, out.to_vec1().unwrap())
}

#[test]
fn same_seed_same_weights_and_outputs() {
    let (tokens, _) = tokens_for(TokenKind::Faces);
    let (wa, za) = weights_and_latent(11, &tokens);
    let (wb, zb) = weights_and_latent(11, &tokens);
    let (wc, zc) = weights_and_latent(12, &tokens);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert!(
        wa.iter()
            .zip(&wb)
            .all(|(a, b)| a.0 == b.0 && bits(&a.1) == bits(&b.1))
    );
    assert_eq!(bits(&za), bits(&zb));
    assert_ne!(wa, wc);
    assert_ne!(za, zc);
}

#[test]
fn checkpoint_round_trips_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nets.safetensors");
    let nets = PoseNets::new(NetsConfig::small(), 13, &Device::Cpu).unwrap();
    nets.save(&path).unwrap();
    let loaded = PoseNets::load(&path, &Device::Cpu).unwrap();
    assert_eq!(loaded.config(), nets.config());
    let (a, b) = (
        nets.varmap().data().lock().unwrap(),
        loaded.varmap().data().lock().unwrap(),
    );
    assert_eq!(a.len(), b.len());
    for (name, var) in a.iter() {
        let x = var.flatten_all().unwrap().to_vec1::<f32>().unwrap();
        let y = b[name].flatten_all().unwrap().to_vec1::<f32>().unwrap();
        assert!(
            x.iter().zip(&y).all(|(p, q)| p.to_bits() == q.to_bits()),
            "{name} differs after loading"
        );
    }
}

#[test]
fn checkpoint_mismatch_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nets.safetensors");
    PoseNets::new(NetsConfig::small(), 13, &Device::Cpu)
        .unwrap()
        .save(&path)
        .unwrap();
    // The same weights described by a configuration with another head: shapes and names differ.
    let mut other = NetsConfig::small();
    other.applier.head_blocks = 4;
    other.applier.head_width = 32;
    let other_weights = dir.path().join("other.safetensors");
    PoseNets::new(other, 13, &Device::Cpu)
        .unwrap()
        .save(&other_weights)
        .unwrap();
    std::fs::copy(
        PoseNets::config_path(&other_weights),
        PoseNets::config_path(&path),
    )
    .unwrap();
    match PoseNets::load(&path, &Device::Cpu) {
        Err(NetsError::CheckpointMismatch {
            missing,
            unexpected,
            mismatched,
            ..
        }) => {
            assert!(
                missing.iter().any(|n| n.starts_with("applier.block3")),
                "{missing:?}"
            );
            assert!(unexpected.is_empty(), "{unexpected:?}");
            assert!(
                mismatched
                    .iter()
                    .any(|m| m.starts_with("applier.input.weight")),
                "{mismatched:?}"
            );
        }
        other => panic!("expected a mismatch, got {other:?}"),
    }
}

#[test]
fn fused_neighbour_softmax_matches_candle() {
    let x = Var::from_tensor(&Tensor::randn(0f32, 3.0, (37, 8, 5), &Device::Cpu).unwrap()).unwrap();
    let weights = Tensor::randn(0f32, 1.0, (37, 8, 5), &Device::Cpu).unwrap();
    let fused = npr_nets::layers::neighbour_softmax(&x).unwrap();
    let reference = candle_nn::ops::softmax(&x, 1).unwrap();
    assert!(max_diff(&fused, &reference) < 1e-6);
    let grad = |y: Tensor| {
        let g = y
            .mul(&weights)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        g.get(&x).unwrap().clone()
    };
    assert!(max_diff(&grad(fused), &grad(reference)) < 1e-6);
}
