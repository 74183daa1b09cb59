//! Per-face orientation quality of a pose against its template: inverted and flipped faces.
//!
//! Two counts, both comparing the pose's face normal `n'_f` with the template's face normal `n_f`
//! carried by a best rotation `R` (template → pose, Kabsch, det +1): a face counts when
//! `n'_f · (R n_f) < 0`.
//!
//! - **inverted** (the primary count): `R = R_f`, the best rotation of the face's own
//!   neighbourhood (its edge neighbours' corners, projected onto the face's plane; a closed form,
//!   see [`FlipCounter`]). It flags triangles that are inside-out relative to the surface around them
//!   (fold-overs, crumpled patches) and is blind to how far a body part turned: a forearm raised
//!   overhead rotates its faces by 150° without inverting one.
//! - **against rigid**: `R` is the best rigid alignment of the whole pose onto the template. It
//!   also counts every face of a part legitimately rotated by more than 90° (and the walls of a
//!   bump pushed in), but it sees what the local count cannot: a whole mesh (or a large region)
//!   mirrored or turned inside out, which is locally indistinguishable from a rotation.
//!
//! A triangle alone cannot be inverted: its own deformation always maps its template plane onto
//! its posed plane preserving the orientation each inherits from its corner order, so the test of
//! a face needs its neighbours. Reversing the corner order of a face changes the face list, not
//! the geometry, and reflecting a patch through its tangent plane makes a dent whose faces still
//! face outwards; an inverted face is one whose corner moved across the opposite edge (seen in the
//! tangent plane of its neighbourhood).

use glam::DVec3;
use npr_geom::TriMesh;
use npr_geom::ops::is_degenerate_triangle;
use serde::{Deserialize, Serialize};

use crate::align::CrossCovariance;
use crate::{EvalError, Result};

/// Face counts of one pose (or, summed, of many; see [`crate::FlipSummary`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FlipCounts {
    /// Faces compared, `#F`.
    pub faces: usize,
    /// Faces inside-out relative to their neighbourhood's best rotation (see [`FlipCounter`]).
    pub inverted: usize,
    /// Faces whose normal points against the template's after the best global rigid alignment.
    pub against_rigid: usize,
    /// Faces with no defined test, counted in neither of the two: zero area in the template or
    /// the pose (their normal is undefined), or a neighbourhood without a unique best rotation.
    pub undetermined: usize,
}

impl FlipCounts {
    /// `inverted / faces` (0 without faces).
    pub fn inverted_fraction(&self) -> f64 {
        fraction(self.inverted, self.faces)
    }

    /// `against_rigid / faces` (0 without faces).
    pub fn against_rigid_fraction(&self) -> f64 {
        fraction(self.against_rigid, self.faces)
    }

    /// Adds `other`'s counts to these.
    pub fn add(&mut self, other: &FlipCounts) {
        self.faces += other.faces;
        self.inverted += other.inverted;
        self.against_rigid += other.against_rigid;
        self.undetermined += other.undetermined;
    }
}

fn fraction(part: usize, whole: usize) -> f64 {
    if whole == 0 {
        0.0
    } else {
        part as f64 / whole as f64
    }
}

/// The flip counts of one named pose.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FlipReport {
    /// Name of the posed mesh.
    pub mesh: String,
    /// Its counts.
    pub counts: FlipCounts,
}

/// Counts inverted and flipped faces of poses of one template; build once per template, then
/// call [`FlipCounter::report`] per pose.
///
/// # Definitions
///
/// For face `f` with template corners `x_a, x_b, x_c` and posed corners `y_a, y_b, y_c`:
/// `n_f = normalize((x_b − x_a) × (x_c − x_a))`, `n'_f` likewise from the `y`.
///
/// - The **neighbourhood** `N(f)` is the face's three corners plus, for each of its edges, the
///   opposite corner of every other face on that edge (6 points on a manifold mesh, fewer on the
///   boundary; a point reached twice counts twice), with its cross-covariance
///   `H_f = Σ_{i ∈ N(f)} (yᵢ − ȳ)(xᵢ − x̄)ᵀ`.
/// - `f` is **inverted** when `n'_f · cof(H_f) n_f < 0`, where `cof(H)` is the cofactor matrix
///   (columns `h₂ × h₃, h₃ × h₁, h₁ × h₂` for the columns `hᵢ` of `H`; `det(H) H⁻ᵀ` when `H` is
///   invertible). Three equivalent readings:
///   1. `cof(H_f) n_f` points along `R_f n_f`, with `R_f` the best rotation (Kabsch, det +1)
///      mapping the neighbourhood's template points, projected onto the face's template plane,
///      onto its posed points: the face is inside-out against its neighbourhood's rigid motion.
///   2. For orthonormal `t₁, t₂` with `t₁ × t₂ = n_f`, `cof(H_f) n_f = (H_f t₁) × (H_f t₂)`: the
///      neighbourhood's least-squares deformation of the face's tangent plane (which is
///      `H_f [t₁ t₂]` times a positive-definite 2 × 2 matrix) has a negative determinant when
///      its image plane is oriented by the posed face's normal.
///   3. Normals transform by the cofactor matrix: `cof(H_f) n_f` is the template normal carried by
///      the neighbourhood's linear deformation.
///
///   Projecting onto the face's plane drops the neighbourhood's heights over it (its curvature),
///   which carry no orientation; it turns the per-face Kabsch problem into this closed form (no
///   SVD per face) with a unique answer whenever it is defined. Under any rigid motion
///   `n'_f · cof(H_f) n_f` is the 2 × 2 determinant of the projected neighbourhood's covariance,
///   positive because the face's own corners are not collinear: rigid motions invert nothing.
/// - `R` is the best rotation (Kabsch, det +1) over all `#V` vertices, each weighted 1. `f` is
///   **against rigid** when `n'_f · (R n_f) < 0`, i.e. when the pose aligned onto the template
///   (`y ↦ Rᵀ (y − ȳ) + x̄`) has the face's normal against the template's.
/// - `f` is **undetermined** (and in neither count) when its triangle is degenerate in the
///   template or the pose ([`npr_geom::ops::is_degenerate_triangle`]: height at most 1e-12 times
///   its longest edge, so no normal), or when `|cof(H_f) n_f| ≤ 1e-10 ‖H_f‖²_F` (the pose maps
///   the projected neighbourhood onto a line or a point, so `R_f` is not unique). No NaN reaches a
///   count: every undefined quantity is detected before it is used.
///
/// Both tests are invariant under any rigid motion of the template and, separately, of the pose,
/// and under uniform scaling of either.
///
/// Cost per pose: `O(#F)`, about 150 floating-point operations per face for the inverted test,
/// one 3 × 3 SVD for the global alignment, and no allocation (the neighbourhoods are built once,
/// by [`FlipCounter::new`]).
#[derive(Clone, Debug)]
pub struct FlipCounter {
    template: TriMesh,
    /// `#F` unit normals of the template; `None` for a degenerate face.
    normals: Vec<Option<DVec3>>,
    /// Opposite corners of the faces across each edge of face `f`:
    /// `across[across_offsets[f]..across_offsets[f + 1]]`.
    across_offsets: Vec<usize>,
    across: Vec<u32>,
}

impl FlipCounter {
    /// Prepares the counts on poses of `template` (`V  #V by 3`, `F  #F by 3`): its face normals
    /// and the neighbourhood of every face.
    pub fn new(template: &TriMesh) -> Self {
        let faces = template.faces();
        let normals = (0..faces.len())
            .map(|f| face_normal(template.triangle(f)))
            .collect();
        // Vertex → incident faces, compressed.
        let n = template.vertex_count();
        let mut star_offsets = vec![0usize; n + 1];
        for tri in faces {
            for &v in tri {
                star_offsets[v as usize + 1] += 1;
            }
        }
        for v in 0..n {
            star_offsets[v + 1] += star_offsets[v];
        }
        let mut fill = star_offsets.clone();
        let mut star = vec![0u32; star_offsets[n]];
        for (f, tri) in faces.iter().enumerate() {
            for &v in tri {
                star[fill[v as usize]] = f as u32;
                fill[v as usize] += 1;
            }
        }
        let mut across_offsets = Vec::with_capacity(faces.len() + 1);
        across_offsets.push(0);
        let mut across = Vec::with_capacity(3 * faces.len());
        for (f, &[a, b, c]) in faces.iter().enumerate() {
            for (p, q) in [(a, b), (b, c), (c, a)] {
                let incident = &star[star_offsets[p as usize]..star_offsets[p as usize + 1]];
                for &g in incident {
                    let other = faces[g as usize];
                    if g as usize != f
                        && other.contains(&q)
                        && let Some(&o) = other.iter().find(|&&w| w != p && w != q)
                    {
                        across.push(o);
                    }
                }
            }
            across_offsets.push(across.len());
        }
        Self {
            template: template.clone(),
            normals,
            across_offsets,
            across,
        }
    }

    /// Cross-covariance of face `f`'s neighbourhood from `x` (template positions) to `y` (a
    /// pose's), each relative to the face's first corner.
    fn covariance(&self, f: usize, x: &[DVec3], y: &[DVec3]) -> CrossCovariance {
        let tri = &self.template.faces()[f];
        let (x0, y0) = (x[tri[0] as usize], y[tri[0] as usize]);
        let mut h = CrossCovariance::default();
        let across = &self.across[self.across_offsets[f]..self.across_offsets[f + 1]];
        for &v in tri.iter().chain(across) {
            h.add(x[v as usize] - x0, y[v as usize] - y0);
        }
        h
    }

    /// The template this counter was built on.
    pub fn template(&self) -> &TriMesh {
        &self.template
    }

    /// Inverted and flipped faces of `posed` (`V  #V by 3` in the template's vertex order, the
    /// template's `F  #F by 3`); see [`FlipCounter`] for the definitions.
    ///
    /// Errors: [`EvalError::Connectivity`] when `posed` has another vertex count, face count or
    /// face list; [`EvalError::NoAlignment`] when some face is testable but the global best
    /// rotation is not unique (only for a pose unrelated to its template).
    pub fn report(&self, posed: &TriMesh) -> Result<FlipReport> {
        let template = &self.template;
        crate::error::check_same_connectivity(posed, template)?;
        let (x, y) = (template.positions(), posed.positions());
        let global = {
            let mut h = CrossCovariance::default();
            for (&p, &q) in x.iter().zip(y) {
                h.add(p - x[0], q - y[0]);
            }
            h.best_rotation()
        };
        let mut counts = FlipCounts {
            faces: template.face_count(),
            ..FlipCounts::default()
        };
        for f in 0..template.face_count() {
            let (Some(n), Some(n_posed)) = (self.normals[f], face_normal(posed.triangle(f))) else {
                counts.undetermined += 1;
                continue;
            };
            let Some(local) = self.covariance(f, x, y).best_rotation_of_normal(n) else {
                counts.undetermined += 1;
                continue;
            };
            let Some(global) = global else {
                return Err(EvalError::NoAlignment {
                    posed: posed.name().into(),
                    template: template.name().into(),
                });
            };
            counts.inverted += usize::from(n_posed.dot(local) < 0.0);
            counts.against_rigid += usize::from(n_posed.dot(global * n) < 0.0);
        }
        Ok(FlipReport {
            mesh: posed.name().into(),
            counts,
        })
    }
}

/// [`FlipCounter::report`] of `posed` against `template` (for one pose; build a [`FlipCounter`]
/// to count many poses of one template).
pub fn flipped_faces(template: &TriMesh, posed: &TriMesh) -> Result<FlipReport> {
    FlipCounter::new(template).report(posed)
}

/// Unit normal of a triangle, `None` when it is degenerate.
fn face_normal([a, b, c]: [DVec3; 3]) -> Option<DVec3> {
    (!is_degenerate_triangle(a, b, c)).then(|| (b - a).cross(c - a).normalize())
}
