//! From an [`Image`] to the network's input, and the training augmentation.

use candle_core::{Device, Tensor};
use npr_render::Image;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::{Result, VisionError};

/// How a render becomes an input plane set: alpha dropped (renders are opaque on a plain
/// background), each axis resized to `size` by area averaging (every output pixel is the mean of
/// the source pixels its footprint covers, fractional coverage weighted; a non-square image is
/// stretched), RGB scaled to `[0, 1]`, then `(v − mean[c]) / std[c]` per channel.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Preprocessing {
    /// Side S of the network input.
    pub size: usize,
    /// Per-channel mean subtracted after scaling to `[0, 1]`.
    pub mean: [f32; 3],
    /// Per-channel standard deviation divided by.
    pub std: [f32; 3],
}

impl Preprocessing {
    /// ImageNet's channel statistics (torchvision's) at side `size`: fixed, so the
    /// normalization does not depend on the training set.
    pub fn new(size: usize) -> Self {
        Self {
            size,
            mean: [0.485, 0.456, 0.406],
            std: [0.229, 0.224, 0.225],
        }
    }

    /// `3 by S by S` values in `[0, 1]`, channel-major: the image resized, not yet normalized.
    pub fn resize(&self, image: &Image) -> Vec<f32> {
        let s = self.size;
        let cols = footprints(image.width(), s);
        let rows = footprints(image.height(), s);
        let rgba = image.as_rgba();
        let mut out = vec![0f32; 3 * s * s];
        let mut row = vec![[0f32; 3]; image.width()];
        for (y, taps_y) in rows.iter().enumerate() {
            row.iter_mut().for_each(|p| *p = [0.0; 3]);
            for &(sy, wy) in taps_y {
                let line = &rgba[4 * sy * image.width()..4 * (sy + 1) * image.width()];
                for (acc, px) in row.iter_mut().zip(line.chunks_exact(4)) {
                    for c in 0..3 {
                        acc[c] += wy * f32::from(px[c]);
                    }
                }
            }
            for (x, taps_x) in cols.iter().enumerate() {
                let mut v = [0f32; 3];
                for &(sx, wx) in taps_x {
                    for c in 0..3 {
                        v[c] += wx * row[sx][c];
                    }
                }
                for (c, value) in v.iter().enumerate() {
                    out[(c * s + y) * s + x] = value / 255.0;
                }
            }
        }
        out
    }

    /// Normalizes resized planes (`N · 3 · S · S` values in `[0, 1]`, as [`Self::resize`]
    /// gives, images after one another) into `N by 3 by S by S`.
    pub fn planes_to_tensor(&self, planes: Vec<f32>, device: &Device) -> Result<Tensor> {
        let plane = self.size * self.size;
        let n = planes.len() / (3 * plane);
        let mut planes = planes;
        for (i, chunk) in planes.chunks_exact_mut(plane).enumerate() {
            let (m, sd) = (self.mean[i % 3], self.std[i % 3]);
            chunk.iter_mut().for_each(|v| *v = (*v - m) / sd);
        }
        Tensor::from_vec(planes, (n, 3, self.size, self.size), device).map_err(|source| {
            VisionError::Candle {
                context: format!("making the input batch of {n} images"),
                source,
            }
        })
    }

    /// `images` → `N by 3 by S by S`, ready for the network.
    pub fn tensor(&self, images: &[Image], device: &Device) -> Result<Tensor> {
        let planes = images.iter().flat_map(|i| self.resize(i)).collect();
        self.planes_to_tensor(planes, device)
    }
}

/// For each of the `to` output pixels along an axis of `from` pixels, the source pixels its
/// footprint `[i·from/to, (i+1)·from/to)` covers and their weights (summing to 1).
fn footprints(from: usize, to: usize) -> Vec<Vec<(usize, f32)>> {
    let scale = from as f64 / to as f64;
    (0..to)
        .map(|i| {
            let (lo, hi) = (i as f64 * scale, (i + 1) as f64 * scale);
            let first = lo.floor() as usize;
            let last = (hi.ceil() as usize).min(from);
            (first..last)
                .map(|j| {
                    let cover = (hi.min(j as f64 + 1.0) - lo.max(j as f64)) / scale;
                    (j, cover as f32)
                })
                .filter(|&(_, w)| w > 0.0)
                .collect()
        })
        .collect()
}

/// The random geometric augmentation of training images: a scale about the centre, a
/// translation and a horizontal mirror, applied to the resized planes with bilinear sampling,
/// edges extended (renders have the plain background all round the subject). No colour jitter:
/// the renders of one protocol share their shading.
///
/// Mirroring keeps the identity (body proportions are left-right symmetric) and doubles the
/// views; small shifts and scales make the classifier rely on shape rather than the exact
/// framing of the renderer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Augmentation {
    /// Largest shift along each axis, as a fraction of the side (uniform in `±max_shift`).
    pub max_shift: f32,
    /// Largest relative change of scale (uniform in `1 ± max_scale`).
    pub max_scale: f32,
    /// Mirror left-right with probability 1/2.
    pub flip: bool,
}

impl Default for Augmentation {
    /// Shifts up to 1/16 of the side (4 px at 64), scales within ±10 %, mirroring on.
    fn default() -> Self {
        Self {
            max_shift: 0.0625,
            max_scale: 0.1,
            flip: true,
        }
    }
}

impl Augmentation {
    /// No augmentation: the planes go through unchanged.
    pub fn none() -> Self {
        Self {
            max_shift: 0.0,
            max_scale: 0.0,
            flip: false,
        }
    }

    /// Writes into `out` the planes `src` (`3 by S by S`) transformed by parameters drawn from
    /// `rng` (always 4 draws, so the stream does not depend on the settings).
    pub(crate) fn apply(&self, src: &[f32], size: usize, rng: &mut impl Rng, out: &mut [f32]) {
        let draw =
            |rng: &mut dyn rand::RngCore, bound: f32| rng.random_range(-1.0f32..=1.0) * bound;
        let scale = 1.0 + draw(rng, self.max_scale);
        let shift_x = draw(rng, self.max_shift) * size as f32;
        let shift_y = draw(rng, self.max_shift) * size as f32;
        let mirror = rng.random_bool(0.5) && self.flip;
        if scale == 1.0 && shift_x == 0.0 && shift_y == 0.0 && !mirror {
            out.copy_from_slice(src);
            return;
        }
        let centre = (size as f32 - 1.0) / 2.0;
        let last = size as f32 - 1.0;
        let plane = size * size;
        for y in 0..size {
            let sy = ((y as f32 - centre - shift_y) / scale + centre).clamp(0.0, last);
            let (y0, fy) = (sy.floor() as usize, sy.fract());
            let y1 = (y0 + 1).min(size - 1);
            for x in 0..size {
                let xm = if mirror { last - x as f32 } else { x as f32 };
                let sx = ((xm - centre - shift_x) / scale + centre).clamp(0.0, last);
                let (x0, fx) = (sx.floor() as usize, sx.fract());
                let x1 = (x0 + 1).min(size - 1);
                for c in 0..3 {
                    let p = &src[c * plane..(c + 1) * plane];
                    let top = p[y0 * size + x0] * (1.0 - fx) + p[y0 * size + x1] * fx;
                    let bottom = p[y1 * size + x0] * (1.0 - fx) + p[y1 * size + x1] * fx;
                    out[c * plane + y * size + x] = top * (1.0 - fy) + bottom * fy;
                }
            }
        }
    }
}
