//! The thickness term (not in the paper): keeps the two sheets of a thin part (an ear, a flap)
//! from passing through each other, which Eq. 6's terms cannot see (a flap whose sheets have
//! crossed keeps its edge lengths and nearly its Laplacian).
//!
//! At rest, every vertex `i` of a part thinner than [`npr_geom::sampling::THIN_PART`] is paired
//! with the point of the opposite sheet its inward ray meets
//! ([`npr_geom::sampling::opposite_points`]): a face
//! `f = (a, b, c)` and barycentric coordinates `β`. In a pose `V`, the pair's thickness is the
//! signed distance from `V_i` to that face's plane,
//!
//! `s_i(V) = (β_a V_a + β_b V_b + β_c V_c − V_i) · n_f(V)`, with `n_f` the unit normal of `f`,
//!
//! positive at rest (the face's normal points away from `i`) and negative once the sheets have
//! crossed. The term is the mean over the pairs of `max(0, τ − s_i(V) / s_i(V̄))²` with
//! `τ` = [`KEPT_FRACTION`]: zero while every thin part keeps at least that share of its rest
//! thickness, and growing quadratically as a part is squeezed through itself. Its gradient
//! reaches every vertex of a squeezed part and the face across from it, not only the vertices
//! along an intersection curve.

use candle_core::{Device, Tensor};
use npr_geom::TriMesh;
use npr_geom::sampling::{THIN_PART, opposite_points};
use npr_nets::positions_tensor;

use crate::Result;

/// The share of its rest thickness a thin part may lose before the term costs anything.
pub const KEPT_FRACTION: f64 = 0.5;

/// Added to squared normal lengths before the square root, so a collapsed face has a finite
/// gradient.
const NORMAL_EPS: f64 = 1e-20;

/// The pairs across a template's thin parts and their rest thickness (see the module
/// documentation).
#[derive(Clone, Debug)]
pub struct ThicknessTerm {
    pairs: Pairs,
    /// `#P` thickness at rest, computed by [`Pairs::thickness`] like the posed one, so the
    /// term is exactly zero on the template.
    rest: Tensor,
}

/// The pairs as index and weight tensors.
#[derive(Clone, Debug)]
struct Pairs {
    /// `#P` vertex indices.
    vertex: Tensor,
    /// `#P` indices of each corner of the opposite face.
    corners: [Tensor; 3],
    /// `#P by 1` barycentric coordinate of each corner.
    barycentric: [Tensor; 3],
}

impl ThicknessTerm {
    /// The pairs of `template` (the target in the networks' frame, no degenerate faces), with
    /// tensors on `device`.
    pub fn new(template: &TriMesh, device: &Device) -> Result<Self> {
        let faces = template.faces();
        let found = opposite_points(template, THIN_PART);
        let vertex: Vec<u32> = found.iter().map(|p| p.vertex).collect();
        let corner = |k: usize| -> Result<Tensor> {
            let c: Vec<u32> = found.iter().map(|p| faces[p.face as usize][k]).collect();
            Ok(Tensor::from_vec(c, found.len(), device)?)
        };
        let weight = |k: usize| -> Result<Tensor> {
            let w: Vec<f32> = found.iter().map(|p| p.barycentric[k] as f32).collect();
            Ok(Tensor::from_vec(w, (found.len(), 1), device)?)
        };
        let pairs = Pairs {
            vertex: Tensor::from_vec(vertex, found.len(), device)?,
            corners: [corner(0)?, corner(1)?, corner(2)?],
            barycentric: [weight(0)?, weight(1)?, weight(2)?],
        };
        let rest = pairs.thickness(&positions_tensor(template.positions(), device)?)?;
        Ok(Self { pairs, rest })
    }

    /// How many vertices are paired (0 on a template without thin parts).
    pub fn pair_count(&self) -> usize {
        self.pairs.vertex.elem_count()
    }

    /// `s(V)  #P`: each pair's signed thickness in the pose `V  #V by 3`.
    pub fn thickness(&self, v: &Tensor) -> Result<Tensor> {
        self.pairs.thickness(v)
    }

    /// The term in the pose `V  #V by 3`: a scalar tensor, exactly 0 at rest and 0 without
    /// pairs.
    pub fn penalty(&self, v: &Tensor) -> Result<Tensor> {
        if self.pair_count() == 0 {
            return Ok(Tensor::zeros((), candle_core::DType::F32, v.device())?);
        }
        let ratio = (self.thickness(v)? / &self.rest)?;
        Ok(ratio
            .affine(-1.0, KEPT_FRACTION)?
            .relu()?
            .sqr()?
            .mean_all()?)
    }
}

impl Pairs {
    /// `s(V)  #P` (see [`ThicknessTerm::thickness`]).
    fn thickness(&self, v: &Tensor) -> Result<Tensor> {
        let [a, b, c] = [0, 1, 2].map(|k| v.index_select(&self.corners[k], 0));
        let (a, b, c) = (a?, b?, c?);
        let across = ((a.broadcast_mul(&self.barycentric[0])?
            + b.broadcast_mul(&self.barycentric[1])?)?
            + c.broadcast_mul(&self.barycentric[2])?)?;
        let towards = (across - v.index_select(&self.vertex, 0)?)?;
        let normal = cross(&(&b - &a)?, &(&c - &a)?)?;
        let length = normal
            .sqr()?
            .sum_keepdim(1)?
            .affine(1.0, NORMAL_EPS)?
            .sqrt()?;
        Ok((towards * normal)?
            .sum(1)?
            .broadcast_div(&length.squeeze(1)?)?)
    }
}

/// Row-wise `x × y` of two `#P by 3` tensors.
fn cross(x: &Tensor, y: &Tensor) -> candle_core::Result<Tensor> {
    let col = |t: &Tensor, k: usize| t.narrow(1, k, 1);
    let (x0, x1, x2) = (col(x, 0)?, col(x, 1)?, col(x, 2)?);
    let (y0, y1, y2) = (col(y, 0)?, col(y, 1)?, col(y, 2)?);
    Tensor::cat(
        &[
            ((&x1 * &y2)? - (&x2 * &y1)?)?,
            ((&x2 * &y0)? - (&x0 * &y2)?)?,
            ((&x0 * &y1)? - (&x1 * &y0)?)?,
        ],
        1,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Var;
    use npr_geom::DVec3;
    use npr_geom::primitives::{slab, torus};

    fn points(p: &[DVec3]) -> Tensor {
        positions_tensor(p, &Device::Cpu).unwrap()
    }

    fn value(t: &Tensor) -> f32 {
        t.to_scalar::<f32>().unwrap()
    }

    /// A flap 0.02 thick, 0.5 wide: thin by [`THIN_PART`] (0.03).
    fn flap() -> TriMesh {
        slab(8, 0.5, 0.02).unwrap()
    }

    /// The flap's top sheet (z = thickness) lowered by `by`, its rim following halfway.
    fn lowered(mesh: &TriMesh, by: f64) -> Vec<DVec3> {
        mesh.positions()
            .iter()
            .map(|p| if p.z > 0.0 { *p - DVec3::Z * by } else { *p })
            .collect()
    }

    #[test]
    fn a_flap_is_paired_and_a_thick_body_is_not() {
        let term = ThicknessTerm::new(&flap(), &Device::Cpu).unwrap();
        // Every vertex of both sheets, the rim's too (their normals lean out by less than 60°,
        // the rim faces being narrow): 2 · 9².
        assert_eq!(term.pair_count(), 2 * 9 * 9);
        let body = torus(24, 12, 0.4, 0.15, 0.0, 0).unwrap();
        assert_eq!(
            ThicknessTerm::new(&body, &Device::Cpu)
                .unwrap()
                .pair_count(),
            0
        );
    }

    #[test]
    fn zero_at_rest_and_under_rigid_motion_and_mild_thinning() {
        let mesh = flap();
        let term = ThicknessTerm::new(&mesh, &Device::Cpu).unwrap();
        assert_eq!(
            value(&term.penalty(&points(mesh.positions())).unwrap()),
            0.0
        );
        // A rotation (about x by 0.7, then about z by 0.3) and a translation.
        let (c1, s1, c2, s2) = (0.7f64.cos(), 0.7f64.sin(), 0.3f64.cos(), 0.3f64.sin());
        let moved: Vec<DVec3> = mesh
            .positions()
            .iter()
            .map(|p| {
                let q = DVec3::new(p.x, c1 * p.y - s1 * p.z, s1 * p.y + c1 * p.z);
                DVec3::new(c2 * q.x - s2 * q.y, s2 * q.x + c2 * q.y, q.z)
                    + DVec3::new(0.3, -0.2, 0.1)
            })
            .collect();
        assert_eq!(value(&term.penalty(&points(&moved)).unwrap()), 0.0);
        // Thinned to 60 %: above the kept fraction, free.
        let thinner = lowered(&mesh, 0.4 * 0.02);
        assert_eq!(value(&term.penalty(&points(&thinner)).unwrap()), 0.0);
    }

    #[test]
    fn grows_as_the_sheets_are_squeezed_through_each_other() {
        let mesh = flap();
        let term = ThicknessTerm::new(&mesh, &Device::Cpu).unwrap();
        let cost = |share_lost: f64| {
            value(
                &term
                    .penalty(&points(&lowered(&mesh, share_lost * 0.02)))
                    .unwrap(),
            )
        };
        // Kept 30 %, 0 % (flat), −50 % (crossed): (0.5 − r)² = 0.04, 0.25, 1.
        for (lost, want) in [(0.7, 0.04), (1.0, 0.25), (1.5, 1.0)] {
            let got = f64::from(cost(lost));
            assert!(
                (got - want).abs() < 1e-4,
                "lost {lost}: {got} against {want}"
            );
        }
    }

    #[test]
    fn its_gradient_pushes_the_sheets_apart() {
        let mesh = flap();
        let term = ThicknessTerm::new(&mesh, &Device::Cpu).unwrap();
        let crossed = Var::from_tensor(&points(&lowered(&mesh, 1.5 * 0.02))).unwrap();
        let grads = term
            .penalty(crossed.as_tensor())
            .unwrap()
            .backward()
            .unwrap();
        let g: Vec<Vec<f32>> = grads.get(crossed.as_tensor()).unwrap().to_vec2().unwrap();
        let inner = |p: &DVec3| p.x > 1e-9 && p.x < 0.5 - 1e-9 && p.y > 1e-9 && p.y < 0.5 - 1e-9;
        for (p, g) in mesh.positions().iter().zip(&g) {
            if !inner(p) {
                continue;
            }
            // Descending the gradient lifts the (lowered) top sheet and lowers the bottom one.
            if p.z > 0.0 {
                assert!(g[2] < 0.0, "top vertex {p}: {g:?}");
            } else {
                assert!(g[2] > 0.0, "bottom vertex {p}: {g:?}");
            }
        }
    }
}
