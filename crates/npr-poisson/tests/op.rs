//! The candle operation: exactness through f32 tensors, gradients against central finite
//! differences in f64, autograd with `Var`, shapes, dtypes and devices.

mod common;

use candle_core::{DType, Device, IndexOp, Tensor, Var};
use common::{Rng, deform, max_error_up_to_translation, size, sumner_set, torus};
use npr_geom::ops::{FaceGradients, FaceJacobians};
use npr_geom::{DVec3, TriMesh};
use npr_poisson::{NullSpace, PoissonError, PoissonSolver};

/// `J  #B by #F by 3 by 3` of `poses` relative to `template`, as a tensor of `dtype`.
fn jacobian_tensor(template: &TriMesh, poses: &[TriMesh], dtype: DType) -> Tensor {
    let grads = FaceGradients::new(template).unwrap();
    let flat: Vec<f64> = FaceJacobians::of_poses(&grads, poses)
        .unwrap()
        .iter()
        .flat_map(|j| j.as_flat().iter().copied())
        .collect();
    Tensor::from_vec(
        flat,
        (poses.len(), template.face_count(), 3, 3),
        &Device::Cpu,
    )
    .unwrap()
    .to_dtype(dtype)
    .unwrap()
}

fn to_points(t: &Tensor) -> Vec<DVec3> {
    t.to_dtype(DType::F64)
        .unwrap()
        .to_vec2::<f64>()
        .unwrap()
        .iter()
        .map(|p| DVec3::new(p[0], p[1], p[2]))
        .collect()
}

#[test]
fn f32_tensor_path_solves_real_poses_back_to_1e4() {
    let (template, poses) = match sumner_set("cat") {
        Some(set) => set,
        None => {
            let t = torus(60, 30);
            let poses = (1..4).map(|i| deform(&t, 0.3 * i as f64)).collect();
            (t, poses)
        }
    };
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    let j = jacobian_tensor(&template, &poses, DType::F32);
    let v = solver.solve_tensor(&j).unwrap();
    assert_eq!(v.dims(), &[poses.len(), template.vertex_count(), 3]);
    assert_eq!(v.dtype(), DType::F32);
    let worst = poses
        .iter()
        .enumerate()
        .map(|(b, pose)| {
            max_error_up_to_translation(pose.positions(), &to_points(&v.i(b).unwrap())) / size(pose)
        })
        .fold(0.0, f64::max);
    eprintln!(
        "{} through f32 tensors: relative max error {worst:.2e}",
        template.name()
    );
    assert!(worst < 1e-4, "{worst:e}");
}

#[test]
fn backward_matches_central_finite_differences_in_f64() {
    let template = deform(&torus(12, 8), 0.4);
    let target = deform(&template, 0.6);
    for null_space in [NullSpace::PinVertexZero, NullSpace::soft_pin()] {
        let solver = PoissonSolver::new(&template, null_space).unwrap();
        let j0 = jacobian_tensor(&template, &[template.clone(), template.clone()], DType::F64);
        let mut rng = Rng::new(3);
        let noise = Tensor::from_vec(rng.vec(j0.elem_count()), j0.shape(), &Device::Cpu).unwrap();
        let j0 = (j0 + noise.affine(0.1, 0.0).unwrap()).unwrap();
        let goal = Tensor::from_vec(
            common::centred(target.positions())
                .iter()
                .flat_map(|p| p.to_array())
                .collect::<Vec<_>>(),
            (1, template.vertex_count(), 3),
            &Device::Cpu,
        )
        .unwrap();
        let weights = Tensor::from_vec(
            rng.vec(2 * template.vertex_count() * 3),
            (2, template.vertex_count(), 3),
            &Device::Cpu,
        )
        .unwrap();
        // A non-linear loss of the solution: Σ w ⊙ (V − goal)² + Σ sin(V).
        let loss = |j: &Tensor| -> Tensor {
            let v = solver.solve_tensor(j).unwrap();
            let d = v.broadcast_sub(&goal).unwrap();
            ((d.sqr().unwrap() * &weights).unwrap().sum_all().unwrap()
                + v.sin().unwrap().sum_all().unwrap())
            .unwrap()
        };
        let var = Var::from_tensor(&j0).unwrap();
        let grads = loss(var.as_tensor()).backward().unwrap();
        let grad = grads
            .get(var.as_tensor())
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1::<f64>()
            .unwrap();
        let base = j0.flatten_all().unwrap().to_vec1::<f64>().unwrap();
        let h = 1e-5;
        let mut worst: f64 = 0.0;
        let scale = grad.iter().fold(0.0f64, |m, g| m.max(g.abs()));
        for k in (0..base.len()).step_by(base.len() / 40) {
            let mut plus = base.clone();
            let mut minus = base.clone();
            plus[k] += h;
            minus[k] -= h;
            let f = |x: Vec<f64>| {
                loss(&Tensor::from_vec(x, j0.shape(), &Device::Cpu).unwrap())
                    .to_scalar::<f64>()
                    .unwrap()
            };
            let fd = (f(plus) - f(minus)) / (2.0 * h);
            worst = worst.max((fd - grad[k]).abs() / scale);
        }
        eprintln!("{null_space:?}: max |FD − backward| / max |grad| = {worst:.2e}");
        assert!(worst < 1e-7, "{worst:e}");
    }
}

#[test]
fn gradients_flow_through_var_in_f32_and_accumulate() {
    let template = torus(10, 6);
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    let j = jacobian_tensor(&template, std::slice::from_ref(&template), DType::F32);
    let var = Var::from_tensor(&j).unwrap();
    // Two uses of the op in one graph: the gradients add up.
    let v1 = solver.solve_tensor(var.as_tensor()).unwrap();
    let v2 = solver
        .solve_tensor(&var.as_tensor().affine(2.0, 0.0).unwrap())
        .unwrap();
    let loss = (v1.sum_all().unwrap() * 0.0).unwrap()
        + (v2.sqr().unwrap().sum_all().unwrap() + v1.sqr().unwrap().sum_all().unwrap()).unwrap();
    let grads = loss.unwrap().backward().unwrap();
    let g = grads.get(var.as_tensor()).unwrap();
    assert_eq!(g.dims(), j.dims());
    assert_eq!(g.dtype(), DType::F32);
    // d/dJ (|S 2J|² + |S J|²) = 2·2 Sᵀ S 2J + 2 Sᵀ S J = 10 Sᵀ S J.
    let v = solver.solve_tensor(&j).unwrap();
    let expect = solver
        .adjoint_tensor(&v)
        .unwrap()
        .affine(10.0, 0.0)
        .unwrap();
    let diff = max_abs::<f32>(&(g - &expect).unwrap());
    let scale = max_abs::<f32>(&expect);
    assert!(diff <= 1e-5 * scale, "{diff} vs {scale}");
}

#[test]
fn unbatched_and_strided_inputs_are_accepted() {
    let template = torus(10, 6);
    let pose = deform(&template, 0.5);
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    let j = jacobian_tensor(&template, std::slice::from_ref(&pose), DType::F64);
    let batched = solver.solve_tensor(&j).unwrap();
    let single = solver.solve_tensor(&j.squeeze(0).unwrap()).unwrap();
    assert_eq!(single.dims(), &[template.vertex_count(), 3]);
    // A transposed-then-transposed-back view is not contiguous in memory order of its strides.
    let strided = j
        .transpose(2, 3)
        .unwrap()
        .contiguous()
        .unwrap()
        .transpose(2, 3)
        .unwrap();
    assert!(!strided.is_contiguous());
    let from_strided = solver.solve_tensor(&strided).unwrap();
    for t in [&single.unsqueeze(0).unwrap(), &from_strided] {
        let d = max_abs::<f64>(&(t - &batched).unwrap());
        assert!(d < 1e-14);
    }
    assert!(max_error_up_to_translation(pose.positions(), &to_points(&single)) < 1e-12);
}

#[test]
fn wrong_shapes_and_dtypes_are_rejected() {
    let template = torus(10, 6);
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    let bad = Tensor::zeros((2, 121, 3, 3), DType::F32, &Device::Cpu).unwrap();
    let err = solver.solve_tensor(&bad).unwrap_err();
    assert!(matches!(err, PoissonError::ShapeMismatch { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains("[B, 120, 3, 3]") && msg.contains("[2, 121, 3, 3]"),
        "{msg}"
    );
    let err = solver
        .solve_tensor(&Tensor::zeros((120, 9), DType::F32, &Device::Cpu).unwrap())
        .unwrap_err();
    assert!(err.to_string().contains("[120, 9]"), "{err}");
    let err = solver
        .solve_tensor(&Tensor::zeros((1, 120, 3, 3), DType::BF16, &Device::Cpu).unwrap())
        .unwrap_err();
    assert!(
        matches!(err, PoissonError::UnsupportedDtype { .. }),
        "{err:?}"
    );
    let err = solver
        .adjoint_tensor(&Tensor::zeros((1, 61, 3), DType::F32, &Device::Cpu).unwrap())
        .unwrap_err();
    assert!(err.to_string().contains("[B, 60, 3]"), "{err}");
    // Errors from inside the operation keep their message.
    let nan = Tensor::full(f32::NAN, (1, 120, 3, 3), &Device::Cpu).unwrap();
    let err = solver.solve_tensor(&nan).unwrap_err();
    assert!(
        err.to_string()
            .contains("jacobians: entry [0, 0, 0, 0] is NaN"),
        "{err}"
    );
}

/// Runs on a CUDA (or Metal) device when the crate is built with that backend and a device is
/// present; otherwise it says so and passes.
#[test]
fn gradients_flow_across_a_device_hop() {
    let device = match (Device::new_cuda(0), Device::new_metal(0)) {
        (Ok(d), _) | (_, Ok(d)) => d,
        (Err(cuda), Err(metal)) => {
            eprintln!(
                "skipping the device-hop test: no CUDA device ({cuda}) and no Metal device ({metal})"
            );
            return;
        }
    };
    let template = torus(10, 6);
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    let j = jacobian_tensor(&template, &[deform(&template, 0.4)], DType::F32);
    let grad_on = |dev: &Device| {
        let var = Var::from_tensor(&j.to_device(dev).unwrap()).unwrap();
        let v = solver.solve_tensor(var.as_tensor()).unwrap();
        assert!(v.device().same_device(dev));
        let grads = v.sqr().unwrap().sum_all().unwrap().backward().unwrap();
        grads
            .get(var.as_tensor())
            .unwrap()
            .to_device(&Device::Cpu)
            .unwrap()
    };
    let diff = max_abs::<f32>(&(grad_on(&device) - grad_on(&Device::Cpu)).unwrap());
    assert!(diff < 1e-5);
}

/// `max |t|` over every element, as a scalar of `T` (the tensor's dtype).
fn max_abs<T: candle_core::WithDType>(t: &Tensor) -> T {
    t.abs()
        .unwrap()
        .max_all()
        .unwrap()
        .to_scalar::<T>()
        .unwrap()
}
