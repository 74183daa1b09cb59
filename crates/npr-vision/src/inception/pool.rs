//! The three poolings of the FID Inception-v3.

use candle_core::{Module, Result, Tensor};

/// A 3×3 pooling of the port.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Pool {
    /// Max, stride 2, no padding: halves the size (`(H − 3) / 2 + 1`). Stem and reductions.
    MaxStride2,
    /// Average, stride 1, padding 1 with `count_include_pad = False`: the mean over the window
    /// cells inside the image (4 at a corner, 6 on an edge, 9 inside). Branches of A, C, `mixed_9`.
    AvgSame,
    /// Max, stride 1, padding 1 (−∞ padding). Pooling branch of `mixed_10`: the TensorFlow FID
    /// graph has a max pool there where other Inception-v3s average, and FID values depend on it.
    MaxSame,
}

impl Module for Pool {
    /// `x  N by C by H by W` → `N by C by H' by W'`.
    fn forward(&self, x: &Tensor) -> Result<Tensor> {
        match self {
            Self::MaxStride2 => x.max_pool2d_with_stride(3, 2),
            Self::AvgSame => {
                let (_, _, h, w) = x.dims4()?;
                let sum_over_9 = x
                    .pad_with_zeros(2, 1, 1)?
                    .pad_with_zeros(3, 1, 1)?
                    .avg_pool2d_with_stride(3, 1)?;
                // Window cells inside the image along one axis of size n, at position i.
                let inside = |i: usize, n: usize| (i + 1).min(n - 1) + 1 - i.saturating_sub(1);
                let factor: Vec<f32> = (0..h)
                    .flat_map(|i| (0..w).map(move |j| 9.0 / (inside(i, h) * inside(j, w)) as f32))
                    .collect();
                sum_over_9.broadcast_mul(&Tensor::from_vec(factor, (1, 1, h, w), x.device())?)
            }
            // Replicating the border is exact for a 3×3 max with padding 1: the replicated value
            // is already in every window that reaches past the border.
            Self::MaxSame => x
                .pad_with_same(2, 1, 1)?
                .pad_with_same(3, 1, 1)?
                .max_pool2d_with_stride(3, 1),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use candle_core::Device;

    fn grid(h: usize, w: usize) -> Result<Tensor> {
        let v: Vec<f32> = (0..h * w).map(|i| ((i * 7) % 11) as f32 - 5.0).collect();
        Tensor::from_vec(v, (1, 1, h, w), &Device::Cpu)
    }

    /// The pooling computed cell by cell from its definition.
    fn naive(x: &[f32], h: usize, w: usize, max: bool) -> Vec<f32> {
        let mut out = Vec::new();
        for i in 0..h as isize {
            for j in 0..w as isize {
                let cells: Vec<f32> = (i - 1..=i + 1)
                    .flat_map(|a| (j - 1..=j + 1).map(move |b| (a, b)))
                    .filter(|&(a, b)| a >= 0 && b >= 0 && a < h as isize && b < w as isize)
                    .map(|(a, b)| x[a as usize * w + b as usize])
                    .collect();
                out.push(if max {
                    cells.iter().copied().fold(f32::NEG_INFINITY, f32::max)
                } else {
                    cells.iter().sum::<f32>() / cells.len() as f32
                });
            }
        }
        out
    }

    #[test]
    fn same_poolings_match_their_definition() -> Result<()> {
        let (h, w) = (5, 4);
        let x = grid(h, w)?;
        let host = x.flatten_all()?.to_vec1::<f32>()?;
        for (pool, max) in [(Pool::AvgSame, false), (Pool::MaxSame, true)] {
            let got = pool.forward(&x)?.flatten_all()?.to_vec1::<f32>()?;
            let want = naive(&host, h, w, max);
            for (g, e) in got.iter().zip(&want) {
                assert!((g - e).abs() < 1e-5, "{pool:?}: {got:?} vs {want:?}");
            }
        }
        Ok(())
    }

    #[test]
    fn stride_2_halves() -> Result<()> {
        assert_eq!(
            Pool::MaxStride2.forward(&grid(35, 35)?)?.dims(),
            &[1, 1, 17, 17]
        );
        assert_eq!(
            Pool::MaxStride2.forward(&grid(147, 147)?)?.dims(),
            &[1, 1, 73, 73]
        );
        Ok(())
    }
}
