//! The Poisson solve as a differentiable candle operation.
//!
//! Forward:
//! - `J  #B by #F by 3 by 3` (or `#F by 3 by 3`), f32 or f64, any device, npr-geom's layout
//! - `V  #B by #V by 3` (or `#V by 3`), same dtype and device, centred on the vertex mean
//!
//! Backward: `∂loss/∂J  #B by #F by 3 by 3` from `∂loss/∂V  #B by #V by 3`, by the adjoint of the
//! solve ([`PoissonSolver::adjoint_flat`]) with the same factorization. The adjoint is itself an
//! operation whose backward pass is the forward solve, so higher derivatives work too.
//!
//! Devices: the solve runs on the CPU in f64. A tensor on another device is moved to the CPU with
//! [`Tensor::to_device`] and the result moved back; `to_device` is recorded by candle's autograd
//! (`Op::ToDevice`, whose backward pass moves the gradient back), so gradients flow across the
//! hop. Only the Jacobians and the vertices cross it.

use candle_core::{CpuStorage, CustomOp1, DType, Device, Layout, Shape, Tensor};

use crate::{PoissonError, PoissonSolver, Result};

/// Which linear map a [`PoissonSolveOp`] applies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Direction {
    /// `J → V`.
    Solve,
    /// `∂loss/∂V → ∂loss/∂J`.
    Adjoint,
}

/// The candle operation: the solve of a [`PoissonSolver`] (or its adjoint) with a backward pass.
///
/// Apply it with [`PoissonSolver::solve_tensor`], which checks shapes and dtypes with precise
/// errors and handles devices; applying it directly with `Tensor::apply_op1` works for
/// contiguous CPU tensors of the right shape. Errors raised inside the operation (for example
/// non-finite Jacobians) reach the caller as [`PoissonError::Candle`] with the
/// [`PoissonError`] message as their text.
#[derive(Clone, Debug)]
pub struct PoissonSolveOp {
    solver: PoissonSolver,
    direction: Direction,
}

impl PoissonSolveOp {
    /// The forward solve `J  #B by #F by 3 by 3` → `V  #B by #V by 3`.
    pub fn solve(solver: PoissonSolver) -> Self {
        Self {
            solver,
            direction: Direction::Solve,
        }
    }

    /// The adjoint `∂loss/∂V  #B by #V by 3` → `∂loss/∂J  #B by #F by 3 by 3`.
    pub fn adjoint(solver: PoissonSolver) -> Self {
        Self {
            solver,
            direction: Direction::Adjoint,
        }
    }

    /// The operation that maps gradients back through this one.
    fn transposed(&self) -> Self {
        Self {
            solver: self.solver.clone(),
            direction: match self.direction {
                Direction::Solve => Direction::Adjoint,
                Direction::Adjoint => Direction::Solve,
            },
        }
    }

    /// Per-pose input dims and output dims of this direction.
    fn dims(&self) -> ([usize; 2], [usize; 2]) {
        let (nf, nv) = (self.solver.face_count(), self.solver.vertex_count());
        match self.direction {
            Direction::Solve => ([nf, 9], [nv, 3]),
            Direction::Adjoint => ([nv, 3], [nf, 9]),
        }
    }

    /// The expected input shape, for messages.
    fn expected(&self, batched: bool) -> String {
        let (nf, nv) = (self.solver.face_count(), self.solver.vertex_count());
        let tail = match self.direction {
            Direction::Solve => format!("{nf}, 3, 3"),
            Direction::Adjoint => format!("{nv}, 3"),
        };
        if batched {
            format!("[B, {tail}]")
        } else {
            format!("[{tail}]")
        }
    }

    fn what(&self) -> &'static str {
        match self.direction {
            Direction::Solve => "jacobians",
            Direction::Adjoint => "vertex gradients",
        }
    }

    /// Checks a batched input shape and returns the batch size.
    fn batch_of(&self, dims: &[usize]) -> Result<usize> {
        let ok = match self.direction {
            Direction::Solve => dims.len() == 4 && dims[1..] == [self.solver.face_count(), 3, 3],
            Direction::Adjoint => dims.len() == 3 && dims[1..] == [self.solver.vertex_count(), 3],
        };
        if ok {
            Ok(dims[0])
        } else {
            Err(PoissonError::ShapeMismatch {
                what: self.what(),
                expected: self.expected(true),
                actual: format!("{dims:?}"),
            })
        }
    }

    fn out_shape(&self, batch: usize) -> Shape {
        let (_, [n, k]) = self.dims();
        match self.direction {
            Direction::Solve => Shape::from((batch, n, k)),
            Direction::Adjoint => Shape::from((batch, n, 3, 3)),
        }
    }

    fn run<T: crate::Element>(&self, input: &[T], batch: usize) -> Result<Vec<T>> {
        let (_, [n, k]) = self.dims();
        let mut out = vec![T::from_f64(0.0); batch * n * k];
        match self.direction {
            Direction::Solve => self.solver.solve_flat(input, &mut out)?,
            Direction::Adjoint => self.solver.adjoint_flat(input, &mut out)?,
        }
        Ok(out)
    }

    /// Applies the operation to a batched tensor on any device (moving it through the CPU).
    fn apply(&self, input: &Tensor) -> candle_core::Result<Tensor> {
        let device = input.device().clone();
        let cpu = input.to_device(&Device::Cpu)?.contiguous()?;
        cpu.apply_op1(self.clone())?.to_device(&device)
    }
}

impl CustomOp1 for PoissonSolveOp {
    fn name(&self) -> &'static str {
        match self.direction {
            Direction::Solve => "npr-poisson-solve",
            Direction::Adjoint => "npr-poisson-adjoint",
        }
    }

    fn cpu_fwd(
        &self,
        storage: &CpuStorage,
        layout: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let batch = self
            .batch_of(layout.dims())
            .map_err(candle_core::Error::wrap)?;
        let Some((start, end)) = layout.contiguous_offsets() else {
            return Err(candle_core::Error::wrap(PoissonError::ShapeMismatch {
                what: self.what(),
                expected: "a contiguous tensor (call `.contiguous()` first)".into(),
                actual: format!("strides {:?}", layout.stride()),
            }));
        };
        let out = match storage {
            CpuStorage::F32(data) => CpuStorage::F32(
                self.run(&data[start..end], batch)
                    .map_err(candle_core::Error::wrap)?,
            ),
            CpuStorage::F64(data) => CpuStorage::F64(
                self.run(&data[start..end], batch)
                    .map_err(candle_core::Error::wrap)?,
            ),
            other => {
                return Err(candle_core::Error::wrap(PoissonError::UnsupportedDtype {
                    what: self.what(),
                    dtype: format!("{:?}", candle_core::backend::BackendStorage::dtype(other)),
                }));
            }
        };
        Ok((out, self.out_shape(batch)))
    }

    fn bwd(
        &self,
        _arg: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        Ok(Some(self.transposed().apply(grad_res)?))
    }
}

impl PoissonSolver {
    /// The solve as a differentiable tensor operation.
    ///
    /// `jacobians  #B by #F by 3 by 3` (or `#F by 3 by 3`), f32 or f64, on any device →
    /// `V  #B by #V by 3` (or `#V by 3`), same dtype and device, centred on the vertex mean. Works
    /// with `Var` and `backward()`; the backward pass reuses this solver's factorization.
    pub fn solve_tensor(&self, jacobians: &Tensor) -> Result<Tensor> {
        apply_checked(&PoissonSolveOp::solve(self.clone()), jacobians, 3)
    }

    /// The adjoint (backward map) as a differentiable tensor operation:
    /// `∂loss/∂V  #B by #V by 3` (or `#V by 3`) → `∂loss/∂J  #B by #F by 3 by 3` (or `#F by 3 by 3`).
    pub fn adjoint_tensor(&self, vertex_grads: &Tensor) -> Result<Tensor> {
        apply_checked(&PoissonSolveOp::adjoint(self.clone()), vertex_grads, 2)
    }
}

/// Checks dtype and shape (accepting an unbatched input of rank `unbatched_rank`), then applies.
fn apply_checked(op: &PoissonSolveOp, input: &Tensor, unbatched_rank: usize) -> Result<Tensor> {
    if !matches!(input.dtype(), DType::F32 | DType::F64) {
        return Err(PoissonError::UnsupportedDtype {
            what: op.what(),
            dtype: format!("{:?}", input.dtype()),
        });
    }
    let dims = input.dims();
    if dims.len() == unbatched_rank {
        let batched = input.unsqueeze(0)?;
        if op.batch_of(batched.dims()).is_err() {
            return Err(PoissonError::ShapeMismatch {
                what: op.what(),
                expected: format!("{} or {}", op.expected(true), op.expected(false)),
                actual: format!("{dims:?}"),
            });
        }
        return Ok(op.apply(&batched)?.squeeze(0)?);
    }
    if op.batch_of(dims).is_err() {
        return Err(PoissonError::ShapeMismatch {
            what: op.what(),
            expected: format!("{} or {}", op.expected(true), op.expected(false)),
            actual: format!("{dims:?}"),
        });
    }
    Ok(op.apply(input)?)
}
