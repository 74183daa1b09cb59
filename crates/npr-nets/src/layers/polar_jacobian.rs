//! h's nine outputs per face read as a rotation times a squared symmetric stretch, so that no
//! predicted Jacobian is a reflection.
//!
//! Input:
//! - `O  #Q by 9`: per query `(ω₀, ω₁, ω₂, s₀, …, s₅)`, a rotation vector and the six entries of
//!   a symmetric matrix `S = [[s₀ s₃ s₄] [s₃ s₁ s₅] [s₄ s₅ s₂]]`
//!
//! Output:
//! - `J  #Q by 3 by 3` row-major (npr-geom's layout): `J = R(ω) · M²` with `M = I + ½ S` and
//!   `R(ω) = exp([ω]×) = I + a [ω]× + b [ω]×²` (Rodrigues), `θ = ‖ω‖`, `a = sin θ / θ`,
//!   `b = ½ (sin(θ/2) / (θ/2))²` (the half-angle form of `(1 − cos θ)/θ²`, free of cancellation
//!   near `θ = 0`).
//!
//! `det J = det(M)² ≥ 0` for every output, and `O = 0` gives `J = I` (h's zero-initialized last
//! layer starts from the template, as the free form `I + O` does). `M²` is symmetric positive
//! semi-definite, so `R · M²` is a polar decomposition: every Jacobian of positive determinant
//! is reachable, no mirrored one is. The free form lets h output a reflection, which is what
//! the body's out-of-distribution forearms came out as (docs/results.md, "Pose coverage").
//!
//! On f32 CPU tensors this is one custom op: the forward in f64 per face, the backward by
//! forward-mode differentiation (nine tangents per face), both parallel over faces and
//! independent of the thread count. Elsewhere it runs as candle's composite ops.

use std::ops::{Add, Div, Mul, Sub};

use candle_core::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

use super::host;

/// `J  #Q by 3 by 3` from `O  #Q by 9` (see the module documentation).
pub fn polar_jacobians(o: &Tensor) -> Result<Tensor> {
    let q = o.dims2()?.0;
    if o.dim(1)? != 9 {
        candle_core::bail!(
            "polar_jacobians: expected #Q by 9 outputs, got {:?}",
            o.dims()
        );
    }
    if host::fused(o) {
        o.contiguous()?
            .apply_op1(PolarJacobians)?
            .reshape((q, 3, 3))
    } else {
        composite(o)
    }
}

/// The same map in candle's differentiable ops (other devices and dtypes; the reference the
/// custom op is tested against).
pub(crate) fn composite(o: &Tensor) -> Result<Tensor> {
    let q = o.dims2()?.0;
    let c = |i: usize| o.narrow(1, i, 1);
    let (wx, wy, wz) = (c(0)?, c(1)?, c(2)?);
    let zero = wx.zeros_like()?;
    let k = Tensor::cat(
        &[
            &zero,
            &wz.neg()?,
            &wy,
            &wz,
            &zero,
            &wx.neg()?,
            &wy.neg()?,
            &wx,
            &zero,
        ],
        1,
    )?
    .reshape((q, 3, 3))?;
    let theta = (wx.sqr()? + wy.sqr()? + wz.sqr()?)?
        .affine(1.0, TINY_ANGLE_SQ as f64)?
        .sqrt()?;
    let a = (theta.sin()? / &theta)?.reshape((q, 1, 1))?;
    let half = theta.affine(0.5, 0.0)?;
    let b = (half.sin()? / &half)?
        .sqr()?
        .affine(0.5, 0.0)?
        .reshape((q, 1, 1))?;
    let eye = Tensor::eye(3, o.dtype(), o.device())?
        .reshape((1, 3, 3))?
        .broadcast_as((q, 3, 3))?;
    let r = ((&eye + k.broadcast_mul(&a)?)? + k.matmul(&k)?.broadcast_mul(&b)?)?;
    let s = Tensor::cat(
        &[
            &c(3)?,
            &c(6)?,
            &c(7)?,
            &c(6)?,
            &c(4)?,
            &c(8)?,
            &c(7)?,
            &c(8)?,
            &c(5)?,
        ],
        1,
    )?
    .reshape((q, 3, 3))?;
    let m = (&eye + s.affine(0.5, 0.0)?)?;
    r.matmul(&m.matmul(&m)?)
}

/// Added to `θ²` before the square root, so `θ` and its derivative stay finite at `ω = 0`
/// (where the derivative of `θ` is then exactly 0 and `R`'s is that of `[ω]×`).
const TINY_ANGLE_SQ: f32 = 1e-24;

struct PolarJacobians;

impl CustomOp1 for PolarJacobians {
    fn name(&self) -> &'static str {
        "polar-jacobians"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let o = host::values(s, l, "polar Jacobian input")?;
        let j: Vec<f32> = o
            .par_chunks_exact(9)
            .with_min_len(256)
            .flat_map_iter(|x| polar(std::array::from_fn::<f64, 9, _>(|i| x[i] as f64)))
            .map(|v| v as f32)
            .collect();
        Ok((CpuStorage::F32(j), l.shape().clone()))
    }

    fn bwd(&self, o: &Tensor, _: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let o = o.contiguous()?;
        let grad = grad.contiguous()?;
        let g = host::with_values(&o, "polar Jacobian input", |o| {
            host::with_values(&grad, "polar Jacobian gradient", |g| {
                o.par_chunks_exact(9)
                    .zip(g.par_chunks_exact(9))
                    .with_min_len(256)
                    .flat_map_iter(|(x, g)| {
                        let y = polar(std::array::from_fn(|i| Dual::seed(x[i] as f64, i)));
                        (0..9).map(move |i| {
                            y.iter()
                                .zip(g)
                                .map(|(y, &g)| y.d[i] * g as f64)
                                .sum::<f64>() as f32
                        })
                    })
                    .collect::<Vec<f32>>()
            })
        })??;
        Ok(Some(host::tensor(g, o.shape())?))
    }
}

/// What [`polar`] needs of a number: f64 for the forward pass, [`Dual`] for the backward.
trait Scalar:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Div<Output = Self>
{
    fn constant(v: f64) -> Self;
    fn sin(self) -> Self;
    fn sqrt(self) -> Self;
}

impl Scalar for f64 {
    fn constant(v: f64) -> Self {
        v
    }
    fn sin(self) -> Self {
        f64::sin(self)
    }
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
}

/// A value and its derivatives along the nine inputs of one face.
#[derive(Clone, Copy)]
struct Dual {
    v: f64,
    d: [f64; 9],
}

impl Dual {
    /// Input `i` of a face: value `v`, derivative 1 along itself.
    fn seed(v: f64, i: usize) -> Self {
        let mut d = [0.0; 9];
        d[i] = 1.0;
        Self { v, d }
    }

    fn chain(self, v: f64, slope: f64) -> Self {
        Self {
            v,
            d: self.d.map(|d| d * slope),
        }
    }
}

impl Add for Dual {
    type Output = Self;
    fn add(self, o: Self) -> Self {
        Self {
            v: self.v + o.v,
            d: std::array::from_fn(|i| self.d[i] + o.d[i]),
        }
    }
}

impl Sub for Dual {
    type Output = Self;
    fn sub(self, o: Self) -> Self {
        Self {
            v: self.v - o.v,
            d: std::array::from_fn(|i| self.d[i] - o.d[i]),
        }
    }
}

impl Mul for Dual {
    type Output = Self;
    // The product rule adds.
    #[allow(clippy::suspicious_arithmetic_impl)]
    fn mul(self, o: Self) -> Self {
        Self {
            v: self.v * o.v,
            d: std::array::from_fn(|i| self.d[i] * o.v + self.v * o.d[i]),
        }
    }
}

impl Div for Dual {
    type Output = Self;
    // The quotient rule subtracts and multiplies.
    #[allow(clippy::suspicious_arithmetic_impl)]
    fn div(self, o: Self) -> Self {
        let inv = 1.0 / o.v;
        Self {
            v: self.v * inv,
            d: std::array::from_fn(|i| (self.d[i] - self.v * inv * o.d[i]) * inv),
        }
    }
}

impl Scalar for Dual {
    fn constant(v: f64) -> Self {
        Self { v, d: [0.0; 9] }
    }
    fn sin(self) -> Self {
        self.chain(self.v.sin(), self.v.cos())
    }
    fn sqrt(self) -> Self {
        let r = self.v.sqrt();
        self.chain(r, 0.5 / r)
    }
}

/// One face: `(ω, s)` → `R(ω) · (I + ½ S)²`, row-major.
fn polar<T: Scalar>(x: [T; 9]) -> [T; 9] {
    let c = T::constant;
    let [wx, wy, wz, s0, s1, s2, s3, s4, s5] = x;
    let theta = (wx * wx + wy * wy + wz * wz + c(TINY_ANGLE_SQ as f64)).sqrt();
    let a = theta.sin() / theta;
    let half = theta * c(0.5);
    let sinc_half = half.sin() / half;
    let b = c(0.5) * sinc_half * sinc_half;
    let zero = c(0.0);
    let k = [
        [zero, zero - wz, wy],
        [wz, zero, zero - wx],
        [zero - wy, wx, zero],
    ];
    let k2 = matmul(&k, &k);
    let eye = |r: usize, col: usize| c(if r == col { 1.0 } else { 0.0 });
    let rot: [[T; 3]; 3] = std::array::from_fn(|r| {
        std::array::from_fn(|col| eye(r, col) + a * k[r][col] + b * k2[r][col])
    });
    let half_s = |v: T| c(0.5) * v;
    let m = [
        [c(1.0) + half_s(s0), half_s(s3), half_s(s4)],
        [half_s(s3), c(1.0) + half_s(s1), half_s(s5)],
        [half_s(s4), half_s(s5), c(1.0) + half_s(s2)],
    ];
    let j = matmul(&rot, &matmul(&m, &m));
    std::array::from_fn(|i| j[i / 3][i % 3])
}

fn matmul<T: Scalar>(a: &[[T; 3]; 3], b: &[[T; 3]; 3]) -> [[T; 3]; 3] {
    std::array::from_fn(|r| {
        std::array::from_fn(|col| a[r][0] * b[0][col] + a[r][1] * b[1][col] + a[r][2] * b[2][col])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::{Device, Var};

    fn det(j: &[f64]) -> f64 {
        j[0] * (j[4] * j[8] - j[5] * j[7]) - j[1] * (j[3] * j[8] - j[5] * j[6])
            + j[2] * (j[3] * j[7] - j[4] * j[6])
    }

    fn random(n: usize, scale: f64, seed: u64) -> Vec<f32> {
        // A small deterministic generator: the test needs spread, not statistics.
        let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..n * 9)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 2.0 * scale) as f32
            })
            .collect()
    }

    #[test]
    fn zero_is_the_identity_and_no_output_is_a_reflection() {
        assert_eq!(
            polar([0.0; 9]),
            [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        );
        for x in random(2000, 4.0, 3).chunks_exact(9) {
            let j = polar(std::array::from_fn(|i| x[i] as f64));
            assert!(det(&j) >= -1e-12, "{x:?} → det {}", det(&j));
        }
    }

    #[test]
    fn a_rotation_vector_alone_gives_that_rotation() {
        let norm = (0.2f64 * 0.2 + 0.7 * 0.7 + 0.4 * 0.4).sqrt();
        let axis = [0.2 / norm, -0.7 / norm, 0.4 / norm];
        for angle in [1e-9, 0.3, 2.0, 3.1] {
            let j = polar([
                axis[0] * angle,
                axis[1] * angle,
                axis[2] * angle,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            ]);
            // R = cos θ I + sin θ [a]× + (1 − cos θ) a aᵀ.
            let (cos, sin) = (angle.cos(), angle.sin());
            let cross = [
                [0.0, -axis[2], axis[1]],
                [axis[2], 0.0, -axis[0]],
                [-axis[1], axis[0], 0.0],
            ];
            for r in 0..3 {
                for c in 0..3 {
                    let eye = if r == c { cos } else { 0.0 };
                    let expected = eye + sin * cross[r][c] + (1.0 - cos) * axis[r] * axis[c];
                    assert!((j[3 * r + c] - expected).abs() < 1e-12, "{angle}");
                }
            }
            assert!((det(&j) - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn the_op_matches_the_composite_graph_forward_and_backward() {
        let n = 300;
        let x = random(n, 2.0, 9);
        let g = random(n, 1.0, 10);
        let var = Var::from_vec(x, (n, 9), &Device::Cpu).unwrap();
        let upstream = Tensor::from_vec(g, (n, 3, 3), &Device::Cpu).unwrap();
        let grads = |j: Tensor| {
            let loss = (j.clone() * &upstream).unwrap().sum_all().unwrap();
            let g = loss.backward().unwrap();
            (
                j.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                g.get(var.as_tensor())
                    .unwrap()
                    .flatten_all()
                    .unwrap()
                    .to_vec1::<f32>()
                    .unwrap(),
            )
        };
        let (fused_j, fused_g) = grads(polar_jacobians(var.as_tensor()).unwrap());
        let (comp_j, comp_g) = grads(composite(var.as_tensor()).unwrap());
        for (a, b) in fused_j.iter().zip(&comp_j) {
            assert!((a - b).abs() < 1e-4 * (1.0 + b.abs()), "{a} {b}");
        }
        for (a, b) in fused_g.iter().zip(&comp_g) {
            assert!((a - b).abs() < 1e-3 * (1.0 + b.abs()), "{a} {b}");
        }
    }

    #[test]
    fn the_backward_matches_finite_differences() {
        let mut x = random(40, 1.5, 21);
        x[..9].fill(0.0); // the start of training: h's last layer is zero
        let g = random(40, 1.0, 22);
        for (x, g) in x.chunks_exact(9).zip(g.chunks_exact(9)) {
            let x: [f64; 9] = std::array::from_fn(|i| x[i] as f64);
            let y = polar(std::array::from_fn(|i| Dual::seed(x[i], i)));
            for i in 0..9 {
                let h = 1e-6;
                let (mut up, mut down) = (x, x);
                up[i] += h;
                down[i] -= h;
                let (yu, yd) = (polar(up), polar(down));
                let numeric: f64 = (0..9)
                    .map(|j| (yu[j] - yd[j]) / (2.0 * h) * g[j] as f64)
                    .sum();
                let analytic: f64 = (0..9).map(|j| y[j].d[i] * g[j] as f64).sum();
                assert!(
                    (numeric - analytic).abs() < 1e-6 * (1.0 + analytic.abs()),
                    "{i}"
                );
            }
        }
    }
}
