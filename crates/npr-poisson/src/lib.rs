//! # npr-poisson
//!
//! The differentiable Poisson solve of npr: a pose applier predicts one 3×3 Jacobian per face of a
//! template mesh, and this crate turns a batch of Jacobian fields back into vertex positions.
//!
//! - [`PoissonSolver`] builds `G`, `M` and `L = Gᵀ M G` in f64 from npr-geom's operators once per
//!   template and factorizes the system once with faer's sparse Cholesky (AMD ordering); every
//!   solve and every backward pass reuses that factor.
//! - [`PoissonSolver::solve`] / [`PoissonSolver::solve_flat`]: `J  #B by #F by 3 by 3` →
//!   `V  #B by #V by 3`, centred on the vertex mean; [`PoissonSolver::adjoint_flat`] is the
//!   backward pass.
//! - [`PoissonSolveOp`] / [`PoissonSolver::solve_tensor`]: the same as a candle operation with a
//!   backward pass, for f32 and f64 tensors on any device.
//!
//! Jacobians follow npr-geom's layout ([`npr_geom::ops::Jacobian`]): row-major, `J[f][r][c] =
//! ∂x_r/∂c`, so the Jacobians of a pose taken with the template's gradients solve back to the pose.

mod error;
mod op;
mod solver;
mod triangular;

pub use error::{PoissonError, Result};
pub use op::PoissonSolveOp;
pub use solver::{
    DEFAULT_SOFT_PIN_WEIGHT, Element, NullSpace, PoissonSolver, SUPERNODAL_FROM_VERTICES,
    symbolic_params,
};
