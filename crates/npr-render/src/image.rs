//! The RGBA8 image type that every renderer writes into.

use crate::{RenderError, Result};

/// An 8-bit RGBA colour, not premultiplied.
pub type Rgba = [u8; 4];

/// An 8-bit RGB colour.
pub type Rgb = [u8; 3];

/// An RGBA8 image: `H by W` pixels, row-major from the top-left, 4 bytes per pixel.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl Image {
    /// A `height by width` image filled with `color`.
    ///
    /// Fails when either side is 0 or the byte count overflows.
    pub fn filled(width: usize, height: usize, color: Rgba) -> Result<Self> {
        let bytes = check_size(width, height)?;
        Ok(Self {
            width,
            height,
            data: color.iter().copied().cycle().take(bytes).collect(),
        })
    }

    /// Wraps `H by W` RGBA8 bytes; fails unless `data.len() == 4 · width · height`.
    pub fn from_rgba(width: usize, height: usize, data: Vec<u8>) -> Result<Self> {
        let bytes = check_size(width, height)?;
        if data.len() != bytes {
            return Err(RenderError::InvalidArgument {
                name: "data",
                message: format!(
                    "{} bytes for a {width}×{height} RGBA image, which needs {bytes}",
                    data.len()
                ),
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width `W` in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height `H` in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// `H by W by 4` bytes, row-major.
    pub fn as_rgba(&self) -> &[u8] {
        &self.data
    }

    /// Mutable `H by W by 4` bytes, row-major.
    pub fn as_rgba_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// The pixel at column `x`, row `y`; panics outside the image.
    pub fn pixel(&self, x: usize, y: usize) -> Rgba {
        assert!(
            x < self.width && y < self.height,
            "pixel ({x}, {y}) outside the image"
        );
        let i = 4 * (y * self.width + x);
        [
            self.data[i],
            self.data[i + 1],
            self.data[i + 2],
            self.data[i + 3],
        ]
    }

    /// Sets the pixel at column `x`, row `y`; coordinates outside the image are ignored, so
    /// text and bars can be drawn partly off an edge.
    pub fn set_pixel(&mut self, x: usize, y: usize, color: Rgba) {
        if x < self.width && y < self.height {
            let i = 4 * (y * self.width + x);
            self.data[i..i + 4].copy_from_slice(&color);
        }
    }

    /// Fills the rectangle of `w by h` pixels at `(x, y)`, clipped to the image.
    pub fn fill_rect(&mut self, x: usize, y: usize, w: usize, h: usize, color: Rgba) {
        for row in y..(y + h).min(self.height) {
            for col in x..(x + w).min(self.width) {
                self.set_pixel(col, row, color);
            }
        }
    }

    /// Copies `src` with its top-left corner at `(x, y)`, clipped to this image.
    pub fn blit(&mut self, src: &Image, x: usize, y: usize) {
        let w = src.width.min(self.width.saturating_sub(x));
        for row in 0..src.height.min(self.height.saturating_sub(y)) {
            let from = 4 * row * src.width;
            let to = 4 * ((y + row) * self.width + x);
            self.data[to..to + 4 * w].copy_from_slice(&src.data[from..from + 4 * w]);
        }
    }

    /// Number of pixels that differ from `background`, the silhouette area in pixels when the
    /// image is a single render.
    pub fn count_not(&self, background: Rgba) -> usize {
        self.data
            .chunks_exact(4)
            .filter(|p| *p != background)
            .count()
    }
}

/// The byte count of a `height by width` RGBA8 image, or why it cannot exist.
fn check_size(width: usize, height: usize) -> Result<usize> {
    if width == 0 || height == 0 {
        return Err(RenderError::InvalidArgument {
            name: "image size",
            message: format!("{width}×{height}; both sides must be at least 1 pixel"),
        });
    }
    width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(4))
        .ok_or_else(|| RenderError::InvalidArgument {
            name: "image size",
            message: format!("{width}×{height} pixels do not fit in memory"),
        })
}
