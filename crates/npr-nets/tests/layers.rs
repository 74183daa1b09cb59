//! Shapes, order invariance, gradients, seeding and checkpoints.

mod common;

use candle_core::{DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW, VarBuilder, VarMap};
use npr_geom::DVec3;
use npr_geom::ops::{FaceGradients, face_centroids};
use npr_geom::sampling::{KnnIndex, farthest_point_sampling};
use npr_nets::layers::{Neighbourhood, NormKind, Pooling, TransitionAttention};
use npr_nets::{
    ExtractorConfig, FinalBlockKind, JacobianForm, NetsConfig, NetsError, PoseLatent, PoseNets,
    SamplingFrame, Tokens, TransitionKind, Variant,
};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

use common::{fox_frame, max_abs, seeded_randn, vertices_tensor};

fn tokens_for(kind: Variant) -> (Tokens, Vec<DVec3>) {
    let (template, pose) = fox_frame();
    match kind {
        Variant::Jacobian => {
            let grads = FaceGradients::new(&template).unwrap();
            (
                Tokens::faces(&grads, &pose).unwrap(),
                face_centroids(&template),
            )
        }
        Variant::Vertex => (Tokens::vertices(&pose), template.positions().to_vec()),
    }
}

#[test]
fn output_shapes_small_and_default() {
    for config in [
        NetsConfig::small(),
        NetsConfig::small().with_variant(Variant::Vertex),
        NetsConfig::default(),
    ] {
        let nets = PoseNets::new(config, 1, &Device::Cpu).unwrap();
        let (tokens, queries) = tokens_for(config.variant);
        let latent = nets.extractor().extract(&tokens, 0).unwrap();
        let (k, d) = (config.extractor.keypoints, config.extractor.latent_dim);
        assert_eq!(latent.keypoints().dims(), [k, 3]);
        assert_eq!(latent.features().dims(), [k, d]);
        assert_eq!(latent.global().dims(), [d]);
        let out = nets.applier().forward(&latent, &queries).unwrap();
        match config.variant {
            Variant::Jacobian => assert_eq!(out.dims(), [queries.len(), 3, 3]),
            Variant::Vertex => assert_eq!(out.dims(), [queries.len(), 3]),
        }
    }
}

#[test]
fn zero_initialized_head_starts_at_the_template() {
    let config = NetsConfig::small().with_variant(Variant::Vertex);
    let nets = PoseNets::new(config, 2, &Device::Cpu).unwrap();
    let (tokens, queries) = tokens_for(Variant::Vertex);
    let latent = nets.extractor().extract(&tokens, 0).unwrap();
    let out = nets.applier().forward(&latent, &queries).unwrap();
    assert_eq!(common::mse(&out, &vertices_tensor(&queries)), 0.0);
}

/// The identity Jacobian on every face of `j  #F by 3 by 3`.
fn identities_like(j: &Tensor) -> Tensor {
    Tensor::eye(3, DType::F32, &Device::Cpu)
        .unwrap()
        .broadcast_as(j.dims())
        .unwrap()
}

/// Every max-abs difference between two tensors of the same shape.
fn max_diff(a: &Tensor, b: &Tensor) -> f32 {
    max_abs(&(a - b).unwrap()) as f32
}

/// The latent of the Fox frame under `config` is the same for a shuffled token order.
fn assert_latent_ignores_token_order(config: NetsConfig) {
    let kind = config.variant;
    let nets = PoseNets::new(config, 3, &Device::Cpu).unwrap();
    let (tokens, _) = tokens_for(kind);
    let c = kind.token_channels();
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
    assert_eq!(max_diff(a.keypoints(), b.keypoints()), 0.0, "{config:?}");
    let df = max_diff(a.features(), b.features());
    let dg = max_diff(a.global(), b.global());
    assert!(
        df < 1e-4 && dg < 1e-4,
        "{config:?}: features {df}, global {dg}"
    );
}

#[test]
fn latent_does_not_depend_on_token_order() {
    for (kind, subsample) in [
        (Variant::Jacobian, None),
        (Variant::Jacobian, Some(400)),
        (Variant::Vertex, None),
    ] {
        let mut config = NetsConfig::small();
        config.variant = kind;
        config.extractor.max_input_tokens = subsample;
        assert_latent_ignores_token_order(config);
    }
}

#[test]
fn global_code_is_recomputable() {
    let nets = PoseNets::new(NetsConfig::small(), 4, &Device::Cpu).unwrap();
    let (tokens, _) = tokens_for(Variant::Jacobian);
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
    let (tokens, queries) = tokens_for(config.variant);
    let plan = nets.extractor().plan(&tokens, 0).unwrap();
    let target = match config.variant {
        Variant::Jacobian => {
            let grads = FaceGradients::new(&template).unwrap();
            let j = npr_geom::ops::FaceJacobians::of_pose(&grads, &pose)
                .unwrap()
                .to_f32_flat();
            Tensor::from_vec(j, (queries.len(), 3, 3), &Device::Cpu).unwrap()
        }
        Variant::Vertex => vertices_tensor(pose.positions()),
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
    assert_every_parameter_learns(NetsConfig::small().with_variant(Variant::Vertex));
    let mut other = NetsConfig::small();
    other.extractor.norm = NormKind::Instance;
    other.extractor.pooling = Pooling::Max;
    assert_every_parameter_learns(other);
}

/// Every parameter (sorted by name) and the latent of a fixed input, flattened.
fn weights_and_latent(
    config: NetsConfig,
    seed: u64,
    tokens: &Tokens,
) -> (Vec<(String, Vec<f32>)>, Vec<f32>) {
    let nets = PoseNets::new(config, seed, &Device::Cpu).unwrap();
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

/// The same seed gives the same weights and latent bit for bit, another seed others.
fn assert_seeded(config: NetsConfig) {
    let (tokens, _) = tokens_for(config.variant);
    let (wa, za) = weights_and_latent(config, 11, &tokens);
    let (wb, zb) = weights_and_latent(config, 11, &tokens);
    let (wc, zc) = weights_and_latent(config, 12, &tokens);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert!(
        wa.len() == wb.len()
            && wa
                .iter()
                .zip(&wb)
                .all(|(a, b)| a.0 == b.0 && bits(&a.1) == bits(&b.1))
    );
    assert_eq!(bits(&za), bits(&zb));
    assert_ne!(wa, wc);
    assert_ne!(za, zc);
}

#[test]
fn same_seed_same_weights_and_outputs() {
    assert_seeded(NetsConfig::small());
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
        Err(NetsError::CheckpointMismatch { tensors, .. }) => {
            let npr_nets::TensorMismatch {
                missing,
                unexpected,
                mismatched,
            } = *tensors;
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
            // Sorted, so the message names the same tensors first on every run.
            assert!(missing.is_sorted() && mismatched.is_sorted());
        }
        other => panic!("expected a mismatch, got {other:?}"),
    }
}

/// `with_parameters` gives networks of their own holding the values passed (the original keeps
/// its own), and refuses values of other networks.
#[test]
fn with_parameters_copies_into_networks_of_their_own() {
    let nets = PoseNets::new(NetsConfig::small(), 13, &Device::Cpu).unwrap();
    let other = PoseNets::new(NetsConfig::small(), 14, &Device::Cpu).unwrap();
    let values: std::collections::BTreeMap<String, Tensor> = other
        .varmap()
        .data()
        .lock()
        .unwrap()
        .iter()
        .map(|(name, var)| (name.clone(), var.as_tensor().copy().unwrap()))
        .collect();
    let copy = nets.with_parameters(&values).unwrap();
    let entries = |n: &PoseNets, name: &str| {
        n.varmap().data().lock().unwrap()[name]
            .as_tensor()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    let name = "extractor.embed.weight";
    assert_eq!(
        entries(&copy, name),
        values[name]
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    );
    assert_ne!(entries(&nets, name), entries(&copy, name));
    // Setting the copy leaves the original alone (no shared storage).
    let before = entries(&nets, name);
    let var = copy.varmap().data().lock().unwrap()[name].clone();
    var.set(&var.as_tensor().zeros_like().unwrap()).unwrap();
    assert_eq!(entries(&nets, name), before);

    let mut wrong = values.clone();
    wrong.remove(name);
    match nets.with_parameters(&wrong) {
        Err(NetsError::ParametersMismatch { tensors }) => assert_eq!(tensors.missing, [name]),
        other => panic!("expected a mismatch, got {other:?}"),
    }
}

/// The small Jacobian networks with length scales measured on the Fox template and a non-zero
/// output layer (the zero-initialized one makes every output the identity).
fn measured_nets_with_live_head(seed: u64) -> (PoseNets, Vec<DVec3>) {
    let (_, queries) = tokens_for(Variant::Jacobian);
    let config = NetsConfig::small().with_length_scales_of(&queries).unwrap();
    let nets = PoseNets::new(config, seed, &Device::Cpu).unwrap();
    {
        let vars = nets.varmap().data().lock().unwrap();
        let out = &vars["applier.out.weight"];
        let live = seeded_randn(0.1, out.dims(), seed);
        out.set(&live).unwrap();
    }
    (nets, queries)
}

#[test]
fn measured_length_scales_are_positive_and_deterministic() {
    let (_, queries) = tokens_for(Variant::Jacobian);
    let a = NetsConfig::small().with_length_scales_of(&queries).unwrap();
    let b = NetsConfig::small().with_length_scales_of(&queries).unwrap();
    assert_eq!(a, b);
    // Stored in checkpoint and state JSON, they must read back exactly (a resume compares).
    let back: NetsConfig = serde_json::from_str(&serde_json::to_string(&a).unwrap()).unwrap();
    assert_eq!(back, a);
    let s = a.extractor.length_scales;
    for v in [
        s.input,
        s.mid,
        s.keypoints,
        s.down_mid,
        s.down_keypoints,
        a.applier.length_scale,
    ] {
        assert!(v > 0.0 && v < 1.0, "{a:?}");
    }
    // Coarser levels have sparser points, so longer neighbour distances.
    assert!(s.input < s.mid && s.mid < s.keypoints, "{s:?}");
    let mut bad = a;
    bad.applier.length_scale = 0.0;
    assert!(matches!(bad.validate(), Err(NetsError::InvalidConfig(m)) if m.contains("applier")));
}

#[test]
fn applier_output_on_a_face_does_not_depend_on_other_faces() {
    let (nets, queries) = measured_nets_with_live_head(11);
    let (tokens, _) = tokens_for(Variant::Jacobian);
    let latent = nets.extractor().extract(&tokens, 0).unwrap();
    let all = nets.applier().forward(&latent, &queries).unwrap();
    assert!(
        max_diff(&all, &identities_like(&all)) > 1e-3,
        "the head must be live"
    );
    // A subset of the target's faces: every third face.
    let subset: Vec<usize> = (0..queries.len()).step_by(3).collect();
    let sub_queries: Vec<DVec3> = subset.iter().map(|&i| queries[i]).collect();
    let sub = nets.applier().forward(&latent, &sub_queries).unwrap();
    let ids = Tensor::from_vec(
        subset.iter().map(|&i| i as u32).collect::<Vec<_>>(),
        subset.len(),
        &Device::Cpu,
    )
    .unwrap();
    let expected = all.index_select(&ids, 0).unwrap();
    let d_sub = max_diff(&sub, &expected);
    // The same target with extra faces elsewhere: a second copy of the mesh far away.
    let mut more = queries.clone();
    more.extend(queries.iter().map(|q| *q + DVec3::new(3.0, 0.5, -2.0)));
    let grown = nets.applier().forward(&latent, &more).unwrap();
    let d_grown = max_diff(&grown.narrow(0, 0, queries.len()).unwrap(), &all);
    assert!(
        d_sub < 1e-5 && d_grown < 1e-5,
        "subset {d_sub}, with extra faces {d_grown}"
    );
}

/// `JacobianForm::Polar`: the identity at initialization like the free form, and with a live
/// head no predicted Jacobian has a negative determinant (the free form's do).
#[test]
fn polar_jacobians_start_at_the_identity_and_never_reflect() {
    let (tokens, queries) = tokens_for(Variant::Jacobian);
    let mut config = NetsConfig::small().with_length_scales_of(&queries).unwrap();
    config.applier.jacobian = JacobianForm::Polar;
    let back: NetsConfig = serde_json::from_str(&serde_json::to_string(&config).unwrap()).unwrap();
    assert_eq!(back, config);
    let nets = PoseNets::new(config, 5, &Device::Cpu).unwrap();
    let latent = nets.extractor().extract(&tokens, 0).unwrap();
    let start = nets.applier().forward(&latent, &queries).unwrap();
    assert_eq!(max_diff(&start, &identities_like(&start)), 0.0);
    let determinants = |nets: &PoseNets| -> Vec<f32> {
        let j = nets.applier().forward(&latent, &queries).unwrap();
        j.to_vec3::<f32>()
            .unwrap()
            .iter()
            .map(|m| {
                m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                    - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                    + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
            })
            .collect()
    };
    for form in [JacobianForm::Free, JacobianForm::Polar] {
        let mut config = config;
        config.applier.jacobian = form;
        let nets = PoseNets::new(config, 6, &Device::Cpu).unwrap();
        {
            let vars = nets.varmap().data().lock().unwrap();
            let out = &vars["applier.out.weight"];
            // A head far from the identity, as a badly extrapolated pose would drive it. Its
            // Jacobians share one large part across the queries, so whether the free form
            // reflects depends on the draw: this seed's does (575 of the queries).
            let live = seeded_randn(2.0, out.dims(), 9);
            out.set(&live).unwrap();
        }
        let negative = determinants(&nets).iter().filter(|&&d| d < 0.0).count();
        match form {
            JacobianForm::Free => assert!(negative > 0, "the free form can reflect"),
            JacobianForm::Polar => assert_eq!(negative, 0),
        }
    }
}

// The authors' blocks in g (options of `ExtractorConfig`): each alone, all three, the preset.

/// Each option alone on small's sizes, all three ([`NetsConfig::with_authors_blocks`]) and
/// [`NetsConfig::small_authors`].
fn authors_block_variants() -> [(&'static str, NetsConfig); 5] {
    let with = |set: fn(&mut ExtractorConfig)| {
        let mut config = NetsConfig::small();
        set(&mut config.extractor);
        config
    };
    [
        (
            "attention transitions",
            with(|e| e.transition = TransitionKind::Attention),
        ),
        (
            "vector final blocks",
            with(|e| e.final_blocks = FinalBlockKind::Vector),
        ),
        ("mlp after blocks", with(|e| e.mlp_after_blocks = true)),
        ("all three", NetsConfig::small().with_authors_blocks()),
        ("small_authors", NetsConfig::small_authors()),
    ]
}

#[test]
fn authors_blocks_output_shapes_and_checkpoint_names() {
    let vertex = (
        "small_authors vertex",
        NetsConfig::small_authors().with_variant(Variant::Vertex),
    );
    for (name, config) in authors_block_variants().into_iter().chain([vertex]) {
        let nets = PoseNets::new(config, 1, &Device::Cpu).unwrap();
        let (tokens, queries) = tokens_for(config.variant);
        let latent = nets.extractor().extract(&tokens, 0).unwrap();
        let (k, d) = (config.extractor.keypoints, config.extractor.latent_dim);
        assert_eq!(latent.keypoints().dims(), [k, 3], "{name}");
        assert_eq!(latent.features().dims(), [k, d], "{name}");
        assert_eq!(latent.global().dims(), [d], "{name}");
        let out = nets.applier().forward(&latent, &queries).unwrap();
        assert_eq!(out.dim(0).unwrap(), queries.len(), "{name}");

        let names: Vec<String> = nets
            .varmap()
            .data()
            .lock()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        let has = |prefix: String| names.iter().any(|n| n.starts_with(&prefix));
        let e = &config.extractor;
        let attention = e.transition == TransitionKind::Attention;
        for down in ["down1", "down2"] {
            let parts = [
                "delta",
                "first.phi",
                "first.psi",
                "first.alpha",
                "first.gamma",
                "mlp",
                "second.phi",
                "second.psi",
                "second.alpha",
                "second.gamma",
                "norm1",
                "norm2",
            ];
            for part in parts {
                let prefix = format!("extractor.{down}.{part}.");
                assert_eq!(has(prefix.clone()), attention, "{name}: {prefix}");
            }
            // The widths are equal, so the centre residual is not projected.
            assert!(!has(format!("extractor.{down}.skip.")), "{name}");
            assert_eq!(has(format!("extractor.{down}.proj.")), !attention, "{name}");
        }
        let vector = e.final_blocks == FinalBlockKind::Vector;
        assert_eq!(has("extractor.full0.attn.phi.".into()), vector, "{name}");
        assert_eq!(has("extractor.full0.qkv.".into()), !vector, "{name}");
        assert!(has("extractor.full0.mlp.".into()), "{name}");
        for post in ["post1", "post2"] {
            let prefix = format!("extractor.{post}.mlp.fc1.");
            assert_eq!(has(prefix), e.mlp_after_blocks, "{name}: {post}");
        }
    }
}

#[test]
fn authors_blocks_latent_does_not_depend_on_token_order() {
    for (_, config) in authors_block_variants() {
        assert_latent_ignores_token_order(config);
    }
    assert_latent_ignores_token_order(NetsConfig::small_authors().with_variant(Variant::Vertex));
}

#[test]
fn authors_blocks_gradients_reach_every_parameter() {
    for (_, config) in authors_block_variants() {
        assert_every_parameter_learns(config);
    }
    let mut instance = NetsConfig::small_authors();
    instance.extractor.norm = NormKind::Instance;
    assert_every_parameter_learns(instance);
}

#[test]
fn authors_blocks_same_seed_same_weights_and_outputs() {
    for (_, config) in authors_block_variants() {
        assert_seeded(config);
    }
}

#[test]
fn authors_blocks_configs_round_trip_and_older_json_parses() {
    let preset = NetsConfig::small_authors();
    preset.validate().unwrap();
    let json = serde_json::to_string(&preset).unwrap();
    assert_eq!(serde_json::from_str::<NetsConfig>(&json).unwrap(), preset);
    // A configuration written before the options existed reads as today's blocks.
    let mut old = serde_json::to_value(NetsConfig::small()).unwrap();
    let extractor = old["extractor"].as_object_mut().unwrap();
    for field in ["transition", "final_blocks", "mlp_after_blocks"] {
        assert!(extractor.remove(field).is_some(), "{field}");
    }
    assert_eq!(
        serde_json::from_value::<NetsConfig>(old).unwrap(),
        NetsConfig::small()
    );
    // Heads only constrain the dot-product final blocks.
    let mut odd = preset;
    odd.extractor.heads = 3;
    odd.validate().unwrap();
    odd.extractor.final_blocks = FinalBlockKind::DotProduct;
    assert!(matches!(odd.validate(), Err(NetsError::InvalidConfig(m)) if m.contains("heads")));
    // And a checkpoint of the preset loads to the same function.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nets.safetensors");
    let nets = PoseNets::new(preset, 13, &Device::Cpu).unwrap();
    nets.save(&path).unwrap();
    let loaded = PoseNets::load(&path, &Device::Cpu).unwrap();
    assert_eq!(loaded.config(), &preset);
    let (tokens, _) = tokens_for(Variant::Jacobian);
    let a = nets.extractor().extract(&tokens, 0).unwrap();
    let b = loaded.extractor().extract(&tokens, 0).unwrap();
    assert_eq!(max_diff(a.features(), b.features()), 0.0);
}

#[test]
fn transition_attention_between_widths_reaches_every_parameter() {
    let dev = Device::Cpu;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let mut coordinate = || rng.random_range(-0.5..0.5);
    let points: Vec<DVec3> = (0..40)
        .map(|_| DVec3::new(coordinate(), coordinate(), coordinate()))
        .collect();
    let centres = farthest_point_sampling(&points, 10, 0).unwrap().indices;
    let sampled: Vec<DVec3> = centres.iter().map(|&i| points[i as usize]).collect();
    let knn = KnnIndex::new(&points).unwrap().query(&sampled, 6).unwrap();
    let nbrs = Neighbourhood::from_knn(&knn, 0.1, &dev).unwrap();
    let varmap = VarMap::new();
    let vb = VarBuilder::from_varmap(&varmap, DType::F32, &dev);
    let layer = TransitionAttention::new(8, 12, NormKind::Layer, vb.pp("down")).unwrap();
    let x = Var::from_tensor(&seeded_randn(1.0, &[40, 8], 1)).unwrap();
    let y = layer
        .forward(
            &x,
            &vertices_tensor(&points),
            &vertices_tensor(&sampled),
            &Tensor::new(centres.as_slice(), &dev).unwrap(),
            &nbrs,
        )
        .unwrap();
    assert_eq!(y.dims(), [10, 12]);
    // The output is normalized, so weight it: a plain sum of squares has no gradient.
    let weights = seeded_randn(1.0, &[10, 12], 2);
    let grads = y
        .mul(&weights)
        .unwrap()
        .sum_all()
        .unwrap()
        .backward()
        .unwrap();
    let data = varmap.data().lock().unwrap();
    assert!(data.contains_key("down.skip.weight"));
    let live = |t: &Tensor| {
        grads.get(t).is_some_and(|g| {
            g.abs()
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap()
                > 0.0
        })
    };
    let dead: Vec<&String> = data
        .iter()
        .filter(|(_, v)| !live(v.as_tensor()))
        .map(|(n, _)| n)
        .collect();
    assert!(dead.is_empty(), "parameters without gradient: {dead:?}");
    assert!(live(x.as_tensor()));
}

#[test]
fn complete_neighbourhood_lists_every_point_for_every_point() {
    let dev = Device::Cpu;
    let all = Neighbourhood::complete(4, 2.0, &dev).unwrap();
    assert_eq!((all.queries(), all.k()), (4, 4));
    let rows: Vec<u32> = all.indices().to_vec1().unwrap();
    assert_eq!(rows, [0, 1, 2, 3].repeat(4));
    let p = Tensor::new(
        &[[0f32, 0., 0.], [2., 0., 0.], [0., 4., 0.], [0., 0., 6.]],
        &dev,
    )
    .unwrap();
    let offsets = all.offsets(&p, &p).unwrap();
    assert_eq!(offsets.dims(), [4, 4, 3]);
    // (p_3 − p_1) / 2
    let o: Vec<f32> = offsets.get(1).unwrap().get(3).unwrap().to_vec1().unwrap();
    assert_eq!(o, [-1.0, 0.0, 3.0]);
}

/// The small face configuration sampling at `sampling`.
fn sampling_at(sampling: SamplingFrame) -> NetsConfig {
    let mut config = NetsConfig::small();
    config.extractor.sampling = sampling;
    config
}

#[test]
fn sampling_at_rest_equals_posed_sampling_when_rest_is_the_pose() {
    let (tokens, _) = tokens_for(Variant::Jacobian);
    let queries = tokens.positions().to_vec();
    let at_rest = tokens.clone().with_rest(queries.clone()).unwrap();
    let posed = PoseNets::new(sampling_at(SamplingFrame::Posed), 11, &Device::Cpu).unwrap();
    let rest = PoseNets::new(sampling_at(SamplingFrame::Rest), 11, &Device::Cpu).unwrap();
    let a = posed.extractor().extract(&tokens, 0).unwrap();
    let b = rest.extractor().extract(&at_rest, 0).unwrap();
    for (x, y) in [
        (a.keypoints(), b.keypoints()),
        (a.features(), b.features()),
        (a.global(), b.global()),
        (a.anchors(), b.anchors()),
    ] {
        assert_eq!(max_diff(x, y), 0.0);
    }
    let ja = posed.applier().forward(&a, &queries).unwrap();
    let jb = rest.applier().forward(&b, &queries).unwrap();
    assert_eq!(max_diff(&ja, &jb), 0.0);
}

#[test]
fn sampling_at_rest_anchors_each_posed_keypoint_at_its_rest_token() {
    // The Fox frame's tokens, "at rest" in the template's face centroids.
    let (tokens, rest) = tokens_for(Variant::Jacobian);
    let tokens = tokens.with_rest(rest.clone()).unwrap();
    let nets = PoseNets::new(sampling_at(SamplingFrame::Rest), 12, &Device::Cpu).unwrap();
    let latent = nets.extractor().extract(&tokens, 0).unwrap();
    let keypoints = latent.keypoint_positions().unwrap();
    let anchors = latent.anchor_positions().unwrap();
    let mut moved = 0;
    for (p, a) in keypoints.iter().zip(&anchors) {
        // The token whose posed centroid is the keypoint has the anchor as its rest centroid.
        let i = tokens
            .positions()
            .iter()
            .position(|q| (q.as_vec3() - p.as_vec3()).length() == 0.0)
            .expect("every keypoint is a posed token position");
        assert!(
            (rest[i] - *a).length() < 1e-6,
            "keypoint {p} anchored at {a}"
        );
        moved += usize::from((*p - *a).length() > 1e-3);
    }
    assert!(moved > 0, "the Fox frame is posed, so some keypoints moved");
    // The anchors are an FPS of the rest positions, the same for every pose of the template.
    let other = PoseNets::new(sampling_at(SamplingFrame::Rest), 13, &Device::Cpu).unwrap();
    let again = other.extractor().extract(&tokens, 0).unwrap();
    assert_eq!(max_diff(latent.anchors(), again.anchors()), 0.0);
}

#[test]
fn sampling_at_rest_needs_rest_positions() {
    let (tokens, _) = tokens_for(Variant::Jacobian);
    let nets = PoseNets::new(sampling_at(SamplingFrame::Rest), 14, &Device::Cpu).unwrap();
    let err = nets.extractor().extract(&tokens, 0).unwrap_err();
    assert!(matches!(err, NetsError::MissingRest), "{err}");
    assert!(err.to_string().contains("Tokens::with_rest"), "{err}");
    let short = tokens.with_rest(vec![DVec3::ZERO; 3]).unwrap_err();
    assert!(short.to_string().contains("rest positions"), "{short}");
}

#[test]
fn configurations_without_a_sampling_frame_read_as_posed() {
    let mut json = serde_json::to_value(NetsConfig::small()).unwrap();
    json["extractor"]
        .as_object_mut()
        .unwrap()
        .remove("sampling")
        .expect("the field is written");
    let read: NetsConfig = serde_json::from_value(json).unwrap();
    assert_eq!(read.extractor.sampling, SamplingFrame::Posed);
    assert_eq!(read, NetsConfig::small());
}

/// h decodes large query sets in blocks of `QUERY_BLOCK`: the result is the same as decoding
/// any subset alone (h is a local field), and `infer` gives `forward`'s values bit for bit.
#[test]
fn blocked_decoding_matches_decoding_subsets_and_inference() {
    let (nets, centroids) = measured_nets_with_live_head(8);
    let (tokens, _) = tokens_for(Variant::Jacobian);
    let latent = nets.extractor().extract(&tokens, 0).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
    let queries: Vec<DVec3> = (0..npr_nets::QUERY_BLOCK * 2 + 300)
        .map(|i| {
            let jitter = DVec3::new(rng.random(), rng.random(), rng.random()) * 0.01;
            centroids[i % centroids.len()] + jitter
        })
        .collect();
    let h = nets.applier();
    let all = h.forward(&latent, &queries).unwrap();
    assert_eq!(max_diff(&all, &h.infer(&latent, &queries).unwrap()), 0.0);
    for rows in [
        0..7,
        1000..1100,
        2040..2060,
        queries.len() - 5..queries.len(),
    ] {
        let alone = h.forward(&latent, &queries[rows.clone()]).unwrap();
        let part = all.narrow(0, rows.start, rows.len()).unwrap();
        assert!(max_diff(&alone, &part) < 1e-5, "rows {rows:?}");
    }
}

/// `latent_gradient` (block by block, one block's graph at a time) is the gradient of
/// `⟨forward, upstream⟩` through the whole graph, over several blocks, for both variants; a
/// wrongly shaped upstream is refused.
#[test]
fn blocked_latent_gradient_matches_the_whole_graph() {
    for variant in [Variant::Jacobian, Variant::Vertex] {
        let (tokens, queries) = tokens_for(variant);
        let config = NetsConfig {
            variant,
            ..NetsConfig::small()
        }
        .with_length_scales_of(&queries)
        .unwrap();
        let nets = PoseNets::new(config, 21, &Device::Cpu).unwrap();
        {
            let vars = nets.varmap().data().lock().unwrap();
            let out = &vars["applier.out.weight"];
            out.set(&seeded_randn(0.1, out.dims(), 21)).unwrap();
        }
        let latent = nets.extractor().extract(&tokens, 0).unwrap().detach();
        let queries: Vec<DVec3> = (0..npr_nets::QUERY_BLOCK + 700)
            .map(|i| queries[i % queries.len()] * (1.0 + 1e-3 * (i / queries.len()) as f64))
            .collect();
        let h = nets.applier();
        let upstream = seeded_randn(1.0, h.infer(&latent, &queries).unwrap().dims(), 22);
        let blocked = h.latent_gradient(&latent, &queries, &upstream).unwrap();

        let (f, a, g) = (
            Var::from_tensor(latent.features()).unwrap(),
            Var::from_tensor(latent.anchors()).unwrap(),
            Var::from_tensor(latent.global()).unwrap(),
        );
        let leaf = PoseLatent::new(
            a.as_tensor().clone(),
            f.as_tensor().clone(),
            g.as_tensor().clone(),
            latent.features().dim(1).unwrap(),
        )
        .unwrap();
        let grads = (h.forward(&leaf, &queries).unwrap() * &upstream)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        for (name, got, var) in [
            ("features", &blocked.features, &f),
            ("anchors", &blocked.anchors, &a),
            ("global", &blocked.global, &g),
        ] {
            let want = grads.get(var.as_tensor()).unwrap();
            let scale = max_abs(want).max(1e-6);
            assert!(
                scale > 1e-4,
                "{variant} {name}: the gradient is not exercised"
            );
            assert!(
                f64::from(max_diff(got, want)) <= 1e-4 * scale,
                "{variant} {name}: {} against {scale}",
                max_diff(got, want)
            );
        }
        let wrong = Tensor::zeros((queries.len(), 4), DType::F32, &Device::Cpu).unwrap();
        let err = h.latent_gradient(&latent, &queries, &wrong).unwrap_err();
        assert!(matches!(err, NetsError::UpstreamShape { .. }), "{err}");
    }
}
