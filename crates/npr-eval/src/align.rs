//! Best rotations between point sets (Kabsch), in f64: a 3 × 3 one-sided Jacobi SVD for the
//! general case, and a closed form for the image of a plane's normal when one set is projected
//! onto that plane.

use glam::{DMat3, DVec3};

/// Relative size at or below which a best rotation counts as not unique: `σ₂ / σ₁` in
/// [`best_rotation`], `|cof(H) n| / ‖H‖²_F` in [`CrossCovariance::best_rotation_of_normal`].
///
/// The one-sided Jacobi SVD resolves singular values to about `1e-16 · σ₁` absolute, so at this
/// threshold the second left singular vector is still accurate to about 1e-6 radians.
const RANK_TOL: f64 = 1e-10;

/// A column pair counts as orthogonal when `|a_p · a_q| ≤ ORTHO_TOL · |a_p| |a_q|`.
const ORTHO_TOL: f64 = 1e-15;

/// One-sided Jacobi converges quadratically; 3 × 3 matrices need 4 to 6 sweeps.
const MAX_SWEEPS: usize = 16;

/// Running sums for the cross-covariance `H = Σ (yᵢ − ȳ)(xᵢ − x̄)ᵀ` of point pairs `xᵢ → yᵢ`.
///
/// Callers pass points relative to a nearby origin (one per point set), so the sums stay at the
/// scale of the points' spread and the centring loses no precision.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CrossCovariance {
    count: f64,
    sum_x: DVec3,
    sum_y: DVec3,
    sum_yx: DMat3,
}

impl Default for CrossCovariance {
    /// No pairs (explicit: `DMat3::default()` is the identity, not zero).
    fn default() -> Self {
        Self {
            count: 0.0,
            sum_x: DVec3::ZERO,
            sum_y: DVec3::ZERO,
            sum_yx: DMat3::ZERO,
        }
    }
}

impl CrossCovariance {
    /// Adds the pair `x → y`.
    pub(crate) fn add(&mut self, x: DVec3, y: DVec3) {
        self.count += 1.0;
        self.sum_x += x;
        self.sum_y += y;
        self.sum_yx += outer(y, x);
    }

    /// `H  3 by 3`, `H = Σ (yᵢ − ȳ)(xᵢ − x̄)ᵀ` (zero without pairs).
    pub(crate) fn centred(&self) -> DMat3 {
        if self.count == 0.0 {
            return DMat3::ZERO;
        }
        self.sum_yx - outer(self.sum_y, self.sum_x / self.count)
    }

    /// The proper rotation that best maps the `x` points onto the `y` points; see
    /// [`best_rotation`].
    pub(crate) fn best_rotation(&self) -> Option<DMat3> {
        best_rotation(self.centred())
    }

    /// `R n` for the rotation `R` (det +1) that best maps the `x` points, projected onto the
    /// plane orthogonal to the unit vector `n` through their centroid, onto the `y` points;
    /// `None` when that rotation is not unique.
    ///
    /// With `Π = I − n nᵀ` the projected cross-covariance is `H Π`. For orthonormal `t₁, t₂` with
    /// `t₁ × t₂ = n`, the rotations are exactly the extensions of the orthonormal 3 × 2 frames
    /// `Q = R [t₁ t₂]`, and `tr(Rᵀ H Π) = tr(Qᵀ B)` with `B = H [t₁ t₂]`, so the best `Q` is
    /// the polar factor `B (BᵀB)^(−1/2)` (unique iff `B` has rank 2) and
    /// `R n = q₁ × q₂ = det((BᵀB)^(−1/2)) (b₁ × b₂)`. Hence
    /// `R n = normalize(b₁ × b₂) = normalize(cof(H) n)`, with `cof(H)` the cofactor matrix (the
    /// map that carries normals under `H`): no SVD needed. `None` when
    /// `|cof(H) n| ≤ 1e-10 · ‖H‖²_F`, that is when the projected points are mapped onto a line or
    /// a point (`B` numerically of rank below 2).
    pub(crate) fn best_rotation_of_normal(&self, n: DVec3) -> Option<DVec3> {
        let h = self.centred();
        let (c1, c2, c3) = (h.x_axis, h.y_axis, h.z_axis);
        // cof(H) has columns c₂ × c₃, c₃ × c₁, c₁ × c₂.
        let m = n.x * c2.cross(c3) + n.y * c3.cross(c1) + n.z * c1.cross(c2);
        let frobenius2 = c1.length_squared() + c2.length_squared() + c3.length_squared();
        let length = m.length();
        (length > RANK_TOL * frobenius2 && length.is_finite()).then(|| m / length)
    }
}

/// `y xᵀ`.
fn outer(y: DVec3, x: DVec3) -> DMat3 {
    DMat3::from_cols(y * x.x, y * x.y, y * x.z)
}

/// The rotation `R` (det +1) maximizing `tr(Rᵀ H)`, that is minimizing `Σ |R (xᵢ − x̄) − (yᵢ − ȳ)|²`
/// for `H = Σ (yᵢ − ȳ)(xᵢ − x̄)ᵀ` (Kabsch/Umeyama without scale).
///
/// With `H = U Σ Vᵀ`, `σ₁ ≥ σ₂ ≥ σ₃`: `R = u₁v₁ᵀ + u₂v₂ᵀ + (u₁ × u₂)(v₁ × v₂)ᵀ`, which equals
/// Kabsch's `U diag(1, 1, det(U Vᵀ)) Vᵀ` and needs only the two largest singular pairs, so a
/// rank-2 `H` (a planar point set) has a unique answer. `None` when the maximizer is not unique:
/// `σ₂ ≤ 1e-10 · σ₁` (collinear or coincident points, or unrelated point sets), or `det H < 0` with
/// `σ₂ − σ₃ ≤ 1e-10 · σ₁` (a reflection with a repeated smallest singular value); also when `H`
/// is not finite.
///
/// The SVD is one-sided Jacobi (Hestenes) on `H` itself rather than an eigen-decomposition of
/// `HᵀH`, so small singular values keep their precision.
pub(crate) fn best_rotation(h: DMat3) -> Option<DMat3> {
    let (a, v) = jacobi_svd(h);
    // H V = A = U Σ: the column norms are the singular values.
    let sigma = a.map(DVec3::length);
    let mut order = [0, 1, 2];
    order.sort_unstable_by(|&i, &j| sigma[j].total_cmp(&sigma[i]));
    let [i, j, k] = order;
    let unique = sigma[j] > RANK_TOL * sigma[i]
        && sigma[i].is_finite()
        && (h.determinant() >= 0.0 || sigma[j] - sigma[k] > RANK_TOL * sigma[i]);
    if !unique {
        return None;
    }
    let (u1, u2) = (a[i] / sigma[i], a[j] / sigma[j]);
    Some(outer(u1, v[i]) + outer(u2, v[j]) + outer(u1.cross(u2), v[i].cross(v[j])))
}

/// One-sided Jacobi (Hestenes) SVD: an orthogonal `V` such that the columns of `A = H V` are
/// orthogonal, i.e. `A = U Σ`; returns the columns of `A` and of `V`.
fn jacobi_svd(h: DMat3) -> ([DVec3; 3], [DVec3; 3]) {
    let mut a = [h.x_axis, h.y_axis, h.z_axis];
    let mut v = [DVec3::X, DVec3::Y, DVec3::Z];
    for _ in 0..MAX_SWEEPS {
        let mut rotated = false;
        for (p, q) in [(0, 1), (0, 2), (1, 2)] {
            let (alpha, beta, gamma) =
                (a[p].length_squared(), a[q].length_squared(), a[p].dot(a[q]));
            if gamma * gamma <= ORTHO_TOL * ORTHO_TOL * alpha * beta {
                continue;
            }
            rotated = true;
            // The smaller root of t² + 2ζt − 1 = 0 (no `hypot`: it costs more than the rest of
            // the rotation, and |ζ| < 1e150 cannot overflow ζ²).
            let zeta = (beta - alpha) / (2.0 * gamma);
            let t = if zeta.abs() < 1e150 {
                zeta.signum() / (zeta.abs() + (1.0 + zeta * zeta).sqrt())
            } else {
                0.5 / zeta
            };
            let c = 1.0 / (1.0 + t * t).sqrt();
            let s = c * t;
            (a[p], a[q]) = (c * a[p] - s * a[q], s * a[p] + c * a[q]);
            (v[p], v[q]) = (c * v[p] - s * v[q], s * v[p] + c * v[q]);
        }
        if !rotated {
            break;
        }
    }
    (a, v)
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DQuat;

    fn close(a: DMat3, b: DMat3, tol: f64) -> bool {
        (a - b).to_cols_array().iter().all(|d| d.abs() <= tol)
    }

    fn covariance(x: &[DVec3], y: &[DVec3]) -> CrossCovariance {
        let mut c = CrossCovariance::default();
        for (&p, &q) in x.iter().zip(y) {
            c.add(p, q);
        }
        c
    }

    #[test]
    fn recovers_a_rotation_of_a_spread_and_of_a_planar_set() {
        let r = DMat3::from_quat(DQuat::from_axis_angle(
            DVec3::new(0.3, -0.5, 0.8).normalize(),
            2.9,
        ));
        let solid = [
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(0.2, 1.5, 0.0),
            DVec3::new(0.1, 0.3, 0.7),
        ];
        let planar = [
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(0.2, 1.5, 0.0),
            DVec3::new(1.1, 0.9, 0.0),
        ];
        for x in [&solid[..], &planar[..]] {
            let y: Vec<DVec3> = x.iter().map(|&p| r * p + DVec3::splat(3.0)).collect();
            let got = covariance(x, &y).best_rotation().unwrap();
            assert!(close(got, r, 1e-13), "{got} vs {r}");
        }
    }

    #[test]
    fn the_normal_closed_form_is_kabsch_of_the_projected_points() {
        // A curved, sheared and rotated neighbourhood-like set.
        let x = [
            DVec3::new(0.0, 0.0, 0.05),
            DVec3::new(1.0, 0.1, -0.02),
            DVec3::new(0.3, 0.9, 0.1),
            DVec3::new(-0.8, 0.4, 0.0),
            DVec3::new(0.5, -0.7, 0.08),
            DVec3::new(1.2, 1.1, -0.1),
        ];
        let a = DMat3::from_cols_array(&[1.1, 0.3, -0.2, -0.4, 0.9, 0.5, 0.2, -0.1, 1.3]);
        let y: Vec<DVec3> = x.iter().map(|&p| a * p + DVec3::X).collect();
        let n = DVec3::new(0.1, -0.2, 1.0).normalize();
        let got = covariance(&x, &y).best_rotation_of_normal(n).unwrap();
        // Kabsch on the points projected onto the plane orthogonal to n.
        let projected: Vec<DVec3> = x.iter().map(|&p| p - p.dot(n) * n).collect();
        let r = covariance(&projected, &y).best_rotation().unwrap();
        assert!((got - r * n).length() < 1e-12, "{got} vs {}", r * n);
        // The tangent-frame form (H t₁) × (H t₂).
        let h = covariance(&x, &y).centred();
        let t1 = n.any_orthonormal_vector();
        let t2 = n.cross(t1);
        assert!((got - (h * t1).cross(h * t2).normalize()).length() < 1e-12);
        // Undefined when the pose maps everything onto a line.
        let line: Vec<DVec3> = x.iter().map(|p| DVec3::X * (p.x + p.y)).collect();
        assert!(covariance(&x, &line).best_rotation_of_normal(n).is_none());
    }

    #[test]
    fn a_reflection_gives_the_closest_proper_rotation() {
        // Mirror z of a flat-ish set whose heights are uncorrelated with x and y: the best
        // proper rotation keeps the plane (identity).
        let x = [
            DVec3::new(0.0, 0.0, 0.1),
            DVec3::new(2.0, 0.0, -0.1),
            DVec3::new(0.0, 2.0, -0.1),
            DVec3::new(2.0, 2.0, 0.1),
        ];
        let y: Vec<DVec3> = x.iter().map(|p| DVec3::new(p.x, p.y, -p.z)).collect();
        let r = covariance(&x, &y).best_rotation().unwrap();
        assert!((r.determinant() - 1.0).abs() < 1e-14);
        assert!(close(r, DMat3::IDENTITY, 1e-14), "{r}");
    }

    #[test]
    fn not_unique_for_collinear_points_and_isotropic_reflections() {
        let line = [DVec3::ZERO, DVec3::X, DVec3::X * 2.0];
        assert!(covariance(&line, &line).best_rotation().is_none());
        assert!(CrossCovariance::default().best_rotation().is_none());
        let diagonal = |d: [f64; 3]| best_rotation(DMat3::from_diagonal(DVec3::from_array(d)));
        assert!(diagonal([1.0, 1.0, -1.0]).is_none());
        assert!(diagonal([1.0, -1.0, -1.0]).is_some());
        assert!(diagonal([f64::INFINITY; 3]).is_none());
    }
}
