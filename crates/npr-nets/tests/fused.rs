//! The fused CPU layers (`Dense`, LayerNorm, ReLU, the neighbour attention) against the
//! composite candle graph they replace (run in f64), against central finite differences, and
//! for independence from the thread count.

mod common;

use candle_core::{D, DType, Device, Module, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use npr_geom::ops::{FaceGradients, face_centroids};
use npr_nets::layers::{Dense, Norm, NormKind, neighbour_attention, neighbour_relation, relu};
use npr_nets::{NetsConfig, PoseNets, Tokens};

use common::{fox_frame, max_abs};

fn randn(shape: &[usize], seed: u64) -> Tensor {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let n = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.random_range(-2.0f32..2.0)).collect();
    Tensor::from_vec(v, shape, &Device::Cpu).unwrap()
}

fn f64_of(t: &Tensor) -> Tensor {
    t.to_dtype(DType::F64).unwrap()
}

/// max |a − b| / max(1, max |b|), both compared in f64.
fn rel_diff(a: &Tensor, b: &Tensor) -> f64 {
    let (a, b) = (f64_of(a), f64_of(b));
    max_abs(&(a - &b).unwrap()) / max_abs(&b).max(1.0)
}

/// `Σ y ⊙ r` for a fixed random `r` of `y`'s shape: a loss whose gradient is `r`.
fn probe(y: &Tensor, seed: u64) -> Tensor {
    let r = randn(y.dims(), seed).to_dtype(y.dtype()).unwrap();
    y.mul(&r).unwrap().sum_all().unwrap()
}

/// The named parameter of a VarMap.
fn param(vm: &VarMap, name: &str) -> Var {
    vm.data().lock().unwrap()[name].clone()
}

#[test]
fn dense_matches_the_composite_graph() {
    // 2500 rows span three of the weight gradient's fixed row blocks.
    for (rows, with_relu) in [(7, false), (7, true), (2500, false), (2500, true)] {
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
        let dense = Dense::new(19, 33, vb.pp("d")).unwrap();
        let (w, b) = (param(&vm, "d.weight"), param(&vm, "d.bias"));
        let x = Var::from_tensor(&randn(&[rows, 19], 1)).unwrap();
        let y = if with_relu {
            dense.forward_relu(&x).unwrap()
        } else {
            dense.forward(&x).unwrap()
        };
        let grads = probe(&y, 2).backward().unwrap();

        let (x64, w64, b64) = (
            Var::from_tensor(&f64_of(&x)).unwrap(),
            Var::from_tensor(&f64_of(&w)).unwrap(),
            Var::from_tensor(&f64_of(&b)).unwrap(),
        );
        let mut reference = x64
            .matmul(&w64.t().unwrap())
            .unwrap()
            .broadcast_add(&b64)
            .unwrap();
        if with_relu {
            reference = reference.relu().unwrap();
        }
        let reference_grads = probe(&reference, 2).backward().unwrap();
        assert!(
            rel_diff(&y, &reference) < 1e-5,
            "{rows} rows, relu {with_relu}: output"
        );
        for (name, fused, composite) in [("x", &x, &x64), ("W", &w, &w64), ("b", &b, &b64)] {
            let d = rel_diff(
                grads.get(fused).unwrap(),
                reference_grads.get(composite).unwrap(),
            );
            assert!(
                d < 1e-5,
                "{rows} rows, relu {with_relu}: d{name} off by {d}"
            );
        }
    }
}

#[test]
fn dense_skips_gradients_of_constants() {
    let vm = VarMap::new();
    let vb = VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
    let dense = Dense::new(4, 5, vb.pp("d")).unwrap();
    let x = randn(&[6, 4], 3);
    let grads = probe(&dense.forward(&x).unwrap(), 4).backward().unwrap();
    assert!(grads.get(&x).is_none(), "input data got a gradient");
    assert!(grads.get(&param(&vm, "d.weight")).is_some());
    assert!(grads.get(&param(&vm, "d.bias")).is_some());
}

#[test]
fn layer_norm_matches_the_composite_graph() {
    for rows in [5, 2100] {
        let vm = VarMap::new();
        let vb = VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
        let norm = Norm::new(NormKind::Layer, 24, vb.pp("n")).unwrap();
        let (gamma, beta) = (param(&vm, "n.gamma"), param(&vm, "n.beta"));
        gamma.set(&randn(&[24], 5)).unwrap();
        beta.set(&randn(&[24], 6)).unwrap();
        let x = Var::from_tensor(&(randn(&[rows, 24], 7) * 3.0).unwrap()).unwrap();
        let y = norm.forward(&x).unwrap();
        let grads = probe(&y, 8).backward().unwrap();

        let (x64, g64, b64) = (
            Var::from_tensor(&f64_of(&x)).unwrap(),
            Var::from_tensor(&f64_of(&gamma)).unwrap(),
            Var::from_tensor(&f64_of(&beta)).unwrap(),
        );
        let centred = x64
            .broadcast_sub(&x64.mean_keepdim(D::Minus1).unwrap())
            .unwrap();
        let var = centred.sqr().unwrap().mean_keepdim(D::Minus1).unwrap();
        let reference = centred
            .broadcast_div(&(var + 1e-5).unwrap().sqrt().unwrap())
            .unwrap()
            .broadcast_mul(&g64)
            .unwrap()
            .broadcast_add(&b64)
            .unwrap();
        let reference_grads = probe(&reference, 8).backward().unwrap();
        assert!(rel_diff(&y, &reference) < 1e-5, "{rows} rows: output");
        for (name, fused, composite) in [("x", &x, &x64), ("γ", &gamma, &g64), ("β", &beta, &b64)]
        {
            let d = rel_diff(
                grads.get(fused).unwrap(),
                reference_grads.get(composite).unwrap(),
            );
            assert!(d < 1e-5, "{rows} rows: d{name} off by {d}");
        }
    }
}

#[test]
fn neighbour_attention_matches_the_composite_graph() {
    let logits = Var::from_tensor(&(randn(&[37, 9, 5], 9) * 2.0).unwrap()).unwrap();
    let values = Var::from_tensor(&randn(&[37, 9, 5], 10)).unwrap();
    let y = neighbour_attention(&logits, &values).unwrap();
    assert_eq!(y.dims(), &[37, 5]);
    let grads = probe(&y, 11).backward().unwrap();

    let (l64, v64) = (
        Var::from_tensor(&f64_of(&logits)).unwrap(),
        Var::from_tensor(&f64_of(&values)).unwrap(),
    );
    let reference = candle_nn::ops::softmax(&l64, 1)
        .unwrap()
        .mul(&v64)
        .unwrap()
        .sum(1)
        .unwrap();
    let reference_grads = probe(&reference, 11).backward().unwrap();
    assert!(rel_diff(&y, &reference) < 1e-5);
    for (name, fused, composite) in [("L", &logits, &l64), ("V", &values, &v64)] {
        let d = rel_diff(
            grads.get(fused).unwrap(),
            reference_grads.get(composite).unwrap(),
        );
        assert!(d < 1e-5, "d{name} off by {d}");
    }
    let mismatched = neighbour_attention(&logits, &values.narrow(1, 0, 8).unwrap());
    assert!(
        mismatched.is_err(),
        "logits and values of different shapes were accepted"
    );
}

#[test]
fn neighbour_relation_matches_the_composite_graph() {
    // 1500 queries span several row blocks of the shared query's gradient.
    for (queries, shared) in [(37, false), (37, true), (1500, true)] {
        let delta = Var::from_tensor(&randn(&[queries, 6, 5], 17)).unwrap();
        let keys = Var::from_tensor(&randn(&[queries, 6, 5], 18)).unwrap();
        let query = Var::from_tensor(&randn(&[if shared { 1 } else { queries }, 5], 19)).unwrap();
        let y = neighbour_relation(&delta, &keys, &query).unwrap();
        let grads = probe(&y, 20).backward().unwrap();
        let (d64, k64, q64) = (
            Var::from_tensor(&f64_of(&delta)).unwrap(),
            Var::from_tensor(&f64_of(&keys)).unwrap(),
            Var::from_tensor(&f64_of(&query)).unwrap(),
        );
        let reference = d64
            .sub(&k64)
            .unwrap()
            .broadcast_add(&q64.unsqueeze(1).unwrap())
            .unwrap();
        let reference_grads = probe(&reference, 20).backward().unwrap();
        assert!(
            rel_diff(&y, &reference) < 1e-6,
            "{queries}, shared {shared}: output"
        );
        for (name, fused, composite) in [
            ("δ", &delta, &d64),
            ("keys", &keys, &k64),
            ("query", &query, &q64),
        ] {
            let d = rel_diff(
                grads.get(fused).unwrap(),
                reference_grads.get(composite).unwrap(),
            );
            assert!(d < 1e-5, "{queries}, shared {shared}: d{name} off by {d}");
        }
    }
    let bad_query = randn(&[2, 5], 21);
    let delta = randn(&[3, 6, 5], 22);
    assert!(neighbour_relation(&delta, &delta, &bad_query).is_err());
}

#[test]
fn relu_matches_candle() {
    let x = Var::from_tensor(&randn(&[300, 7], 12)).unwrap();
    let y = relu(&x).unwrap();
    let reference = x.as_tensor().relu().unwrap();
    assert_eq!(rel_diff(&y, &reference), 0.0);
    let g = probe(&y, 13).backward().unwrap();
    let g_ref = probe(&reference, 13).backward().unwrap();
    assert_eq!(rel_diff(g.get(&x).unwrap(), g_ref.get(&x).unwrap()), 0.0);
}

/// A chain of every fused layer: Dense+ReLU → LayerNorm → neighbour attention over a fixed
/// grouping → Dense, summed against a probe.
#[test]
fn fused_chain_agrees_with_finite_differences() {
    let vm = VarMap::new();
    let vb = VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu);
    let first = Dense::new(6, 8, vb.pp("first")).unwrap();
    let norm = Norm::new(NormKind::Layer, 8, vb.pp("norm")).unwrap();
    let score = Dense::new(8, 8, vb.pp("score")).unwrap();
    let last = Dense::new(8, 3, vb.pp("last")).unwrap();
    let loss = |x: &Tensor| {
        let f = norm.forward(&first.forward_relu(x).unwrap()).unwrap();
        let grouped = f.reshape((10, 4, 8)).unwrap();
        let pooled = neighbour_attention(&score.forward(&grouped).unwrap(), &grouped).unwrap();
        probe(&last.forward(&relu(&pooled).unwrap()).unwrap(), 14)
    };
    // Seeded weights (a VarMap's own initialization is not), so the test is deterministic.
    let mut named: Vec<(String, Var)> = vm.data().lock().unwrap().clone().into_iter().collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let vars: Vec<Var> = named.into_iter().map(|(_, v)| v).collect();
    for (i, v) in vars.iter().enumerate() {
        v.set(&(randn(v.dims(), 300 + i as u64) * 0.5).unwrap())
            .unwrap();
    }
    let x0 = randn(&[40, 6], 15);
    let x = Var::from_tensor(&x0).unwrap();
    let grads = loss(&x).backward().unwrap();
    // Directional derivatives along random directions: the input and every parameter at once.
    for seed in 0..3u64 {
        let dir_x = randn(&[40, 6], 100 + seed);
        let dirs: Vec<Tensor> = vars
            .iter()
            .enumerate()
            .map(|(i, v)| randn(v.dims(), 200 + 10 * seed + i as u64))
            .collect();
        let mut analytic = (grads.get(&x).unwrap() * &dir_x)
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap() as f64;
        for (v, d) in vars.iter().zip(&dirs) {
            analytic += (grads.get(v).unwrap() * d)
                .unwrap()
                .sum_all()
                .unwrap()
                .to_scalar::<f32>()
                .unwrap() as f64;
        }
        let originals: Vec<Tensor> = vars.iter().map(|v| v.as_tensor().copy().unwrap()).collect();
        // Small steps: the ReLUs' kinks make larger ones inexact (1e-2 is off by 5 % in f64).
        let eps = 1e-3f64;
        let at = |sign: f64| {
            for ((v, o), d) in vars.iter().zip(&originals).zip(&dirs) {
                v.set(&(o + (d * (sign * eps)).unwrap()).unwrap()).unwrap();
            }
            let xs = (&x0 + (&dir_x * (sign * eps)).unwrap()).unwrap();
            loss(&xs).to_scalar::<f32>().unwrap() as f64
        };
        let numeric = (at(1.0) - at(-1.0)) / (2.0 * eps);
        for (v, o) in vars.iter().zip(&originals) {
            v.set(o).unwrap();
        }
        let err = (numeric - analytic).abs() / analytic.abs().max(1.0);
        assert!(
            err < 2e-2,
            "direction {seed}: analytic {analytic}, numeric {numeric}"
        );
    }
}

#[test]
fn networks_give_the_same_gradients_on_one_thread_and_two() {
    let (template, pose) = fox_frame();
    let grads_of = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let face_grads = FaceGradients::new(&template).unwrap();
            let tokens = Tokens::faces(&face_grads, &pose).unwrap();
            let queries = face_centroids(&template);
            let config = NetsConfig::small().with_length_scales_of(&queries).unwrap();
            let nets = PoseNets::new(config, 3, &Device::Cpu).unwrap();
            let latent = nets.extractor().extract(&tokens, 0).unwrap();
            let out = nets.applier().forward(&latent, &queries).unwrap();
            let grads = probe(&out, 16).backward().unwrap();
            let data = nets.varmap().data().lock().unwrap();
            let mut names: Vec<&String> = data.keys().collect();
            names.sort();
            names
                .into_iter()
                .map(|n| {
                    let g = grads.get(data[n].as_tensor()).unwrap();
                    (
                        n.clone(),
                        g.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                    )
                })
                .collect::<Vec<_>>()
        })
    };
    let (one, two) = (grads_of(1), grads_of(2));
    for ((name, a), (_, b)) in one.iter().zip(&two) {
        assert!(a == b, "{name}: gradients differ between 1 and 2 threads");
    }
}
