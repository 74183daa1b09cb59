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
//!
//! ## Example
//!
//! A pose's own Jacobians, taken with the template's gradients, solve back to the pose (up to
//! the translation the solve removes):
//!
//! ```
//! use npr_geom::ops::{FaceGradients, FaceJacobians};
//! use npr_geom::{DVec3, primitives::torus};
//! use npr_poisson::{NullSpace, PoissonSolver};
//!
//! let rest = torus(24, 12, 1.0, 0.3, 0.1, 7)?;
//! // A shear: z moves with x.
//! let sheared = rest.positions().iter().map(|p| DVec3::new(p.x, p.y, p.z + 0.3 * p.x));
//! let pose = rest.with_positions("sheared", sheared.collect())?;
//!
//! let jacobians = FaceJacobians::of_pose(&FaceGradients::new(&rest)?, &pose)?;
//! let solver = PoissonSolver::new(&rest, NullSpace::PinVertexZero)?;
//! let solved = &solver.solve(&[jacobians])?[0];
//!
//! let centre = |v: &[DVec3]| v.iter().copied().sum::<DVec3>() / v.len() as f64;
//! let (a, b) = (centre(solved), centre(pose.positions()));
//! for (s, p) in solved.iter().zip(pose.positions()) {
//!     assert!(((*s - a) - (*p - b)).length() < 1e-9);
//! }
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Design
//!
//! - Null space: [`NullSpace::PinVertexZero`] (default) removes vertex 0 and re-centres on the
//!   mean; [`NullSpace::SoftPin`] is the reference code's `(LᵀL + λ e₀ e₀ᵀ)` system. Both return
//!   mean-centred vertices. Measured on the Sumner cat and lion (9 poses each): relative max
//!   error 2e-13 / 1e-13 pinned against 3e-9 / 1e-8 soft-pinned (`LᵀL` squares the condition
//!   number), and the soft pin's factor has 4.3× (cat) and 3.0× (lion) the entries (`LᵀL`
//!   couples two-ring neighbours), so the pin is the default and the soft pin is there to
//!   reproduce the reference numerics.
//! - Factorization: f64, AMD ordering, faer's simplicial factor below
//!   [`SUPERNODAL_FROM_VERTICES`] vertices and its supernodal factor above; the numeric
//!   factorization and every solve run sequentially (faer's parallel modes are slower at these
//!   sizes), and batches are split into groups of poses, one per rayon thread.
//! - Simplicial solves use a row-major kernel (all right-hand sides of a row together, gathers
//!   only, four partial sums), which solves 12 and 24 columns about 1.7 to 1.9 times faster than
//!   faer's column-major simplicial solve on the cat and 3 columns as fast.
//! - No dense `#V by #V` matrix is formed anywhere; `G` is used in its compact per-face form.
//! - Errors: every input is checked ([`PoissonError`]); a singular template (several components,
//!   an unreferenced vertex, a zero-area face) is rejected before factorization with the
//!   component count and a hint to clean the mesh.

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
