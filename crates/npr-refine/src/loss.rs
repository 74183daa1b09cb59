//! The refinement loss of Eq. 6 with the terms of Appendix A.1 (Eqs. 11, 12).

use candle_core::{Device, Tensor};
use npr_geom::TriMesh;
use npr_geom::ops::unique_edges;
use npr_nets::{PoseLatent, positions_tensor};
use serde::{Deserialize, Serialize};

use crate::{LaplacianOp, LossWeights, Result, ThicknessTerm};

/// Added to squared edge lengths before the square root, so a collapsed edge has a finite
/// gradient (zero instead of 0/0); far below the squared length of any edge of a unit-cube mesh
/// in f32.
const LENGTH_EPS: f64 = 1e-12;

/// The three terms of Eq. 6, the thickness term, and their weighted sum, as tensors
/// (`T = Tensor`, scalars) or values (`T = f32`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossTerms<T> {
    /// `L_lap`.
    pub lap: T,
    /// `L_edge`.
    pub edge: T,
    /// The latent regularizer `Σ_k ‖z_k − z′_k‖² + ‖h_k − h′_k‖²`.
    pub reg: T,
    /// The thickness term ([`ThicknessTerm`]); 0 when its weight is 0 (not computed then).
    /// Absent from logs written before it: 0.
    #[serde(default)]
    pub thick: T,
    /// `λ_lap L_lap + λ_edge L_edge + λ_reg reg + λ_thick thick`.
    pub total: T,
}

impl LossTerms<Tensor> {
    /// Term by term sum.
    pub fn add(&self, other: &Self) -> Result<Self> {
        Ok(Self {
            lap: (&self.lap + &other.lap)?,
            edge: (&self.edge + &other.edge)?,
            reg: (&self.reg + &other.reg)?,
            thick: (&self.thick + &other.thick)?,
            total: (&self.total + &other.total)?,
        })
    }

    /// The same values without their graph (which can hold a whole decode).
    pub fn detach(&self) -> Self {
        Self {
            lap: self.lap.detach(),
            edge: self.edge.detach(),
            reg: self.reg.detach(),
            thick: self.thick.detach(),
            total: self.total.detach(),
        }
    }

    /// Every term times `factor` (a batch mean: `1 / n`).
    pub fn scale(&self, factor: f64) -> Result<Self> {
        Ok(Self {
            lap: self.lap.affine(factor, 0.0)?,
            edge: self.edge.affine(factor, 0.0)?,
            reg: self.reg.affine(factor, 0.0)?,
            thick: self.thick.affine(factor, 0.0)?,
            total: self.total.affine(factor, 0.0)?,
        })
    }

    /// The values (f32, as the loss computes them).
    pub fn values(&self) -> Result<LossTerms<f32>> {
        let v =
            |t: &Tensor| -> Result<f32> { Ok(t.to_dtype(candle_core::DType::F32)?.to_scalar()?) };
        Ok(LossTerms {
            lap: v(&self.lap)?,
            edge: v(&self.edge)?,
            reg: v(&self.reg)?,
            thick: v(&self.thick)?,
            total: v(&self.total)?,
        })
    }
}

/// The refinement loss on one target template `M̄^T` (`V̄  #V by 3`):
///
/// - `L_lap(V) = (1/#V) Σ_i ‖(L_T (V − V̄))_i‖`, with `L_T` the cotangent Laplacian of the
///   template ([`LaplacianOp`]). Eq. 11 leaves the norm open; chosen: the mean Euclidean norm
///   per vertex, a length like the edge term's (both are means of lengths, so λ_lap = λ_edge = 1
///   weighs them alike; on the synthetic problem of the tests the mean squared norm was 100×
///   below the edge term and did nothing), independent of the template's resolution.
///   (`L_T` has libigl's scale: entries ½ (cot α + cot β), rows summing to zero, so translations
///   cost nothing.)
/// - `L_edge(V) = (1/#E) Σ_{i,j} |‖V_i − V_j‖ − ‖V̄_i − V̄_j‖|` over the unique edges of the
///   template (Eq. 12 sums; the mean keeps the term independent of the resolution).
/// - `reg(Z, Z′) = Σ_k ‖z_k − z′_k‖² + ‖h_k − h′_k‖²`, summed over the keypoints as in Eq. 6.
/// - `thick(V)`, not in the paper (0 in [`LossWeights::default`], 1 in
///   [`crate::FitOptions::for_nets`] for networks sampling at rest): how far the pose squeezes
///   the template's thin parts through themselves ([`ThicknessTerm`]); its pairs are only
///   searched for when λ_thick > 0.
///
/// Every term is zero on the template itself (`V = V̄`, `Z′ = Z`).
#[derive(Clone, Debug)]
pub struct RefineLoss {
    weights: LossWeights,
    laplacian: LaplacianOp,
    rest: Tensor,
    from: Tensor,
    to: Tensor,
    rest_lengths: Tensor,
    thickness: Option<ThicknessTerm>,
}

impl RefineLoss {
    /// The loss on `template` (the target in the networks' frame, no degenerate faces), with
    /// tensors on `device`.
    pub fn new(template: &TriMesh, weights: LossWeights, device: &Device) -> Result<Self> {
        weights.validate()?;
        let laplacian = LaplacianOp::new(template)?;
        let rest = positions_tensor(template.positions(), device)?;
        let edges = unique_edges(template.faces());
        let (from, to): (Vec<u32>, Vec<u32>) = edges.iter().map(|e| (e[0], e[1])).unzip();
        let from = Tensor::from_vec(from, edges.len(), device)?;
        let to = Tensor::from_vec(to, edges.len(), device)?;
        // The rest lengths with the same operations as the posed ones, so the term is exactly
        // zero on the template.
        let rest_lengths = edge_lengths(&rest, &from, &to)?;
        let thickness = if weights.thick > 0.0 {
            Some(ThicknessTerm::new(template, device)?)
        } else {
            None
        };
        Ok(Self {
            weights,
            laplacian,
            rest,
            from,
            to,
            rest_lengths,
            thickness,
        })
    }

    /// The weights.
    pub fn weights(&self) -> &LossWeights {
        &self.weights
    }

    /// `L_lap(V)` for `V  #V by 3`: a scalar tensor.
    pub fn laplacian(&self, v: &Tensor) -> Result<Tensor> {
        let d = self.laplacian.apply(&(v - &self.rest)?)?;
        // √(‖·‖² + ε) − √ε: the norm with a finite gradient at zero, exactly 0 there (the f32
        // square root is correctly rounded, so both roots of ε are the same number).
        let eps_root = (LENGTH_EPS as f32).sqrt() as f64;
        Ok(d.sqr()?
            .sum(1)?
            .affine(1.0, LENGTH_EPS)?
            .sqrt()?
            .affine(1.0, -eps_root)?
            .mean_all()?)
    }

    /// `L_edge(V)` for `V  #V by 3`: a scalar tensor.
    pub fn edge(&self, v: &Tensor) -> Result<Tensor> {
        let lengths = edge_lengths(v, &self.from, &self.to)?;
        Ok((lengths - &self.rest_lengths)?.abs()?.mean_all()?)
    }

    /// `Σ_k ‖z_k − z′_k‖² + ‖h_k − h′_k‖²` between a latent and its refinement: a scalar
    /// tensor.
    pub fn regularizer(original: &PoseLatent, refined: &PoseLatent) -> Result<Tensor> {
        let dz = (refined.keypoints() - original.keypoints())?
            .sqr()?
            .sum_all()?;
        let dh = (refined.features() - original.features())?
            .sqr()?
            .sum_all()?;
        Ok((dz + dh)?)
    }

    /// All terms of the decoded `V  #V by 3` of `refined = α(original)`.
    pub fn terms(
        &self,
        v: &Tensor,
        original: &PoseLatent,
        refined: &PoseLatent,
    ) -> Result<LossTerms<Tensor>> {
        let lap = self.laplacian(v)?;
        let edge = self.edge(v)?;
        let reg = Self::regularizer(original, refined)?;
        let w = &self.weights;
        let mut total =
            ((lap.affine(w.lap, 0.0)? + edge.affine(w.edge, 0.0)?)? + reg.affine(w.reg, 0.0)?)?;
        let thick = match &self.thickness {
            Some(term) => {
                let thick = term.penalty(v)?;
                total = (total + thick.affine(w.thick, 0.0)?)?;
                thick
            }
            None => Tensor::zeros((), candle_core::DType::F32, v.device())?,
        };
        Ok(LossTerms {
            lap,
            edge,
            reg,
            thick,
            total,
        })
    }
}

/// `‖V_i − V_j‖` for the edges `(from, to)`: `#E`.
fn edge_lengths(v: &Tensor, from: &Tensor, to: &Tensor) -> candle_core::Result<Tensor> {
    (v.index_select(from, 0)? - v.index_select(to, 0)?)?
        .sqr()?
        .sum(1)?
        .affine(1.0, LENGTH_EPS)?
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::DType;
    use npr_geom::DVec3;
    use npr_geom::primitives::torus;
    use proptest::prelude::*;

    fn template() -> TriMesh {
        torus(12, 6, 0.3, 0.1, 0.05, 7).unwrap()
    }

    fn points(p: &[DVec3]) -> Tensor {
        positions_tensor(p, &Device::Cpu).unwrap()
    }

    fn value(t: &Tensor) -> f64 {
        t.to_dtype(DType::F64).unwrap().to_scalar().unwrap()
    }

    fn latent(k: &[f32], h: &[f32]) -> PoseLatent {
        let dev = &Device::Cpu;
        PoseLatent::new(
            Tensor::from_slice(k, (k.len() / 3, 3), dev).unwrap(),
            Tensor::from_slice(h, (k.len() / 3, h.len() * 3 / k.len()), dev).unwrap(),
            Tensor::zeros(h.len() * 3 / k.len(), DType::F32, dev).unwrap(),
            h.len() * 3 / k.len(),
        )
        .unwrap()
    }

    #[test]
    fn every_term_is_zero_on_the_template() {
        let mesh = template();
        let rest = points(mesh.positions());
        let z = latent(&[0.1, 0.2, 0.3, -0.1, 0.0, 0.4], &[1.0, 2.0, 3.0, 4.0]);
        for weights in [
            LossWeights::default(),
            LossWeights {
                thick: 1.0,
                ..LossWeights::default()
            },
        ] {
            let loss = RefineLoss::new(&mesh, weights, &Device::Cpu).unwrap();
            let t = loss.terms(&rest, &z, &z).unwrap().values().unwrap();
            assert_eq!([t.lap, t.edge, t.reg, t.thick, t.total], [0.0; 5]);
        }
    }

    /// The thickness term enters the total with its weight when on, and is exactly 0 (no pairs
    /// searched for) when off: on a flap whose top sheet is pushed through its bottom one.
    #[test]
    fn the_thickness_term_is_weighed_in_when_on() {
        let mesh = npr_geom::primitives::slab(6, 0.5, 0.02).unwrap();
        let pushed: Vec<DVec3> = mesh
            .positions()
            .iter()
            .map(|p| if p.z > 0.0 { *p - DVec3::Z * 0.03 } else { *p })
            .collect();
        let v = points(&pushed);
        let z = latent(&[0.1, 0.2, 0.3], &[1.0, 2.0]);
        let terms = |thick: f64| {
            let weights = LossWeights {
                thick,
                ..LossWeights::default()
            };
            let loss = RefineLoss::new(&mesh, weights, &Device::Cpu).unwrap();
            loss.terms(&v, &z, &z).unwrap().values().unwrap()
        };
        let (off, on) = (terms(0.0), terms(2.0));
        assert_eq!(off.thick, 0.0);
        assert_eq!(off.total, off.lap + off.edge);
        assert!(on.thick > 0.0, "{on:?}");
        assert_eq!((on.lap, on.edge), (off.lap, off.edge));
        assert!((on.total - (off.total + 2.0 * on.thick)).abs() <= 1e-6 * on.total);
    }

    #[test]
    fn the_regularizer_is_the_squared_distance_of_the_latents() {
        let a = latent(&[0.0; 6], &[0.0; 4]);
        let b = latent(&[0.0, 0.0, 1.0, 0.0, 2.0, 0.0], &[0.0, 0.5, 0.0, 0.0]);
        // 1 + 4 (keypoints) + 0.25 (features).
        assert!((value(&RefineLoss::regularizer(&a, &b).unwrap()) - 5.25).abs() < 1e-6);
    }

    /// Growing the template uniformly by s > 1: both terms are proportional to s − 1 (the edge
    /// term is the mean edge length times s − 1); a translation costs (almost) nothing.
    #[test]
    fn scaling_and_translation() {
        let mesh = template();
        let loss = RefineLoss::new(&mesh, LossWeights::default(), &Device::Cpu).unwrap();
        let moved = |f: &dyn Fn(DVec3) -> DVec3| {
            let p: Vec<DVec3> = mesh.positions().iter().map(|&p| f(p)).collect();
            let v = points(&p);
            (
                value(&loss.laplacian(&v).unwrap()),
                value(&loss.edge(&v).unwrap()),
            )
        };
        let (lap1, edge1) = moved(&|p| p * 1.01);
        let (lap2, edge2) = moved(&|p| p * 1.02);
        assert!(
            edge2 > 1.9 * edge1 && edge2 < 2.1 * edge1,
            "{edge1} {edge2}"
        );
        assert!(lap2 > 1.9 * lap1 && lap2 < 2.1 * lap1, "{lap1} {lap2}");
        let (lap_t, edge_t) = moved(&|p| p + DVec3::new(0.01, -0.02, 0.03));
        assert!(
            lap_t < 1e-2 * lap1 && edge_t < 1e-2 * edge1,
            "{lap_t} {edge_t}"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        /// Any non-rigid perturbation of a vertex raises both geometric terms from zero, and
        /// raising its amplitude raises them further.
        #[test]
        fn a_perturbed_mesh_costs_more(
            vertex in 0usize..72,
            dir in prop::array::uniform3(-1.0f64..1.0),
            amplitude in 2e-3f64..2e-2,
        ) {
            let d = DVec3::from_array(dir);
            prop_assume!(d.length() > 0.1);
            let mesh = template();
            let loss = RefineLoss::new(&mesh, LossWeights::default(), &Device::Cpu).unwrap();
            let terms = |a: f64| {
                let mut p = mesh.positions().to_vec();
                p[vertex] += d.normalize() * a;
                let v = points(&p);
                (value(&loss.laplacian(&v).unwrap()), value(&loss.edge(&v).unwrap()))
            };
            let (lap, edge) = terms(amplitude);
            let (lap2, edge2) = terms(2.0 * amplitude);
            prop_assert!(lap > 0.0 && edge > 0.0);
            prop_assert!(lap2 > lap && edge2 > edge);
        }
    }
}
