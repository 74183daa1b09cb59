//! PNG writing and reading of [`Image`]s.
//!
//! Writing is deterministic: no timestamps or other ancillary chunks, fixed compression settings,
//! so the same image always gives the same bytes.

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::Path;

use crate::{Image, RenderError, Result};

/// Writes `image` as an 8-bit RGBA PNG, creating or truncating `path`.
pub fn write_png(path: impl AsRef<Path>, image: &Image) -> Result<()> {
    let path = path.as_ref();
    let io = |source| RenderError::Io {
        path: path.to_path_buf(),
        source,
    };
    let encode = |source| RenderError::Encode {
        path: path.to_path_buf(),
        source,
    };
    let file = File::create(path).map_err(io)?;
    let (w, h) = (dims(image.width(), path)?, dims(image.height(), path)?);
    let mut encoder = png::Encoder::new(BufWriter::new(file), w, h);
    encoder.set_color(png::ColorType::Rgba);
    encoder.set_depth(png::BitDepth::Eight);
    // Renders are mostly flat background, where the better ratio is worth the small extra time.
    encoder.set_compression(png::Compression::High);
    let mut writer = encoder.write_header().map_err(encode)?;
    writer.write_image_data(image.as_rgba()).map_err(encode)?;
    writer.finish().map_err(encode)
}

/// The most pixels [`read_png`] decodes (2²⁵, 128 MiB as RGBA8): far above any render or
/// picture grid of npr, far below what a damaged header can claim.
pub const MAX_PIXELS: u64 = 1 << 25;

/// Reads an 8-bit RGB or RGBA PNG (RGB gets an opaque alpha), `H by W` RGBA8; fails with
/// [`RenderError::UnsupportedPng`] for other formats and [`RenderError::PngTooLarge`] for
/// images over [`MAX_PIXELS`].
pub fn read_png(path: impl AsRef<Path>) -> Result<Image> {
    let path = path.as_ref();
    let decode = |source| RenderError::Decode {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(|source| RenderError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut reader = png::Decoder::new(BufReader::new(file))
        .read_info()
        .map_err(decode)?;
    let unsupported = |detail: String| RenderError::UnsupportedPng {
        path: path.to_path_buf(),
        detail,
    };
    // Checked from the header before the pixel buffer is allocated: a damaged header claiming
    // 65535 × 65535 pixels is refused instead of taking gigabytes.
    let header = reader.info();
    let (color, depth) = (header.color_type, header.bit_depth);
    if !matches!(color, png::ColorType::Rgba | png::ColorType::Rgb) || depth != png::BitDepth::Eight
    {
        return Err(unsupported(format!("{color:?} at {depth:?}")));
    }
    let pixels = u64::from(header.width) * u64::from(header.height);
    if pixels > MAX_PIXELS {
        return Err(RenderError::PngTooLarge {
            path: path.to_path_buf(),
            width: header.width,
            height: header.height,
        });
    }
    let size = reader
        .output_buffer_size()
        .ok_or_else(|| unsupported("too large to decode".to_owned()))?;
    let mut buf = vec![0; size];
    let info = reader.next_frame(&mut buf).map_err(decode)?;
    buf.truncate(info.buffer_size());
    let (w, h) = (info.width as usize, info.height as usize);
    let rgba = match (info.color_type, info.bit_depth) {
        (png::ColorType::Rgba, png::BitDepth::Eight) => buf,
        (png::ColorType::Rgb, png::BitDepth::Eight) => buf
            .chunks_exact(3)
            .flat_map(|p| [p[0], p[1], p[2], u8::MAX])
            .collect(),
        (color, depth) => return Err(unsupported(format!("{color:?} at {depth:?}"))),
    };
    Image::from_rgba(w, h, rgba)
}

/// An image side as PNG's u32.
fn dims(n: usize, path: &Path) -> Result<u32> {
    u32::try_from(n).map_err(|_| RenderError::InvalidArgument {
        name: "image size",
        message: format!("{}: {n} pixels is too large for a PNG", path.display()),
    })
}
