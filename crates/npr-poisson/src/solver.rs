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
//! with respect to `J` with the same factorization: the solve is a linear map `S` with a
//! symmetric system matrix, so `∂loss/∂J = M G K⁻¹ (…) ∂loss/∂V`.

use std::sync::Arc;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::LltError;
use faer::sparse::linalg::cholesky::{
    LltRef, SymbolicCholesky, SymbolicCholeskyRaw, SymmetricOrdering, factorize_symbolic_cholesky,
};
use faer::sparse::{SparseColMat, SparseColMatRef, SymbolicSparseColMat};
use faer::{Conj, MatMut, Par};
use npr_geom::ops::{FaceGradients, FaceJacobians, cotmatrix, is_degenerate_triangle};
use npr_geom::{DVec3, FaceList, TriMesh};
use rayon::prelude::*;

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
    /// Vertex → corner incidence (CSR): corners `3f + i` of vertex `v` are
    /// `corners[corner_ptr[v]..corner_ptr[v + 1]]`.
    corner_ptr: Vec<usize>,
    corners: Vec<u32>,
    /// `L  #V by #V`, full symmetric storage.
    laplacian: SparseColMat<usize, f64>,
    /// The factorized matrix: `L[1.., 1..]` (pin) or `LᵀL + λ e₀ e₀ᵀ` (soft pin), full storage.
    system: SparseColMat<usize, f64>,
    symbolic: SymbolicCholesky<usize>,
    factor: Vec<f64>,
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
        let (corner_ptr, corners) = corner_incidence(mesh.faces(), n);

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
            Default::default(),
        )
        .map_err(|e| factorization_error(mesh, format!("symbolic analysis: {e:?}")))?;
        let factor = factorize_numeric(mesh, &symbolic, system.as_ref())?;
        Ok(Self {
            inner: Arc::new(Inner {
                mesh: mesh.name().to_string(),
                null_space,
                vertex_count: n,
                faces: mesh.face_list().clone(),
                weighted_grads,
                corner_ptr,
                corners,
                laplacian,
                system,
                symbolic,
                factor,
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
            .flat_map(|j| j.per_face().iter().flatten().flatten().copied())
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
    pub fn solve_flat<T: Element>(&self, jacobians: &[T], vertices: &mut [T]) -> Result<()> {
        let batch = self.batch_of(jacobians.len(), 9 * self.face_count(), "jacobians")?;
        check_len(vertices.len(), batch, self.vertex_count(), "vertices")?;
        let t0 = std::time::Instant::now();
        check_finite(jacobians, self.face_count(), &[3, 3], "jacobians")?;
        let t1 = std::time::Instant::now();
        let rows = self.vertex_count() - self.first_unknown();
        let mut rhs = vec![0.0; rows * 3 * batch];
        self.assemble_rhs(jacobians, &mut rhs, batch);
        let t2 = std::time::Instant::now();
        if let NullSpace::SoftPin { .. } = self.inner.null_space {
            // Lᵀ rhs (+ λ e₀ c with c = 0); L is symmetric.
            let mut lr = vec![0.0; rhs.len()];
            self.laplacian_times(&rhs, &mut lr);
            rhs = lr;
        }
        self.solve_columns(&mut rhs);
        let t3 = std::time::Instant::now();
        self.write_centred(&rhs, vertices, batch)?;
        let t4 = std::time::Instant::now();
        if std::env::var_os("NPR_PROFILE").is_some() {
            eprintln!("PROFILE finite {:?} rhs {:?} solve {:?} write {:?}", t1 - t0, t2 - t1, t3 - t2, t4 - t3);
        }
        Ok(())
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
        let nv = self.vertex_count();
        let nf = self.face_count();
        let batch = self.batch_of(vertex_grads.len(), 3 * nv, "vertex gradients")?;
        if jacobian_grads.len() != batch * 9 * nf {
            return Err(PoissonError::ShapeMismatch {
                what: "jacobian gradients",
                expected: format!("[{batch}, {nf}, 3, 3] ({} values)", batch * 9 * nf),
                actual: format!("{} values", jacobian_grads.len()),
            });
        }
        check_finite(vertex_grads, nv, &[3], "vertex gradients")?;
        let first = self.first_unknown();
        let rows = nv - first;
        // C dV: centre each column (the centring is symmetric), then drop the pinned row.
        let mut w = vec![0.0; rows * 3 * batch];
        w.par_chunks_mut(rows).enumerate().for_each(|(col, dst)| {
            let (b, r) = (col / 3, col % 3);
            let src = &vertex_grads[b * 3 * nv..(b + 1) * 3 * nv];
            let mean = (0..nv).map(|v| src[3 * v + r].to_f64()).sum::<f64>() / nv as f64;
            for (i, d) in dst.iter_mut().enumerate() {
                *d = src[3 * (i + first) + r].to_f64() - mean;
            }
        });
        self.solve_columns(&mut w);
        if let NullSpace::SoftPin { .. } = self.inner.null_space {
            let mut lw = vec![0.0; w.len()];
            self.laplacian_times(&w, &mut lw);
            w = lw;
        }
        // ∂loss/∂J = M G w: dJ[f][r][c] = Σ_i dblA_f ∇φ_{f,i}[c] · w[v_i][r].
        let faces = &self.inner.faces;
        let wg = &self.inner.weighted_grads;
        jacobian_grads
            .par_chunks_mut(9 * nf)
            .enumerate()
            .for_each(|(b, dst)| {
                let cols = &w[3 * b * rows..3 * (b + 1) * rows];
                dst.par_chunks_mut(9)
                    .with_min_len(1024)
                    .enumerate()
                    .for_each(|(f, out)| {
                        let mut j = [[0.0f64; 3]; 3];
                        for (i, &v) in faces[f].iter().enumerate() {
                            let Some(row) = (v as usize).checked_sub(first) else {
                                continue; // the pinned vertex has w = 0
                            };
                            for (r, jr) in j.iter_mut().enumerate() {
                                let x = cols[r * rows + row];
                                for (c, e) in jr.iter_mut().enumerate() {
                                    *e += wg[f][i][c] * x;
                                }
                            }
                        }
                        for (o, &x) in out.iter_mut().zip(j.iter().flatten()) {
                            *o = T::from_f64(x);
                        }
                    });
            });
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

    /// Solves `system · X = B` in place for `B` stored column-major (`rows` values per column),
    /// splitting the columns over the rayon threads; each solve is sequential (faer's parallel
    /// triangular solve is slower at these sizes).
    pub(crate) fn solve_columns(&self, b: &mut [f64]) {
        let rows = self.inner.system.nrows();
        if b.is_empty() {
            return;
        }
        let ncols = b.len() / rows;
        let threads = rayon::current_num_threads().max(1);
        let per_task = std::env::var("NPR_COLS").ok().and_then(|s| s.parse().ok()).unwrap_or(ncols.div_ceil(threads.min(ncols)));
        let llt = LltRef::new(&self.inner.symbolic, &self.inner.factor);
        b.par_chunks_mut(per_task * rows).for_each(|chunk| {
            let k = chunk.len() / rows;
            let mut buf = MemBuffer::new(
                self.inner
                    .symbolic
                    .solve_in_place_scratch::<f64>(k, Par::Seq),
            );
            let mat = MatMut::from_column_major_slice_mut(chunk, rows, k);
            llt.solve_in_place_with_conj(Conj::No, mat, Par::Seq, MemStack::new(&mut buf));
        });
    }

    /// `rhs = Gᵀ M J` for every pose, column-major: column `3b + r` holds coordinate `r` of pose
    /// `b` at the system's rows (vertices from [`Self::first_unknown`] on).
    fn assemble_rhs<T: Element>(&self, jacobians: &[T], rhs: &mut [f64], batch: usize) {
        let first = self.first_unknown();
        let rows = self.vertex_count() - first;
        let nf = self.face_count();
        let inner = &*self.inner;
        rhs.par_chunks_mut(3 * rows)
            .zip(jacobians.par_chunks(9 * nf))
            .take(batch)
            .for_each(|(cols, jac)| {
                let (x, rest) = cols.split_at_mut(rows);
                let (y, z) = rest.split_at_mut(rows);
                x.par_chunks_mut(2048)
                    .zip(y.par_chunks_mut(2048))
                    .zip(z.par_chunks_mut(2048))
                    .enumerate()
                    .for_each(|(chunk, ((x, y), z))| {
                        for k in 0..x.len() {
                            let v = first + chunk * 2048 + k;
                            let mut acc = [0.0f64; 3];
                            for &corner in
                                &inner.corners[inner.corner_ptr[v]..inner.corner_ptr[v + 1]]
                            {
                                let (f, i) = (corner as usize / 3, corner as usize % 3);
                                let g = &inner.weighted_grads[f][i];
                                let jf = &jac[9 * f..9 * f + 9];
                                for (r, a) in acc.iter_mut().enumerate() {
                                    *a += jf[3 * r].to_f64() * g[0]
                                        + jf[3 * r + 1].to_f64() * g[1]
                                        + jf[3 * r + 2].to_f64() * g[2];
                                }
                            }
                            x[k] = acc[0];
                            y[k] = acc[1];
                            z[k] = acc[2];
                        }
                    });
            });
    }

    /// `out = L · x` per column (full-length columns; soft pin only).
    fn laplacian_times(&self, x: &[f64], out: &mut [f64]) {
        let l = self.inner.laplacian.as_ref();
        let n = l.nrows();
        out.par_chunks_mut(n)
            .zip(x.par_chunks(n))
            .for_each(|(o, xc)| {
                o.par_chunks_mut(2048).enumerate().for_each(|(chunk, oc)| {
                    for (k, ov) in oc.iter_mut().enumerate() {
                        // L is symmetric: row i equals column i.
                        let i = chunk * 2048 + k;
                        *ov = l
                            .row_idx_of_col(i)
                            .zip(l.val_of_col(i))
                            .map(|(j, &w)| w * xc[j])
                            .sum();
                    }
                });
            });
    }

    /// Writes the solution columns as `#B by #V by 3`, re-inserting the pinned vertex and
    /// subtracting the mean.
    fn write_centred<T: Element>(&self, x: &[f64], vertices: &mut [T], batch: usize) -> Result<()> {
        let nv = self.vertex_count();
        let first = self.first_unknown();
        let rows = nv - first;
        vertices
            .par_chunks_mut(3 * nv)
            .take(batch)
            .enumerate()
            .try_for_each(|(b, dst)| {
                let cols = &x[3 * b * rows..3 * (b + 1) * rows];
                let mean: [f64; 3] = std::array::from_fn(|r| {
                    cols[r * rows..(r + 1) * rows].iter().sum::<f64>() / nv as f64
                });
                dst.par_chunks_mut(3).enumerate().for_each(|(v, p)| {
                    for r in 0..3 {
                        let value = match v.checked_sub(first) {
                            Some(row) => cols[r * rows + row],
                            None => 0.0,
                        };
                        p[r] = T::from_f64(value - mean[r]);
                    }
                });
                match dst.iter().position(|x| !x.to_f64().is_finite()) {
                    Some(i) => Err(PoissonError::NonFiniteSolution {
                        mesh: self.inner.mesh.clone(),
                        pose: b,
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

/// The first non-finite entry of a `#B by #E by dims…` buffer (`dims` the shape of one element:
/// `[3, 3]` for a Jacobian, `[3]` for a vertex), as an error with its full index.
fn check_finite<T: Element>(data: &[T], elements: usize, dims: &[usize], what: &'static str) -> Result<()> {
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
    let mut index = vec![i / (elements * per_element), (i / per_element) % elements];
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

/// Vertex → corner incidence as CSR: corner `3f + i` for corner `i` of face `f`.
fn corner_incidence(faces: &[[u32; 3]], n: usize) -> (Vec<usize>, Vec<u32>) {
    let mut ptr = vec![0usize; n + 1];
    faces
        .iter()
        .flatten()
        .for_each(|&v| ptr[v as usize + 1] += 1);
    for v in 0..n {
        ptr[v + 1] += ptr[v];
    }
    let mut next = ptr.clone();
    let mut corners = vec![0u32; 3 * faces.len()];
    for (f, tri) in faces.iter().enumerate() {
        for (i, &v) in tri.iter().enumerate() {
            corners[next[v as usize]] = (3 * f + i) as u32;
            next[v as usize] += 1;
        }
    }
    (ptr, corners)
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
