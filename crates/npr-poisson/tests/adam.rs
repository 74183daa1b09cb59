//! Optimizing Jacobians through the solve: Adam (hand-written, weight decay 0) starting from the
//! template's Jacobians matches a posed mesh, with the vertex error falling by more than 100×.

mod common;

use candle_core::{DType, Device, Tensor, Var};
use common::{centred, deform, torus};
use npr_geom::ops::{FaceGradients, FaceJacobians};
use npr_poisson::{NullSpace, PoissonSolver};

/// Adam on one variable (Kingma & Ba), without weight decay.
struct Adam {
    lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    step: i32,
    m: Tensor,
    v: Tensor,
}

impl Adam {
    fn new(var: &Var, lr: f64) -> Self {
        let zeros = var.as_tensor().zeros_like().unwrap();
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            step: 0,
            m: zeros.clone(),
            v: zeros,
        }
    }

    fn update(&mut self, var: &Var, grad: &Tensor) {
        self.step += 1;
        self.m = ((&self.m * self.beta1).unwrap() + (grad * (1.0 - self.beta1)).unwrap()).unwrap();
        self.v = ((&self.v * self.beta2).unwrap()
            + (grad.sqr().unwrap() * (1.0 - self.beta2)).unwrap())
        .unwrap();
        let m_hat = (&self.m / (1.0 - self.beta1.powi(self.step))).unwrap();
        let v_hat = (&self.v / (1.0 - self.beta2.powi(self.step))).unwrap();
        let delta = (m_hat / (v_hat.sqrt().unwrap() + self.eps).unwrap()).unwrap();
        var.set(&(var.as_tensor() - (delta * self.lr).unwrap()).unwrap())
            .unwrap();
    }
}

#[test]
fn adam_through_the_solve_matches_a_posed_mesh() {
    let template = torus(25, 20);
    let target = deform(&template, 0.8);
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    let grads = FaceGradients::new(&template).unwrap();
    let j0: Vec<f32> = FaceJacobians::of_pose(&grads, &template)
        .unwrap()
        .to_f32_flat();
    let j = Var::from_tensor(
        &Tensor::from_vec(j0, (1, template.face_count(), 3, 3), &Device::Cpu).unwrap(),
    )
    .unwrap();
    let goal: Vec<f32> = centred(target.positions())
        .iter()
        .flat_map(|p| p.to_array())
        .map(|x| x as f32)
        .collect();
    let goal = Tensor::from_vec(goal, (1, template.vertex_count(), 3), &Device::Cpu).unwrap();
    let max_error = |v: &Tensor| -> f32 {
        (v - &goal)
            .unwrap()
            .sqr()
            .unwrap()
            .sum_keepdim(2)
            .unwrap()
            .sqrt()
            .unwrap()
            .max_all()
            .unwrap()
            .to_scalar()
            .unwrap()
    };
    let start = std::time::Instant::now();
    let initial = max_error(&solver.solve_tensor(j.as_tensor()).unwrap());
    let lr0 = 0.05;
    let mut adam = Adam::new(&j, lr0);
    // Measured: 1000 steps at lr 0.05 give about 28000x; 500 steps about 600x.
    let steps = 1000;
    let mut last = initial;
    for step in 0..steps {
        // Cosine decay keeps the last steps from oscillating.
        adam.lr =
            lr0 * 0.5 * (1.0 + (std::f64::consts::PI * step as f64 / steps as f64).cos()) + 1e-4;
        let v = solver.solve_tensor(j.as_tensor()).unwrap();
        let loss = (&v - &goal).unwrap().sqr().unwrap().mean_all().unwrap();
        let g = loss.backward().unwrap();
        adam.update(&j, g.get(j.as_tensor()).unwrap());
        if step % (steps / 4) == 0 {
            last = max_error(&v);
            eprintln!(
                "step {step}: loss {:.3e}, max vertex error {last:.3e}",
                loss.to_scalar::<f32>().unwrap()
            );
        }
    }
    let fin = max_error(&solver.solve_tensor(j.as_tensor()).unwrap());
    eprintln!(
        "{} V: max vertex error {initial:.3e} -> {fin:.3e} ({:.0}x) in {steps} Adam steps, {:.2?}",
        template.vertex_count(),
        initial / fin,
        start.elapsed()
    );
    assert!(last.is_finite());
    assert_eq!(j.as_tensor().dtype(), DType::F32);
    assert!(initial / fin >= 100.0, "{initial} -> {fin}");
}
