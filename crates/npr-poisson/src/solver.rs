//! The Poisson solver of one template mesh: per-face Jacobians to vertex positions.
//!
//! Inputs (once, in [`PoissonSolver::new`]):
//! - the template `V  #V by 3`, `F  #F by 3` (one connected component, no unreferenced vertex,
//!   no zero-area face)
//! - a [`NullSpace`] treatment
//!
//! Operators (f64, from npr-geom):
//! - `G  3#F by #V` per-face hat-function gradients ([`FaceGradients`]), used in its compact form
//! - `M  3#F by 3#F` diagonal, each face's double area repeated three times
//! - `L = Gᵀ M G  #V by #V`, symmetric positive semidefinite with the constants as null space
//!   (`−2 ×` npr-geom's [`cotmatrix`], which is how it is assembled)
//!
//! Per pose (in [`PoissonSolver::solve`] and the flat-slice API):
//! - `J  #F by 3 by 3` face Jacobians in npr-geom's layout ([`npr_geom::ops::Jacobian`],
//!   row-major, `J[f][r][c] = ∂x_r/∂c`)
//! - `rhs = Gᵀ M J  #V by 3`, that is `rhs[v] += dblA_f · J_f · ∇φ_{f,i}` over the corners `(f, i)`
//!   of vertex `v`
//! - `V  #V by 3` the least-squares solution of `G V ≈ J` (in the `M` norm), centred on the vertex
//!   mean
//!
//! The adjoint ([`PoissonSolver::adjoint_flat`]) maps a gradient with respect to `V` back to one
//! with respect to `J` with the same factorization. With `C = I − 11ᵀ/#V` the centring, `R` the
//! restriction to vertices 1.. and `K = L[1.., 1..]`, the pinned solve is `V = C Rᵀ K⁻¹ R Gᵀ M J`,
//! so `∂loss/∂J = M G Rᵀ K⁻¹ R C ∂loss/∂V` (K and C are symmetric); the soft pin's
//! `V = C A⁻¹ L Gᵀ M J` with `A = LᵀL + λ e₀ e₀ᵀ` gives `∂loss/∂J = M G L A⁻¹ C ∂loss/∂V`.

use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltError;
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::linalg::cholesky::{
    CholeskySymbolicParams, LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering,
    factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMat, SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par};
use npr_geom::ops::{FaceGradients, FaceJacobians, cotmatrix, is_degenerate_triangle};
use npr_geom::{DVec3, FaceList, TriMesh};
use rayon::prelude::*;

use crate::triangular::{KernelIndex, SimplicialFactor};
use crate::{PoissonError, Result};

/// The soft-pin weight λ of the authors' formulation.
pub const DEFAULT_SOFT_PIN_WEIGHT: f64 = 1e5;

/// How the constant null space of `L` is removed.
///
/// Both treatments return vertices centred on their mean, so they agree up to round-off and can
/// be swapped without changing anything downstream.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum NullSpace {
    /// Remove vertex 0 from the system (pin it to the origin), solve the reduced system
    /// `L[1.., 1..]` (symmetric positive definite for a connected mesh), then subtract the mean.
    ///
    /// The default: the factor has the sparsity of `L`, the condition number is that of `L`, and
    /// the answer is the exact minimizer of `‖G V − J‖²_M` up to translation (relative errors
    /// near 1e-13 on the Sumner cat).
    #[default]
    PinVertexZero,
    /// The authors' soft pin: `(LᵀL + λ e₀ e₀ᵀ) V = Lᵀ rhs + λ e₀ c` with `c = 0`, then subtract the
    /// mean.
    ///
    /// Offered to reproduce the reference numerics: `LᵀL` squares the condition number and has
    /// the two-ring sparsity of the mesh, so the factor is larger, slower and less accurate.
    SoftPin {
        /// λ, positive and finite ([`DEFAULT_SOFT_PIN_WEIGHT`] in the reference code).
        weight: f64,
    },
}

impl NullSpace {
    /// The authors' soft pin with λ = [`DEFAULT_SOFT_PIN_WEIGHT`].
    pub fn soft_pin() -> Self {
        Self::SoftPin {
            weight: DEFAULT_SOFT_PIN_WEIGHT,
        }
    }
}

/// A floating-point type the flat-slice API reads and writes (`f32` or `f64`); all arithmetic is
/// in f64.
pub trait Element: Copy + Send + Sync + sealed::Sealed + 'static {
    /// Widens to f64.
    fn to_f64(self) -> f64;
    /// Narrows from f64 (rounding to nearest for f32).
    fn from_f64(x: f64) -> Self;
}

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

impl Element for f32 {
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn from_f64(x: f64) -> Self {
        x as f32
    }
}

impl Element for f64 {
    fn to_f64(self) -> f64 {
        self
    }
    fn from_f64(x: f64) -> Self {
        x
    }
}

/// A Poisson solver factorized once for a template mesh; cheap to clone (shared state).
///
/// See the module documentation for the operators and layouts.
#[derive(Clone)]
pub struct PoissonSolver {
    inner: Arc<Inner>,
}

struct Inner {
    mesh: String,
    null_space: NullSpace,
    vertex_count: usize,
    faces: FaceList,
    /// `#F by 3`: `dblA_f · ∇φ_{f,i}`, the rows of `M G` for face `f`, one 3-vector per corner.
    weighted_grads: Vec<[[f64; 3]; 3]>,
    /// `L  #V by #V`, full symmetric storage.
    laplacian: SparseColMat<usize, f64>,
    /// The factorized matrix: `L[1.., 1..]` (pin) or `LᵀL + λ e₀ e₀ᵀ` (soft pin), full storage.
    system: SparseColMat<usize, f64>,
    symbolic: SymbolicCholesky<usize>,
    factor: Vec<f64>,
    /// The row-major kernel's index of a simplicial factor (empty for a supernodal one).
    kernel: KernelIndex,
}

impl std::fmt::Debug for PoissonSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PoissonSolver")
            .field("mesh", &self.inner.mesh)
            .field("null_space", &self.inner.null_space)
            .field("vertex_count", &self.vertex_count())
            .field("face_count", &self.face_count())
            .field("factor_nnz", &self.factor_nnz())
            .field("supernodal", &self.is_supernodal())
            .finish()
    }
}

impl PoissonSolver {
    /// Builds `G`, `M`, `L` for `mesh` and factorizes the system once.
    ///
    /// Fails with [`PoissonError::SingularSystem`] when the mesh has several connected components,
    /// an unreferenced vertex or a zero-area face (each makes the system singular), and with
    /// [`PoissonError::InvalidOption`] for a soft-pin weight that is not positive and finite.
    pub fn new(mesh: &TriMesh, null_space: NullSpace) -> Result<Self> {
        if let NullSpace::SoftPin { weight } = null_space
            && !(weight.is_finite() && weight > 0.0)
        {
            return Err(PoissonError::InvalidOption {
                name: "NullSpace::SoftPin::weight",
                message: format!(
                    "λ = {weight}; it must be positive and finite (the reference uses 1e5)"
                ),
            });
        }
        check_nonsingular(mesh)?;
        let grads = FaceGradients::new(mesh)?;
        let n = mesh.vertex_count();
        let weighted_grads = mesh
            .faces()
            .par_iter()
            .zip(grads.per_face().par_iter())
            .enumerate()
            .map(|(f, (_, g))| {
                let [a, b, c] = mesh.triangle(f);
                let dbl_area = (b - a).cross(c - a).length();
                g.map(|gi| (gi * dbl_area).to_array())
            })
            .collect();

        // L = Gᵀ M G = −2 · cotmatrix; the CSR arrays of a symmetric matrix are its CSC arrays.
        let cot = cotmatrix(mesh)?;
        let laplacian = SparseColMat::new(
            SymbolicSparseColMat::new_checked(
                n,
                n,
                cot.indptr().raw_storage().to_vec(),
                None,
                cot.indices().to_vec(),
            ),
            cot.data().iter().map(|&x| -2.0 * x).collect(),
        );
        let system = match null_space {
            NullSpace::PinVertexZero => drop_first_row_and_column(laplacian.as_ref()),
            NullSpace::SoftPin { weight } => {
                let mut a = faer::sparse::linalg::matmul::sparse_sparse_matmul(
                    laplacian.as_ref(),
                    laplacian.as_ref(),
                    1.0,
                    Par::Seq,
                )
                .map_err(|e| factorization_error(mesh, format!("{e:?}")))?;
                add_to_diagonal(&mut a, 0, weight);
                a
            }
        };
        let symbolic = factorize_symbolic_cholesky(
            system.symbolic(),
            faer::Side::Lower,
            SymmetricOrdering::Amd,
            symbolic_params(system.nrows()),
        )
        .map_err(|e| factorization_error(mesh, format!("symbolic analysis: {e:?}")))?;
        let factor = factorize_numeric(mesh, &symbolic, system.as_ref())?;
        let kernel = match symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                KernelIndex::new(s.col_ptr(), s.row_idx(), &factor)
            }
            SymbolicCholeskyRaw::Supernodal(_) => KernelIndex::default(),
        };
        Ok(Self {
            inner: Arc::new(Inner {
                mesh: mesh.name().to_string(),
                null_space,
                vertex_count: n,
                faces: mesh.face_list().clone(),
                weighted_grads,
                laplacian,
                system,
                symbolic,
                factor,
                kernel,
            }),
        })
    }

    /// Label of the template mesh.
    pub fn mesh_name(&self) -> &str {
        &self.inner.mesh
    }

    /// The null-space treatment this solver was built with.
    pub fn null_space(&self) -> NullSpace {
        self.inner.null_space
    }

    /// Number of template vertices `#V`.
    pub fn vertex_count(&self) -> usize {
        self.inner.vertex_count
    }

    /// Number of template faces `#F`.
    pub fn face_count(&self) -> usize {
        self.inner.faces.len()
    }

    /// The template's face list.
    pub fn faces(&self) -> &FaceList {
        &self.inner.faces
    }

    /// `L = Gᵀ M G  #V by #V` (CSC, full symmetric storage).
    pub fn laplacian(&self) -> SparseColMatRef<'_, usize, f64> {
        self.inner.laplacian.as_ref()
    }

    /// The matrix that was factorized (CSC, full symmetric storage): `L[1.., 1..]`
    /// (`#V − 1` square) for [`NullSpace::PinVertexZero`], `LᵀL + λ e₀ e₀ᵀ` (`#V` square) for
    /// [`NullSpace::SoftPin`].
    pub fn system_matrix(&self) -> SparseColMatRef<'_, usize, f64> {
        self.inner.system.as_ref()
    }

    /// Number of stored values of the Cholesky factor (a measure of fill).
    pub fn factor_nnz(&self) -> usize {
        self.inner.factor.len()
    }

    /// Whether faer chose its supernodal (rather than simplicial) factorization.
    pub fn is_supernodal(&self) -> bool {
        matches!(
            self.inner.symbolic.raw(),
            SymbolicCholeskyRaw::Supernodal(_)
        )
    }

    /// Rows of the system: the vertices that are unknowns start at this index.
    fn first_unknown(&self) -> usize {
        match self.inner.null_space {
            NullSpace::PinVertexZero => 1,
            NullSpace::SoftPin { .. } => 0,
        }
    }

    /// Solves for the vertices of each pose: `J  #B by #F by 3 by 3` → `V  #B by #V by 3`.
    pub fn solve(&self, jacobians: &[FaceJacobians]) -> Result<Vec<Vec<DVec3>>> {
        let nf = self.face_count();
        if let Some((b, j)) = jacobians
            .iter()
            .enumerate()
            .find(|(_, j)| j.face_count() != nf)
        {
            return Err(PoissonError::ShapeMismatch {
                what: "jacobians",
                expected: format!("{nf} faces per pose (the template's)"),
                actual: format!("{} faces in pose {b}", j.face_count()),
            });
        }
        let flat: Vec<f64> = jacobians
            .iter()
            .flat_map(|j| j.as_flat().iter().copied())
            .collect();
        let mut out = vec![0.0; jacobians.len() * self.vertex_count() * 3];
        self.solve_flat(&flat, &mut out)?;
        Ok(out
            .chunks_exact(3 * self.vertex_count().max(1))
            .map(|pose| {
                pose.chunks_exact(3)
                    .map(|p| DVec3::new(p[0], p[1], p[2]))
                    .collect()
            })
            .collect())
    }

    /// Flat-slice solve of a batch.
    ///
    /// - `jacobians  #B by #F by 3 by 3` (pose-major, then face, then row-major 3×3), so its length
    ///   is `B · #F · 9`; B is inferred and may be 0
    /// - `vertices  #B by #V by 3`, overwritten with the solutions centred on their mean
    ///
    /// Poses are split over the rayon threads in contiguous groups; each group is assembled,
    /// solved (sequentially, all its right-hand sides at once) and written independently.
    pub fn solve_flat<T: Element>(&self, jacobians: &[T], vertices: &mut [T]) -> Result<()> {
        let (nv, nf) = (self.vertex_count(), self.face_count());
        let batch = self.batch_of(jacobians.len(), 9 * nf, "jacobians")?;
        check_len(vertices.len(), batch, nv, "vertices")?;
        if batch == 0 {
            return Ok(());
        }
        let (per_task, parts) = self.split(batch);
        vertices
            .par_chunks_mut(per_task * 3 * nv)
            .zip(jacobians.par_chunks(per_task * 9 * nf))
            .enumerate()
            .try_for_each(|(task, (out, jac))| self.solve_task(jac, out, task * per_task, parts))
    }

    /// Like [`Self::solve_flat`], returning a new `#B by #V by 3` buffer.
    pub fn solve_flat_to_vec<T: Element>(&self, jacobians: &[T]) -> Result<Vec<T>> {
        let batch = self.batch_of(jacobians.len(), 9 * self.face_count(), "jacobians")?;
        let mut out = vec![T::from_f64(0.0); batch * 3 * self.vertex_count()];
        self.solve_flat(jacobians, &mut out)?;
        Ok(out)
    }

    /// The adjoint (transpose) of [`Self::solve_flat`]: the backward pass.
    ///
    /// - `vertex_grads  #B by #V by 3`: ∂loss/∂V
    /// - `jacobian_grads  #B by #F by 3 by 3`, overwritten with ∂loss/∂J (same layout as the
    ///   Jacobians; each row lies in its face's tangent plane, as `G` only sees tangent directions)
    pub fn adjoint_flat<T: Element>(
        &self,
        vertex_grads: &[T],
        jacobian_grads: &mut [T],
    ) -> Result<()> {
        let (nv, nf) = (self.vertex_count(), self.face_count());
        let batch = self.batch_of(vertex_grads.len(), 3 * nv, "vertex gradients")?;
        if jacobian_grads.len() != batch * 9 * nf {
            return Err(PoissonError::ShapeMismatch {
                what: "jacobian gradients",
                expected: format!("[{batch}, {nf}, 3, 3] ({} values)", batch * 9 * nf),
                actual: format!("{} values", jacobian_grads.len()),
            });
        }
        check_finite(vertex_grads, nv, &[3], "vertex gradients", 0)?;
        if batch == 0 {
            return Ok(());
        }
        let (per_task, _) = self.split(batch);
        jacobian_grads
            .par_chunks_mut(per_task * 9 * nf)
            .zip(vertex_grads.par_chunks(per_task * 3 * nv))
            .for_each(|(out, grads)| self.adjoint_task(grads, out));
        Ok(())
    }

    /// Like [`Self::adjoint_flat`], returning a new `#B by #F by 3 by 3` buffer.
    pub fn adjoint_flat_to_vec<T: Element>(&self, vertex_grads: &[T]) -> Result<Vec<T>> {
        let batch = self.batch_of(
            vertex_grads.len(),
            3 * self.vertex_count(),
            "vertex gradients",
        )?;
        let mut out = vec![T::from_f64(0.0); batch * 9 * self.face_count()];
        self.adjoint_flat(vertex_grads, &mut out)?;
        Ok(out)
    }

    /// Solves `S · X = B` in place with the factorized system matrix `S`
    /// ([`Self::system_matrix`]), for `B  rows by k` stored row-major (the `k` values of a row
    /// adjacent, as vertex coordinates are; `rows = system_matrix().nrows()`, `k` inferred), on
    /// the calling thread.
    ///
    /// The low-level step of every solve, exposed for benchmarks and custom right-hand sides.
    pub fn solve_system_in_place(&self, b: &mut [f64]) -> Result<()> {
        let rows = self.inner.system.nrows();
        if !b.len().is_multiple_of(rows) {
            return Err(PoissonError::ShapeMismatch {
                what: "system right-hand side",
                expected: format!("[{rows}, k] row-major (a multiple of {rows} values)"),
                actual: format!("{} values", b.len()),
            });
        }
        self.solve_rows(b, b.len() / rows);
        Ok(())
    }

    /// `(poses per task, face chunks per pose)` for a batch: contiguous groups of poses, one per
    /// thread; with fewer poses than threads, each pose's right-hand side is assembled by several
    /// face chunks in parallel.
    fn split(&self, batch: usize) -> (usize, usize) {
        let threads = rayon::current_num_threads().max(1);
        let per_task = batch.div_ceil(threads.min(batch));
        let parts = if batch < threads {
            threads.div_ceil(batch)
        } else {
            1
        };
        (per_task, parts.min(self.face_count()))
    }

    /// One group of poses: right-hand sides, solve, centred vertices.
    fn solve_task<T: Element>(
        &self,
        jac: &[T],
        out: &mut [T],
        first_pose: usize,
        parts: usize,
    ) -> Result<()> {
        let nf = self.face_count();
        let poses = jac.len() / (9 * nf);
        let w = 3 * poses;
        let mut x = self.assemble_rows(jac, poses, parts);
        // A non-finite Jacobian entry always reaches the right-hand side (NaN propagates, ∞ meets
        // a non-zero gradient or turns into NaN, and each face has two unpinned corners), so
        // the short right-hand side is scanned instead of the Jacobians, which are then scanned
        // only to name the offending entry.
        if !all_finite(&x) {
            check_finite(jac, nf, &[3, 3], "jacobians", first_pose)?;
        }
        if let NullSpace::SoftPin { .. } = self.inner.null_space {
            // Lᵀ rhs (+ λ e₀ c with c = 0); L is symmetric.
            x = self.laplacian_rows(&x, w);
        }
        self.solve_rows(&mut x, w);
        self.write_rows(&x, w, out, first_pose)
    }

    /// One group of poses of the adjoint: centre, solve, map through `M G`.
    fn adjoint_task<T: Element>(&self, grads: &[T], out: &mut [T]) {
        let nv = self.vertex_count();
        let first = self.first_unknown();
        let rows = nv - first;
        let poses = grads.len() / (3 * nv);
        let w = 3 * poses;
        // C dV: centre each coordinate (the centring is symmetric), then drop the pinned row.
        let mut x = vec![0.0; rows * w];
        for b in 0..poses {
            let src = &grads[b * 3 * nv..(b + 1) * 3 * nv];
            let mut mean = [0.0f64; 3];
            for p in src.chunks_exact(3) {
                for r in 0..3 {
                    mean[r] += p[r].to_f64();
                }
            }
            let mean = mean.map(|m| m / nv as f64);
            for (row, p) in x.chunks_exact_mut(w).zip(src.chunks_exact(3).skip(first)) {
                for r in 0..3 {
                    row[3 * b + r] = p[r].to_f64() - mean[r];
                }
            }
        }
        self.solve_rows(&mut x, w);
        if let NullSpace::SoftPin { .. } = self.inner.null_space {
            x = self.laplacian_rows(&x, w);
        }
        // ∂loss/∂J = M G x: dJ[f][r][c] = Σ_i dblA_f ∇φ_{f,i}[c] · x[v_i][r].
        let nf = self.face_count();
        let faces = &self.inner.faces;
        let wg = &self.inner.weighted_grads;
        out.par_chunks_mut(9 * nf).enumerate().for_each(|(b, dst)| {
            dst.par_chunks_mut(9)
                .with_min_len(2048)
                .enumerate()
                .for_each(|(f, o)| {
                    let mut j = [[0.0f64; 3]; 3];
                    for (i, &v) in faces[f].iter().enumerate() {
                        let Some(row) = (v as usize).checked_sub(first) else {
                            continue; // the pinned vertex has x = 0
                        };
                        let xv = &x[row * w + 3 * b..row * w + 3 * b + 3];
                        for (jr, &xr) in j.iter_mut().zip(xv) {
                            for (e, &g) in jr.iter_mut().zip(&wg[f][i]) {
                                *e += g * xr;
                            }
                        }
                    }
                    for (o, &v) in o.iter_mut().zip(j.iter().flatten()) {
                        *o = T::from_f64(v);
                    }
                });
        });
    }

    /// Solves `system · X = B` in place for `X  rows by w` row-major, on the calling thread.
    ///
    /// Simplicial factors use the row-major kernel of [`crate::triangular`] in blocks of at most
    /// 12 columns (4 poses); supernodal factors use faer's solve (its parallel mode is slower at
    /// these sizes, so parallelism comes from splitting poses instead).
    fn solve_rows(&self, x: &mut [f64], w: usize) {
        if x.is_empty() || w == 0 {
            return;
        }
        let inner = &*self.inner;
        let rows = x.len() / w;
        match inner.symbolic.raw() {
            SymbolicCholeskyRaw::Simplicial(s) => {
                let factor = SimplicialFactor {
                    col_ptr: s.col_ptr(),
                    values: &inner.factor,
                    index: &inner.kernel,
                };
                let perm = inner.symbolic.perm().map(|p| p.arrays());
                let mut c0 = 0;
                while c0 < w {
                    let wb = (w - c0).min(12);
                    let block = Block { x, w, c0, wb, perm };
                    // Padded to a multiple of 4 columns: whole 256-bit vectors per factor entry.
                    match wb {
                        1..=4 => block.solve::<4>(&factor),
                        5..=8 => block.solve::<8>(&factor),
                        _ => block.solve::<12>(&factor),
                    }
                    c0 += wb;
                }
            }
            SymbolicCholeskyRaw::Supernodal(_) => {
                let llt = LltRef::new(&inner.symbolic, &inner.factor);
                let mut buf =
                    MemBuffer::new(inner.symbolic.solve_in_place_scratch::<f64>(w, Par::Seq));
                let mat = MatMut::from_row_major_slice_mut(x, rows, w);
                llt.solve_in_place_with_conj(Conj::No, mat, Par::Seq, MemStack::new(&mut buf));
            }
        }
    }

    /// `rhs = Gᵀ M J` of `poses` poses as `rows by 3·poses` row-major (column `3b + r` is
    /// coordinate `r` of pose `b`), at the system's rows (vertices from
    /// [`Self::first_unknown`] on).
    ///
    /// A scatter over the faces: the Jacobians and weighted gradients are read once, in order,
    /// and each face adds `dblA_f · J_f · ∇φ_{f,i}` to its three corners in a vertex-major
    /// accumulator (small enough to stay in cache). With `parts > 1` each pose's faces are split
    /// into chunks with their own accumulators, summed afterwards.
    fn assemble_rows<T: Element>(&self, jacobians: &[T], poses: usize, parts: usize) -> Vec<f64> {
        let nv = self.vertex_count();
        let first = self.first_unknown();
        let nf = self.face_count();
        let inner = &*self.inner;
        let mut partials: Vec<Vec<f64>> = (0..poses * parts)
            .into_par_iter()
            .map(|task| {
                let (b, part) = (task / parts, task % parts);
                let faces = part * nf / parts..(part + 1) * nf / parts;
                let jac = &jacobians[9 * nf * b..9 * nf * (b + 1)];
                let mut acc = vec![0.0f64; 3 * nv];
                for f in faces {
                    let jf: [f64; 9] = std::array::from_fn(|k| jac[9 * f + k].to_f64());
                    for (&v, g) in inner.faces[f].iter().zip(&inner.weighted_grads[f]) {
                        let a = &mut acc[3 * v as usize..3 * v as usize + 3];
                        for (r, ar) in a.iter_mut().enumerate() {
                            *ar += jf[3 * r] * g[0] + jf[3 * r + 1] * g[1] + jf[3 * r + 2] * g[2];
                        }
                    }
                }
                acc
            })
            .collect();
        if poses == 1 && parts == 1 {
            let mut acc = partials.pop().expect("one accumulator");
            acc.drain(..3 * first);
            return acc;
        }
        let w = 3 * poses;
        let mut x = vec![0.0; (nv - first) * w];
        x.par_chunks_mut(w * 1024)
            .enumerate()
            .for_each(|(chunk, xs)| {
                for (k, row) in xs.chunks_exact_mut(w).enumerate() {
                    let v = first + chunk * 1024 + k;
                    for b in 0..poses {
                        for r in 0..3 {
                            row[3 * b + r] = partials[b * parts..(b + 1) * parts]
                                .iter()
                                .map(|p| p[3 * v + r])
                                .sum();
                        }
                    }
                }
            });
        x
    }

    /// `L · X` for `X  #V by w` row-major (soft pin only, where the system rows are all vertices).
    fn laplacian_rows(&self, x: &[f64], w: usize) -> Vec<f64> {
        let l = self.inner.laplacian.as_ref();
        let mut out = vec![0.0; x.len()];
        out.par_chunks_mut(w * 1024)
            .enumerate()
            .for_each(|(chunk, os)| {
                for (k, row) in os.chunks_exact_mut(w).enumerate() {
                    // L is symmetric: row i equals column i.
                    let i = chunk * 1024 + k;
                    for (j, &lij) in l.row_idx_of_col(i).zip(l.val_of_col(i)) {
                        for (o, &xj) in row.iter_mut().zip(&x[j * w..(j + 1) * w]) {
                            *o += lij * xj;
                        }
                    }
                }
            });
        out
    }

    /// Writes `X  rows by 3·poses` as `#poses by #V by 3`, re-inserting the pinned vertex and
    /// subtracting each pose's mean.
    fn write_rows<T: Element>(
        &self,
        x: &[f64],
        w: usize,
        out: &mut [T],
        first_pose: usize,
    ) -> Result<()> {
        let nv = self.vertex_count();
        let first = self.first_unknown();
        let mut mean = vec![0.0f64; w];
        for row in x.chunks_exact(w) {
            for (m, &v) in mean.iter_mut().zip(row) {
                *m += v;
            }
        }
        mean.iter_mut().for_each(|m| *m /= nv as f64);
        out.par_chunks_mut(3 * nv)
            .enumerate()
            .try_for_each(|(b, dst)| {
                for (v, p) in dst.chunks_exact_mut(3).enumerate() {
                    for r in 0..3 {
                        let value = match v.checked_sub(first) {
                            Some(row) => x[row * w + 3 * b + r],
                            None => 0.0,
                        };
                        p[r] = T::from_f64(value - mean[3 * b + r]);
                    }
                }
                match dst.iter().position(|x| !x.to_f64().is_finite()) {
                    Some(i) => Err(PoissonError::NonFiniteSolution {
                        mesh: self.inner.mesh.clone(),
                        pose: first_pose + b,
                        vertex: i / 3,
                    }),
                    None => Ok(()),
                }
            })
    }

    /// Number of poses in a buffer of `len` values with `per_pose` values each.
    fn batch_of(&self, len: usize, per_pose: usize, what: &'static str) -> Result<usize> {
        if !len.is_multiple_of(per_pose) {
            let dims = if per_pose == 9 * self.face_count() {
                format!("{}, 3, 3", self.face_count())
            } else {
                format!("{}, 3", self.vertex_count())
            };
            return Err(PoissonError::ShapeMismatch {
                what,
                expected: format!("[B, {dims}] (a multiple of {per_pose} values)"),
                actual: format!("{len} values"),
            });
        }
        Ok(len / per_pose)
    }
}

fn check_len(len: usize, batch: usize, nv: usize, what: &'static str) -> Result<()> {
    if len != batch * 3 * nv {
        return Err(PoissonError::ShapeMismatch {
            what,
            expected: format!("[{batch}, {nv}, 3] ({} values)", batch * 3 * nv),
            actual: format!("{len} values"),
        });
    }
    Ok(())
}

/// Whether every value is finite, as one vectorizable pass.
fn all_finite(data: &[f64]) -> bool {
    data.par_chunks(1 << 14)
        .all(|c| c.iter().fold(true, |ok, x| ok & x.is_finite()))
}

/// The first non-finite entry of a `#B by #E by dims…` buffer (`dims` the shape of one element:
/// `[3, 3]` for a Jacobian, `[3]` for a vertex), as an error with its full index.
fn check_finite<T: Element>(
    data: &[T],
    elements: usize,
    dims: &[usize],
    what: &'static str,
    first_pose: usize,
) -> Result<()> {
    // Chunks keep the common (all finite) case a vectorized scan.
    const CHUNK: usize = 1 << 14;
    let Some(chunk) = data
        .par_chunks(CHUNK)
        .position_first(|c| !c.iter().fold(true, |ok, x| ok & x.to_f64().is_finite()))
    else {
        return Ok(());
    };
    let i = chunk * CHUNK
        + data[chunk * CHUNK..]
            .iter()
            .position(|x| !x.to_f64().is_finite())
            .expect("the chunk holds a non-finite entry");
    let per_element: usize = dims.iter().product();
    let mut index = vec![
        first_pose + i / (elements * per_element),
        (i / per_element) % elements,
    ];
    let mut rest = i % per_element;
    let mut stride = per_element;
    for &d in dims {
        stride /= d;
        index.push(rest / stride);
        rest %= stride;
    }
    Err(PoissonError::NonFinite {
        what,
        index,
        value: data[i].to_f64(),
    })
}

/// Rejects meshes whose Poisson matrix is singular, counting components with a union-find over
/// the face edges (each unreferenced vertex is a component of its own).
fn check_nonsingular(mesh: &TriMesh) -> Result<()> {
    let n = mesh.vertex_count();
    let faces = mesh.faces();
    let mut zero_area = Vec::new();
    for f in 0..faces.len() {
        let [a, b, c] = mesh.triangle(f);
        if is_degenerate_triangle(a, b, c) {
            zero_area.push(f);
        }
    }
    let mut referenced = vec![false; n];
    faces
        .iter()
        .flatten()
        .for_each(|&v| referenced[v as usize] = true);
    let unreferenced: Vec<usize> = (0..n).filter(|&v| !referenced[v]).collect();
    let mut parent: Vec<u32> = (0..n as u32).collect();
    fn root(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for tri in faces {
        for k in 0..3 {
            let (a, b) = (
                root(&mut parent, tri[k]),
                root(&mut parent, tri[(k + 1) % 3]),
            );
            parent[a.max(b) as usize] = a.min(b);
        }
    }
    let mut sizes = vec![0usize; n];
    for v in 0..n as u32 {
        let r = root(&mut parent, v);
        sizes[r as usize] += 1;
    }
    let components = sizes.iter().filter(|&&s| s > 0).count();
    let reason = if let Some(&f) = zero_area.first() {
        let v = faces[f];
        format!(
            "face {f} (vertices {} {} {}) has zero area",
            v[0], v[1], v[2]
        )
    } else if let Some(&v) = unreferenced.first() {
        format!("vertex {v} is not used by any face")
    } else if components > 1 {
        let largest = sizes.iter().max().copied().unwrap_or(0);
        format!(
            "the vertices form {components} separate pieces (the largest has {largest} of {n} vertices)"
        )
    } else {
        return Ok(());
    };
    Err(PoissonError::SingularSystem {
        mesh: mesh.name().to_string(),
        reason,
        components,
        unreferenced_vertices: unreferenced.len(),
        zero_area_faces: zero_area.len(),
    })
}

thread_local! {
    /// Scratch of the simplicial block solve, kept per thread (at most `12 · #V` values).
    static SCRATCH: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// A block of at most `W` columns of a row-major `X  rows by w`, solved through a permuted,
/// padded copy.
struct Block<'a> {
    x: &'a mut [f64],
    w: usize,
    c0: usize,
    wb: usize,
    perm: Option<(&'a [usize], &'a [usize])>,
}

impl Block<'_> {
    fn solve<const W: usize>(self, factor: &SimplicialFactor<'_>) {
        let Block { x, w, c0, wb, perm } = self;
        let rows = x.len() / w;
        // faer's permutation: permuted row p is original row fwd[p]; original row i is permuted
        // row inv[i].
        // A per-thread buffer, reused across calls.
        SCRATCH.with_borrow_mut(|scratch| {
            scratch.clear();
            scratch.resize(rows * W, 0.0);
            let (y, _) = scratch.as_chunks_mut::<W>();
            for (p, yp) in y.iter_mut().enumerate() {
                let i = perm.map_or(p, |(fwd, _)| fwd[p]);
                yp[..wb].copy_from_slice(&x[i * w + c0..i * w + c0 + wb]);
            }
            factor.solve::<W>(y);
            for (i, xi) in x.chunks_exact_mut(w).enumerate() {
                let p = perm.map_or(i, |(_, inv)| inv[i]);
                xi[c0..c0 + wb].copy_from_slice(&y[p][..wb]);
            }
        });
    }
}

/// Vertex count from which the supernodal factorization is forced.
///
/// faer's automatic choice keeps the 42k-vertex elephant simplicial; forcing supernodal there
/// measured about 1.7× faster factorization and 1.5× faster 24-column solves, with one 3-column
/// solve about the same, while at 7k (cat) simplicial solves one pose about 2× faster.
pub const SUPERNODAL_FROM_VERTICES: usize = 20_000;

/// The symbolic-analysis settings [`PoissonSolver::new`] uses for a system of `n` rows: AMD
/// ordering, supernodal from [`SUPERNODAL_FROM_VERTICES`] on, faer's automatic choice below.
pub fn symbolic_params(n: usize) -> CholeskySymbolicParams<'static> {
    CholeskySymbolicParams {
        supernodal_flop_ratio_threshold: if n >= SUPERNODAL_FROM_VERTICES {
            SupernodalThreshold::FORCE_SUPERNODAL
        } else {
            SupernodalThreshold::AUTO
        },
        ..Default::default()
    }
}

fn factorization_error(mesh: &TriMesh, detail: String) -> PoissonError {
    PoissonError::Factorization {
        mesh: mesh.name().to_string(),
        detail,
    }
}

fn factorize_numeric(
    mesh: &TriMesh,
    symbolic: &SymbolicCholesky<usize>,
    system: SparseColMatRef<'_, usize, f64>,
) -> Result<Vec<f64>> {
    let mut factor = vec![0.0; symbolic.len_val()];
    let par = Par::Seq;
    let mut buf =
        MemBuffer::try_new(symbolic.factorize_numeric_llt_scratch::<f64>(par, Default::default()))
            .map_err(|e| factorization_error(mesh, format!("workspace allocation: {e:?}")))?;
    let result = symbolic.factorize_numeric_llt(
        &mut factor,
        system,
        faer::Side::Lower,
        Default::default(),
        par,
        MemStack::new(&mut buf),
        Default::default(),
    );
    match result {
        Ok(_) => Ok(factor),
        Err(LltError::NonPositivePivot { index }) => Err(PoissonError::SingularSystem {
            mesh: mesh.name().to_string(),
            reason: format!(
                "the Cholesky factorization met a non-positive pivot (at permuted column {index}), so the matrix is numerically singular; nearly-degenerate faces or extreme scales are likely"
            ),
            components: 1,
            unreferenced_vertices: 0,
            zero_area_faces: 0,
        }),
    }
}

/// `A[1.., 1..]` of a square CSC matrix with sorted row indices.
fn drop_first_row_and_column(a: SparseColMatRef<'_, usize, f64>) -> SparseColMat<usize, f64> {
    let n = a.nrows();
    let mut col_ptr = Vec::with_capacity(n);
    let mut row_idx = Vec::with_capacity(a.compute_nnz());
    let mut val = Vec::with_capacity(a.compute_nnz());
    col_ptr.push(0);
    for j in 1..n {
        for (i, &x) in a.row_idx_of_col(j).zip(a.val_of_col(j)) {
            if i > 0 {
                row_idx.push(i - 1);
                val.push(x);
            }
        }
        col_ptr.push(row_idx.len());
    }
    SparseColMat::new(
        SymbolicSparseColMat::new_checked(n - 1, n - 1, col_ptr, None, row_idx),
        val,
    )
}

fn add_to_diagonal(a: &mut SparseColMat<usize, f64>, i: usize, x: f64) {
    let start = a.symbolic().col_ptr()[i];
    let slot = a
        .symbolic()
        .row_idx_of_col_raw(i)
        .iter()
        .position(|&r| r == i)
        .expect("LᵀL has a full diagonal");
    a.val_mut()[start + slot] += x;
}
