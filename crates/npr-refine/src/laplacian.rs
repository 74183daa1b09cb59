//! The cotangent Laplacian of a template as a differentiable candle operation.
//!
//! Forward:
//! - `X  #V by C` (C = 3 for displacements), f32 or f64, contiguous, any device
//! - `L X  #V by C`, same dtype and device, with `L  #V by #V` npr-geom's
//!   [`cotmatrix`](npr_geom::ops::cotmatrix) of the template (libigl's sign: negative
//!   semidefinite, rows sum to zero)
//!
//! Backward: `Lᵀ G = L G` (`L` is symmetric), the same operation on the gradient.
//!
//! The operator is assembled in f64 and stored twice, in f64 and rounded to f32, so an f32
//! network output is multiplied by f32 entries (no per-call conversion). It is applied as a
//! sparse CSR product on the host, in the manner of npr-poisson's solve operation: a tensor on
//! another device is moved to the CPU with the differentiable `Tensor::to_device` and back.
//! No dense `#V by #V` matrix is formed.

use std::sync::Arc;

use candle_core::{CpuStorage, CustomOp1, DType, Device, Layout, Shape, Tensor};
use npr_geom::TriMesh;
use npr_geom::ops::cotmatrix;

use crate::{RefineError, Result};

/// CSR rows of one symmetric sparse matrix in both precisions.
#[derive(Debug)]
struct Csr {
    n: usize,
    indptr: Vec<usize>,
    indices: Vec<usize>,
    values64: Vec<f64>,
    values32: Vec<f32>,
}

/// `L  #V by #V`, the cotangent Laplacian of a template, applied to tensors `#V by C` with a
/// backward pass. Cheap to clone (the matrix is shared).
#[derive(Clone, Debug)]
pub struct LaplacianOp {
    csr: Arc<Csr>,
}

impl LaplacianOp {
    /// Assembles `L` of `mesh` (no degenerate faces: see [`cotmatrix`]).
    pub fn new(mesh: &TriMesh) -> Result<Self> {
        let l = cotmatrix(mesh)?;
        let (indptr, indices, values64) = l.into_raw_storage();
        let values32 = values64.iter().map(|&v| v as f32).collect();
        Ok(Self {
            csr: Arc::new(Csr {
                n: mesh.vertex_count(),
                indptr,
                indices,
                values64,
                values32,
            }),
        })
    }

    /// Vertex count `#V`.
    pub fn vertex_count(&self) -> usize {
        self.csr.n
    }

    /// `X  #V by C` → `L X  #V by C` (f32 or f64, any device), differentiable.
    pub fn apply(&self, x: &Tensor) -> Result<Tensor> {
        let ok = matches!(x.dims(), [n, c] if *n == self.csr.n && *c > 0);
        if !ok {
            return Err(RefineError::Target {
                target: "Laplacian".into(),
                message: format!(
                    "the operator has {} vertices but was applied to a tensor of shape {:?}; \
                     pass #V by C values of the same template",
                    self.csr.n,
                    x.dims()
                ),
            });
        }
        if !matches!(x.dtype(), DType::F32 | DType::F64) {
            return Err(RefineError::option(
                "dtype",
                format!(
                    "the Laplacian takes f32 or f64 tensors, got {:?}",
                    x.dtype()
                ),
            ));
        }
        Ok(self.on_cpu(x)?)
    }

    fn on_cpu(&self, x: &Tensor) -> candle_core::Result<Tensor> {
        let device = x.device().clone();
        x.to_device(&Device::Cpu)?
            .contiguous()?
            .apply_op1(self.clone())?
            .to_device(&device)
    }
}

/// `y = A x` for CSR `A` and row-major `x  n by c`.
fn csr_product<T>(csr: &Csr, values: &[T], x: &[T], c: usize) -> Vec<T>
where
    T: Copy + Default + std::ops::Mul<Output = T> + std::ops::AddAssign,
{
    let mut y = vec![T::default(); csr.n * c];
    for (i, out) in y.chunks_exact_mut(c).enumerate() {
        for k in csr.indptr[i]..csr.indptr[i + 1] {
            let (a, row) = (values[k], &x[csr.indices[k] * c..(csr.indices[k] + 1) * c]);
            for (o, &v) in out.iter_mut().zip(row) {
                *o += a * v;
            }
        }
    }
    y
}

impl CustomOp1 for LaplacianOp {
    fn name(&self) -> &'static str {
        "npr-refine-laplacian"
    }

    fn cpu_fwd(
        &self,
        storage: &CpuStorage,
        layout: &Layout,
    ) -> candle_core::Result<(CpuStorage, Shape)> {
        let c = layout.dims()[1];
        let Some((start, end)) = layout.contiguous_offsets() else {
            candle_core::bail!("the Laplacian takes a contiguous tensor (call `.contiguous()`)");
        };
        let out = match storage {
            CpuStorage::F32(x) => CpuStorage::F32(csr_product(
                &self.csr,
                &self.csr.values32,
                &x[start..end],
                c,
            )),
            CpuStorage::F64(x) => CpuStorage::F64(csr_product(
                &self.csr,
                &self.csr.values64,
                &x[start..end],
                c,
            )),
            _ => candle_core::bail!("the Laplacian takes f32 or f64 tensors"),
        };
        Ok((out, layout.shape().clone()))
    }

    fn bwd(
        &self,
        _arg: &Tensor,
        _res: &Tensor,
        grad_res: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        Ok(Some(self.on_cpu(grad_res)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use npr_geom::DVec3;

    fn tetrahedron() -> TriMesh {
        let v = vec![
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(1.0, 0.0, 0.1),
            DVec3::new(0.2, 1.0, 0.0),
            DVec3::new(0.3, 0.2, 1.0),
        ];
        TriMesh::new("tet", v, vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]]).unwrap()
    }

    /// The operation equals the sparse matrix product in f64, its f32 form agrees to f32
    /// round-off, and its gradient is `Lᵀ G = L G`.
    #[test]
    fn matches_the_sparse_matrix_and_its_gradient() {
        let mesh = tetrahedron();
        let op = LaplacianOp::new(&mesh).unwrap();
        let l = cotmatrix(&mesh).unwrap();
        let x: Vec<f64> = (0..12).map(|i| (i as f64 * 0.37).sin()).collect();
        let dense = |i: usize, j: usize| *l.get(i, j).unwrap_or(&0.0);
        let expected: Vec<f64> = (0..4)
            .flat_map(|i| {
                let x = &x;
                (0..3).map(move |c| (0..4).map(|j| dense(i, j) * x[j * 3 + c]).sum::<f64>())
            })
            .collect();
        let t = Tensor::from_vec(x.clone(), (4, 3), &Device::Cpu).unwrap();
        let y: Vec<f64> = op
            .apply(&t)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        for (a, b) in y.iter().zip(&expected) {
            assert!((a - b).abs() < 1e-14, "{a} vs {b}");
        }
        let t32 = t.to_dtype(DType::F32).unwrap();
        let y32: Vec<f32> = op
            .apply(&t32)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        for (a, b) in y32.iter().zip(&expected) {
            assert!((*a as f64 - b).abs() < 1e-5, "{a} vs {b}");
        }
        // d/dX Σ W ⊙ (L X) = Lᵀ W = L W.
        let var = candle_core::Var::from_tensor(&t).unwrap();
        let w = Tensor::from_vec(
            (0..12).map(|i| (i as f64 * 0.11).cos()).collect::<Vec<_>>(),
            (4, 3),
            &Device::Cpu,
        )
        .unwrap();
        let loss = op
            .apply(var.as_tensor())
            .unwrap()
            .mul(&w)
            .unwrap()
            .sum_all()
            .unwrap();
        let grad = loss.backward().unwrap();
        let g: Vec<f64> = grad
            .get(var.as_tensor())
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        let lw: Vec<f64> = op
            .apply(&w)
            .unwrap()
            .flatten_all()
            .unwrap()
            .to_vec1()
            .unwrap();
        assert_eq!(g, lw);
    }

    #[test]
    fn rejects_a_tensor_of_another_template() {
        let op = LaplacianOp::new(&tetrahedron()).unwrap();
        let t = Tensor::zeros((5, 3), DType::F32, &Device::Cpu).unwrap();
        let err = op.apply(&t).unwrap_err().to_string();
        assert!(
            err.contains("4 vertices") && err.contains("[5, 3]"),
            "{err}"
        );
    }
}
