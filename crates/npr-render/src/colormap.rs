//! Scalars to colours: a viridis ramp for per-vertex error heat maps, and a plain colour bar.
//!
//! Viridis is perceptually uniform and stays readable in greyscale and for colour-blind readers,
//! which matters for error maps compared side by side.

use crate::{Image, Rgb};

/// Viridis sampled at ten evenly spaced points of `[0, 1]` (matplotlib's values, sRGB); linear
/// interpolation between them is within a few units of the full 256-entry table.
const VIRIDIS: [Rgb; 10] = [
    [0x44, 0x01, 0x54],
    [0x48, 0x28, 0x78],
    [0x3e, 0x49, 0x89],
    [0x31, 0x68, 0x8e],
    [0x26, 0x82, 0x8e],
    [0x1f, 0x9e, 0x89],
    [0x35, 0xb7, 0x79],
    [0x6e, 0xce, 0x58],
    [0xb5, 0xde, 0x2b],
    [0xfd, 0xe7, 0x25],
];

/// The viridis colour of `t`, clamped to `[0, 1]` (NaN maps to 0, the dark end).
pub fn viridis(t: f64) -> Rgb {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    std::array::from_fn(|c| (a[c] as f64 + f * (b[c] as f64 - a[c] as f64)).round() as u8)
}

/// The smallest and largest finite value of `values`, `None` when there is none.
pub fn finite_range(values: &[f64]) -> Option<(f64, f64)> {
    values
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
        })
}

/// Maps each value to viridis, `range.0` to the dark end and `range.1` to the bright end.
///
/// `range` defaults to [`finite_range`] of `values`; a range of zero width maps everything to the
/// middle of the ramp. Non-finite values get the dark end. Output: one colour per value.
pub fn colormap(values: &[f64], range: Option<(f64, f64)>) -> Vec<Rgb> {
    let (lo, hi) = range.or_else(|| finite_range(values)).unwrap_or((0.0, 1.0));
    let width = hi - lo;
    values
        .iter()
        .map(|&v| match v.is_finite() {
            false => viridis(0.0),
            true if width > 0.0 => viridis((v - lo) / width),
            true => viridis(0.5),
        })
        .collect()
}

/// A horizontal colour bar, `height by width`, the dark end on the left.
pub fn colorbar(width: usize, height: usize) -> crate::Result<Image> {
    let mut image = Image::filled(width, height, [0, 0, 0, 255])?;
    for x in 0..width {
        let [r, g, b] = viridis(x as f64 / (width.max(2) - 1) as f64);
        image.fill_rect(x, 0, 1, height, [r, g, b, 255]);
    }
    Ok(image)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_and_clamping() {
        assert_eq!(viridis(0.0), VIRIDIS[0]);
        assert_eq!(viridis(1.0), VIRIDIS[9]);
        assert_eq!(viridis(-3.0), VIRIDIS[0]);
        assert_eq!(viridis(f64::NAN), VIRIDIS[0]);
        let c = colormap(&[2.0, 4.0, 3.0, f64::INFINITY], None);
        assert_eq!(c[0], VIRIDIS[0]);
        assert_eq!(c[1], VIRIDIS[9]);
        assert_eq!(c[3], VIRIDIS[0]);
        assert_eq!(colormap(&[1.0, 1.0], None)[0], viridis(0.5));
    }

    #[test]
    fn ramp_brightens_monotonically() {
        let luma = |c: Rgb| 0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64;
        let mut last = -1.0;
        for i in 0..=100 {
            let l = luma(viridis(i as f64 / 100.0));
            assert!(l >= last - 0.5, "step {i}: {l} < {last}");
            last = l;
        }
    }
}
