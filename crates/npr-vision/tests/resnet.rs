//! The ResNet-18 network: shapes, parameter count, the im2col convolution against candle's,
//! a finite-difference gradient check.

use candle_core::{DType, Device, Module, ModuleT, Tensor, Var};
use candle_nn::{VarBuilder, VarMap};
use npr_nets::SeededInit;
use npr_vision::resnet::{BasicBlock, Conv};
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
    (a - b).unwrap().abs().unwrap().flatten_all().unwrap().max(0).unwrap().to_scalar().unwrap()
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
                assert_eq!(net.forward_t(&x, train).unwrap().dims(), [3, 5], "{stem:?} {size} {train}");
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
    ResNet18::new(config, VarBuilder::from_varmap(&varmap, DType::F32, &Device::Cpu)).unwrap();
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
        let g_ours = (&ours * &probe).unwrap().sum_all().unwrap().backward().unwrap();
        let g_theirs = (&theirs * &probe).unwrap().sum_all().unwrap().backward().unwrap();
        for t in [x.as_tensor(), &weight] {
            let (a, b) = (g_ours.get(t).unwrap(), g_theirs.get(t).unwrap());
            assert!(max_abs_diff(a, b) < 1e-4, "k {k} stride {stride}: {}", max_abs_diff(a, b));
        }
    }
}

/// `Σ_i ⟨∂L/∂θ_i, v_i⟩` by backprop against the central difference `(L(θ + εv) − L(θ − εv)) / 2ε`
/// along a fixed direction `v` over every parameter and the input, in train mode.
fn check_directional_derivative(varmap: &VarMap, x: &Var, loss: impl Fn(&Tensor) -> Tensor) {
    let mut vars: Vec<Var> = varmap
        .data()
        .lock()
        .unwrap()
        .iter()
        .filter(|(name, _)| !name.contains("running"))
        .map(|(_, v)| v.clone())
        .collect();
    vars.push(x.clone());
    let directions: Vec<Tensor> = vars
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let d = v.elem_count();
            let values = (0..d)
                .map(|j| ((j as u64 * 40_503 + i as u64 * 7919) % 2001) as f32 / 1000.0 - 1.0)
                .collect::<Vec<_>>();
            Tensor::from_vec(values, v.shape(), &Device::Cpu).unwrap()
        })
        .collect();
    let grads = loss(x.as_tensor()).backward().unwrap();
    let analytic: f32 = vars
        .iter()
        .zip(&directions)
        .map(|(v, d)| {
            let g = grads.get(v.as_tensor()).expect("every parameter gets a gradient");
            (g * d).unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap()
        })
        .sum();
    let originals: Vec<Tensor> = vars.iter().map(|v| v.as_tensor().copy().unwrap()).collect();
    let eps = 1e-2;
    let shifted = |sign: f64| -> f32 {
        for ((v, w), d) in vars.iter().zip(&originals).zip(&directions) {
            v.set(&(w + (d * (sign * eps)).unwrap()).unwrap()).unwrap();
        }
        loss(x.as_tensor()).to_scalar::<f32>().unwrap()
    };
    let numeric = (shifted(1.0) - shifted(-1.0)) / (2.0 * eps as f32);
    for (v, w) in vars.iter().zip(&originals) {
        v.set(w).unwrap();
    }
    let error = (analytic - numeric).abs() / analytic.abs().max(1.0);
    assert!(error < 2e-2, "backprop {analytic}, finite difference {numeric}");
}

/// A projection block (stride 2, width change) and a whole tiny network (ImageNet stem with its
/// max pool, cross-entropy) have the gradients of their finite differences.
#[test]
fn gradients_match_finite_differences() {
    let varmap = VarMap::new();
    let block = BasicBlock::new(3, 4, 2, seeded(&varmap, 5)).unwrap();
    let x = Var::from_tensor(&input((2, 3, 7, 7), 3)).unwrap();
    let probe = input((2, 4, 4, 4), 9);
    check_directional_derivative(&varmap, &x, |x| {
        (block.forward_t(x, true).unwrap() * &probe).unwrap().sum_all().unwrap()
    });

    let varmap = VarMap::new();
    let config = ResNet18Config {
        classes: 3,
        input_size: 20,
        base_width: 4,
        stem: Stem::ImageNet,
    };
    let net = ResNet18::new(config, seeded(&varmap, 6)).unwrap();
    let x = Var::from_tensor(&input((4, 3, 20, 20), 8)).unwrap();
    let labels = Tensor::new(&[0u32, 1, 2, 1], &Device::Cpu).unwrap();
    check_directional_derivative(&varmap, &x, |x| {
        candle_nn::loss::cross_entropy(&net.forward_t(x, true).unwrap(), &labels).unwrap()
    });
}
