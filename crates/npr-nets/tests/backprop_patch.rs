//! The patched gradient accumulation of candle-core (`patches/README.md`): the first
//! contribution to a gradient is stored as it is, later ones are added. These cases pin the
//! sums exactly (one consumer, several consumers, subtraction, broadcasts, a tensor used by
//! itself) and a small network's gradients against central finite differences in f64.

mod common;

use candle_core::{DType, Device, Tensor, Var};

use common::seeded_randn;

fn values(t: &Tensor) -> Vec<f64> {
    t.flatten_all().unwrap().to_vec1::<f64>().unwrap()
}

fn var(v: &[f64]) -> Var {
    Var::from_tensor(&Tensor::new(v, &Device::Cpu).unwrap()).unwrap()
}

#[test]
fn gradient_sums_are_exact() {
    let x = var(&[1.0, -2.0, 3.5]);
    // One consumer of x in each term, three terms: d/dx (x + x + 3x) = 5.
    let y = ((x.as_tensor() + x.as_tensor()).unwrap() + (x.as_tensor() * 3.0).unwrap())
        .unwrap()
        .sum_all()
        .unwrap();
    let g = y.backward().unwrap();
    assert_eq!(values(g.get(&x).unwrap()), [5.0; 3]);

    // x² − x: the product rule adds two contributions, the subtraction a negated one.
    let y = (x.as_tensor().sqr().unwrap() - x.as_tensor())
        .unwrap()
        .sum_all()
        .unwrap();
    let g = y.backward().unwrap();
    assert_eq!(values(g.get(&x).unwrap()), [1.0, -5.0, 6.0]);

    // a − b: the first (and only) contribution to b is negated.
    let (a, b) = (var(&[1.0, 2.0]), var(&[4.0, 8.0]));
    let y = (a.as_tensor() - b.as_tensor()).unwrap().sum_all().unwrap();
    let g = y.backward().unwrap();
    assert_eq!(values(g.get(&a).unwrap()), [1.0, 1.0]);
    assert_eq!(values(g.get(&b).unwrap()), [-1.0, -1.0]);

    // A broadcast over 4 rows sums 4 contributions per element; the gradient keeps x's shape
    // and is contiguous.
    let y = x
        .as_tensor()
        .unsqueeze(0)
        .unwrap()
        .broadcast_as((4, 3))
        .unwrap()
        .sum_all()
        .unwrap();
    let g = y.backward().unwrap();
    let gx = g.get(&x).unwrap();
    assert_eq!(gx.dims(), [3]);
    assert!(gx.is_contiguous());
    assert_eq!(values(gx), [4.0; 3]);

    // A transposed view's gradient is stored contiguous too.
    let m = Var::from_tensor(
        &Tensor::arange(0.0, 6.0, &Device::Cpu)
            .unwrap()
            .reshape((2, 3))
            .unwrap(),
    )
    .unwrap();
    let w = Tensor::new(&[[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]], &Device::Cpu).unwrap();
    let y = (m.as_tensor().t().unwrap() * &w)
        .unwrap()
        .sum_all()
        .unwrap();
    let g = y.backward().unwrap();
    let gm = g.get(&m).unwrap();
    assert!(gm.is_contiguous());
    assert_eq!(values(gm), [1.0, 3.0, 5.0, 2.0, 4.0, 6.0]);
}

/// `loss(W) = Σ ReLU(x Wᵀ + b)² + Σ (x Wᵀ)`: W feeds two branches, so its gradient has two
/// contributions.
fn loss(x: &Tensor, w: &Tensor, b: &Tensor) -> Tensor {
    let h = x.matmul(&w.t().unwrap()).unwrap();
    let y = h.broadcast_add(b).unwrap().relu().unwrap();
    (y.sqr().unwrap().sum_all().unwrap() + h.sum_all().unwrap()).unwrap()
}

#[test]
fn network_gradients_match_finite_differences() {
    let dev = Device::Cpu;
    // Seeded draws (candle's `Tensor::randn` is not seedable): a draw with a pre-activation
    // within `eps` of ReLU's kink would fail the comparison, so the test must not change per run.
    let randn = |std: f32, dims: &[usize], seed: u64| {
        seeded_randn(std, dims, seed).to_dtype(DType::F64).unwrap()
    };
    let x = randn(1.0, &[7, 5], 4);
    let w = Var::from_tensor(&randn(0.5, &[4, 5], 5)).unwrap();
    let b = Var::from_tensor(&randn(0.5, &[4], 6)).unwrap();
    let g = loss(&x, w.as_tensor(), b.as_tensor()).backward().unwrap();
    let (gw, gb) = (values(g.get(&w).unwrap()), values(g.get(&b).unwrap()));
    let eps = 1e-6;
    let numeric = |param: &Var, i: usize| -> f64 {
        let base = values(param.as_tensor());
        let shape = param.as_tensor().shape().clone();
        let at = |d: f64| {
            let mut v = base.clone();
            v[i] += d;
            let t = Tensor::from_vec(v, shape.clone(), &dev).unwrap();
            let l = if std::ptr::eq(param, &w) {
                loss(&x, &t, b.as_tensor())
            } else {
                loss(&x, w.as_tensor(), &t)
            };
            l.to_scalar::<f64>().unwrap()
        };
        (at(eps) - at(-eps)) / (2.0 * eps)
    };
    for (i, analytic) in gw.iter().enumerate() {
        let n = numeric(&w, i);
        assert!(
            (analytic - n).abs() < 1e-6 * (1.0 + n.abs()),
            "dW[{i}] {analytic} vs {n}"
        );
    }
    for (i, analytic) in gb.iter().enumerate() {
        let n = numeric(&b, i);
        assert!(
            (analytic - n).abs() < 1e-6 * (1.0 + n.abs()),
            "db[{i}] {analytic} vs {n}"
        );
    }
}

/// Tensors that depend on no variable (data, detached weights) get no gradient, and the
/// variables' gradients are what they were: `y = Σ (x W) ⊙ c / d` with `x`, `c`, `d` data and
/// `W` a variable, against the closed form `∂y/∂W = xᵀ (c / d)`.
#[test]
fn constants_get_no_gradient() {
    let dev = Device::Cpu;
    let x = Tensor::new(&[[1.0, 2.0], [-1.0, 0.5], [3.0, -2.0]], &dev).unwrap();
    let w = Var::from_tensor(&Tensor::new(&[[0.5, -1.0, 2.0], [1.5, 0.25, -0.75]], &dev).unwrap())
        .unwrap();
    let c = Tensor::new(&[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [7.0, 8.0, 9.0]], &dev).unwrap();
    let d = Tensor::new(&[[2.0, 4.0, 8.0], [2.0, 4.0, 8.0], [2.0, 4.0, 8.0]], &dev).unwrap();
    let frozen = w.as_tensor().detach();
    let y = ((x.matmul(w.as_tensor()).unwrap() * &c).unwrap() / &d)
        .unwrap()
        .sum_all()
        .unwrap();
    // A branch through the detached copy contributes nothing to W and stores nothing.
    let y = (y
        + (x.matmul(&frozen).unwrap() * &c)
            .unwrap()
            .sum_all()
            .unwrap())
    .unwrap();
    let g = y.backward().unwrap();
    for constant in [&x, &c, &d, &frozen] {
        assert!(g.get(constant).is_none(), "a gradient for data");
    }
    let expected = x.t().unwrap().matmul(&(&c / &d).unwrap()).unwrap();
    assert_eq!(values(g.get(&w).unwrap()), values(&expected));
}
