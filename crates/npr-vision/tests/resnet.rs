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
