//! The ResNet-18 network: shapes, parameter count, the im2col convolution against candle's,
//! a finite-difference gradient check.

use candle_core::{DType, Device, Module, ModuleT, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use npr_nets::SeededInit;
use npr_vision::resnet::{BasicBlock, Conv, max_pool_3x3_s2};
use npr_vision::{ResNet18, ResNet18Config, Stem};

#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn seeded(varmap: &VarMap, seed: u64) -> VarBuilder<'static> {
    SeededInit::var_builder(varmap, seed, &Device::Cpu)
}

fn input(shape: (usize, usize, usize, usize), seed: u64) -> Tensor {
    let count = shape.0 * shape.1 * shape.2 * shape.3;
    let values = (0..count)
        .map(|i| (((i as u64 * 2_654_435_761 + seed) % 1000) as f32 / 500.0) - 1.0)
        .collect::<Vec<_>>();
    Tensor::from_vec(values, shape, &Device::Cpu).unwrap()
}

fn max_abs_diff(a: &Tensor, b: &Tensor) -> f32 {
    let diff = |a: &Tensor, b: &Tensor| (a - b)?.abs()?.flatten_all()?.max(0)?.to_scalar();
    diff(a, b).unwrap()
}

/// Logits `N by C` for both stems, in train and evaluation mode, at the default side and an odd one.
#[test]
fn output_shapes() {
    for stem in [Stem::ImageNet, Stem::Small] {
        for size in [64, 37] {
            let config = ResNet18Config {
                classes: 5,
                input_size: size,
                base_width: 8,
                stem,
            };
            let varmap = VarMap::new();
            let net = ResNet18::new(config, seeded(&varmap, 1)).unwrap();
            let x = input((3, 3, size, size), 7);
            for train in [true, false] {
                assert_eq!(
                    net.forward_t(&x, train).unwrap().dims(),
                    [3, 5],
                    "{stem:?} {size} {train}"
                );
            }
        }
    }
}

/// torchvision's resnet18 (ImageNet stem, width 64, 1000 classes) has 11,689,512 parameters;
/// the batch-norm running statistics are buffers, not parameters.
#[test]
fn imagenet_parameter_count() {
    let varmap = VarMap::new();
    let config = ResNet18Config {
        classes: 1000,
        input_size: 224,
        base_width: 64,
        stem: Stem::ImageNet,
    };
    ResNet18::new(
        config,
        VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu),
    )
    .unwrap();
    let data = varmap.data().lock().unwrap();
    let parameters: usize = data
        .iter()
        .filter(|(name, _)| !name.ends_with("running_mean") && !name.ends_with("running_var"))
        .map(|(_, v)| v.elem_count())
        .sum();
    assert_eq!(parameters, 11_689_512);
    assert!(data.contains_key("layer2.0.downsample.0.weight"));
    assert!(data.contains_key("layer4.1.bn2.running_var"));
    assert_eq!(data["fc.weight"].dims(), [1000, 512]);
}

/// The im2col convolution equals candle's `conv2d`, value and gradients (input and weight), for
/// the kernel / stride / padding combinations of ResNet-18, on a non-contiguous input.
#[test]
fn convolution_matches_candle() {
    for (k, stride, pad) in [(7, 2, 3), (3, 1, 1), (3, 2, 1), (1, 2, 0)] {
        let varmap = VarMap::new();
        let conv = Conv::new(4, 6, k, stride, pad, seeded(&varmap, 3)).unwrap();
        let weight = varmap.data().lock().unwrap()["weight"].as_tensor().clone();
        // A transposed view, as the network passes batch-norm outputs.
        let x = Var::from_tensor(&input((4, 2, 11, 9), 5).transpose(0, 1).unwrap()).unwrap();
        let ours = conv.forward(x.as_tensor()).unwrap();
        let theirs = x.as_tensor().conv2d(&weight, pad, stride, 1, 1).unwrap();
        assert_eq!(ours.dims(), theirs.dims());
        assert!(max_abs_diff(&ours, &theirs) < 1e-5, "k {k} stride {stride}");
        let probe = input(ours.dims4().unwrap(), 11);
        let g_ours = (&ours * &probe)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let g_theirs = (&theirs * &probe)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        for t in [x.as_tensor(), &weight] {
            let (a, b) = (g_ours.get(t).unwrap(), g_theirs.get(t).unwrap());
            assert!(
                max_abs_diff(a, b) < 1e-4,
                "k {k} stride {stride}: {}",
                max_abs_diff(a, b)
            );
        }
    }
}

/// For every parameter and the input θ_i, `⟨∂L/∂θ_i, v_i⟩` by backprop against the central
/// difference `(L(θ_i + εv_i) − L(θ_i − εv_i)) / 2ε` along a fixed direction `v_i`, in train mode.
fn check_directional_derivatives(varmap: &VarMap, x: &Var, loss: impl Fn(&Tensor) -> Tensor) {
    let mut vars: Vec<(String, Var)> = varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .filter(|(name, _)| !name.contains("running"))
        .map(|(name, v)| (name.clone(), v.clone()))
        .collect();
    vars.sort_by(|a, b| a.0.cmp(&b.0));
    vars.push(("input".into(), x.clone()));
    let grads = loss(x.as_tensor()).backward().unwrap();
    let eps = 1e-3;
    for (i, (name, var)) in vars.iter().enumerate() {
        let values = (0..var.elem_count())
            .map(|j| ((j as u64 * 40_503 + i as u64 * 7919) % 2001) as f32 / 1000.0 - 1.0)
            .collect::<Vec<_>>();
        let direction = Tensor::from_vec(values, var.shape(), &Device::Cpu).unwrap();
        let g = grads
            .get(var.as_tensor())
            .expect("every parameter gets a gradient");
        let analytic = (g * &direction)
            .unwrap()
            .sum_all()
            .unwrap()
            .to_scalar::<f32>()
            .unwrap();
        let original = var.as_tensor().copy().unwrap();
        let at = |sign: f64| {
            var.set(&(&original + (&direction * (sign * eps)).unwrap()).unwrap())
                .unwrap();
            loss(x.as_tensor()).to_scalar::<f32>().unwrap()
        };
        let numeric = (at(1.0) - at(-1.0)) / (2.0 * eps as f32);
        var.set(&original).unwrap();
        assert!(
            (analytic - numeric).abs() <= 5e-2 * analytic.abs() + 1e-2,
            "{name}: backprop {analytic}, finite difference {numeric}"
        );
    }
}

/// A projection block (stride 2, width change; train-mode batch norm) has the gradients of its
/// finite differences, for every parameter and the input. With the im2col convolution checked
/// against candle's and the max pool against brute force, this covers every kind of layer of
/// the network. (A whole network is not checked this way in f32: at the widths a quick test can
/// afford its ReLUs' kinks make the central difference jump with ε — measured at ε = 3e-3,
/// 1e-3, 2e-4 and 5e-5, converging on backprop's value only at the smallest.)
#[test]
fn block_gradients_match_finite_differences() {
    let varmap = VarMap::new();
    let block = BasicBlock::new(3, 4, 2, seeded(&varmap, 5)).unwrap();
    let x = Var::from_tensor(&input((2, 3, 7, 7), 3)).unwrap();
    let probe = input((2, 4, 4, 4), 9);
    check_directional_derivatives(&varmap, &x, |x| {
        (block.forward_t(x, true).unwrap() * &probe)
            .unwrap()
            .sum_all()
            .unwrap()
    });
}

/// The 3×3 stride-2 max pool with padding 1 equals the brute-force maximum over each window
/// (PyTorch's −∞ padding), and its gradient sends each output's gradient to its window's
/// maximum, on an odd and an even side (distinct positive values: no ties).
#[test]
fn max_pool_matches_brute_force() {
    for side in [7, 8] {
        let (n, c) = (2, 3);
        let count = n * c * side * side;
        let values: Vec<f32> = (0..count)
            .map(|i| ((i * 7919) % count) as f32 + 1.0)
            .collect();
        let x = Var::from_tensor(
            &Tensor::from_vec(values.clone(), (n, c, side, side), &Device::Cpu).unwrap(),
        )
        .unwrap();
        let pooled = max_pool_3x3_s2(x.as_tensor()).unwrap();
        let out = side.div_ceil(2);
        assert_eq!(pooled.dims(), [n, c, out, out]);
        let probe = input((n, c, out, out), 4);
        let grad = (&pooled * &probe)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let grad = grad
            .get(x.as_tensor())
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap();
        let (pooled, probe) = (
            pooled.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            probe.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
        );
        let mut expected_grad = vec![0f32; count];
        for plane in 0..n * c {
            for oy in 0..out {
                for ox in 0..out {
                    let window = (0..9).filter_map(|t| {
                        let (y, x) = (
                            (2 * oy + t / 3).checked_sub(1)?,
                            (2 * ox + t % 3).checked_sub(1)?,
                        );
                        (y < side && x < side).then_some((plane * side + y) * side + x)
                    });
                    let arg = window
                        .max_by(|&a, &b| values[a].total_cmp(&values[b]))
                        .unwrap();
                    let o = (plane * out + oy) * out + ox;
                    assert_eq!(pooled[o], values[arg], "side {side}, output {o}");
                    expected_grad[arg] += probe[o];
                }
            }
        }
        assert_eq!(grad, expected_grad, "side {side}");
    }
}
