//! GLB splitting, buffer loading and accessor decoding.
//!
//! Every byte range is checked against the bytes actually loaded before it is read, because the
//! `gltf` crate's own reader trusts the JSON and panics (or silently stops) on a truncated buffer.

use std::path::Path;

use base64::Engine as _;
use gltf::accessor::{DataType, Dimensions};
use gltf::buffer::Source;

use super::Ctx;
use npr_geom::Result;

/// Length of the GLB file header (magic, version, length).
const GLB_HEADER: usize = 12;
/// Length of a GLB chunk header (length, type).
const CHUNK_HEADER: usize = 8;

fn le_u32(bytes: &[u8], at: usize) -> Option<u32> {
    let word: [u8; 4] = bytes.get(at..at.checked_add(4)?)?.try_into().ok()?;
    Some(u32::from_le_bytes(word))
}

/// Splits a GLB file into its JSON chunk and its optional BIN chunk; unknown chunks are skipped
/// as the specification asks.
pub(super) fn split_glb<'b>(ctx: Ctx<'_>, bytes: &'b [u8]) -> Result<(&'b [u8], Option<&'b [u8]>)> {
    let header = "GLB header";
    if bytes.len() < GLB_HEADER {
        return Err(ctx.err(
            header,
            format!(
                "the file has {} bytes, fewer than the {GLB_HEADER}-byte GLB header; the file is truncated, export or download it again",
                bytes.len()
            ),
        ));
    }
    if &bytes[..4] != b"glTF" {
        return Err(ctx.err(
            header,
            format!(
                "the magic bytes are {:02x?} instead of \"glTF\"; the file is not binary glTF or is corrupted",
                &bytes[..4]
            ),
        ));
    }
    let version = le_u32(bytes, 4).unwrap_or_default();
    if version != 2 {
        return Err(ctx.err(
            header,
            format!(
                "the container version is {version}; only glTF 2.0 is supported, convert the file"
            ),
        ));
    }
    let declared = le_u32(bytes, 8).unwrap_or_default() as usize;
    if declared > bytes.len() {
        return Err(ctx.err(
            header,
            format!(
                "the header declares {declared} bytes but the file has only {}; the file is truncated, export or download it again",
                bytes.len()
            ),
        ));
    }
    if declared < GLB_HEADER + CHUNK_HEADER {
        return Err(ctx.err(
            header,
            format!("the header declares {declared} bytes, too few for a JSON chunk; the file is corrupted"),
        ));
    }
    let bytes = &bytes[..declared];

    let mut json = None;
    let mut bin = None;
    let mut at = GLB_HEADER;
    let mut chunk = 0usize;
    while at < bytes.len() {
        let element = format!("GLB chunk {chunk}");
        let (Some(length), Some(kind)) = (le_u32(bytes, at), bytes.get(at + 4..at + CHUNK_HEADER))
        else {
            return Err(ctx.err(
                element,
                format!(
                    "the chunk header at byte {at} is cut off by the end of the file; the file is truncated"
                ),
            ));
        };
        let start = at + CHUNK_HEADER;
        let end = start
            .checked_add(length as usize)
            .filter(|&end| end <= bytes.len());
        let Some(end) = end else {
            return Err(ctx.err(
                element,
                format!(
                    "the chunk declares {length} bytes but only {} remain in the file; the file is truncated",
                    bytes.len() - start
                ),
            ));
        };
        let data = &bytes[start..end];
        match (chunk, kind) {
            (0, b"JSON") => json = Some(data),
            (0, _) => {
                return Err(ctx.err(
                    element,
                    format!(
                        "the first chunk has type {:02x?} instead of \"JSON\"; the file is corrupted",
                        kind
                    ),
                ));
            }
            (_, b"BIN\0") if bin.is_none() => bin = Some(data),
            _ => {}
        }
        at = end;
        chunk += 1;
    }
    let json = json.ok_or_else(|| {
        ctx.err(
            "GLB chunk 0",
            "the file has no JSON chunk; the file is corrupted",
        )
    })?;
    Ok((json, bin))
}

/// Loads the bytes of every buffer: the GLB BIN chunk, a `data:` URI, or a file relative to `dir`.
pub(super) fn load_buffers(
    ctx: Ctx<'_>,
    document: &gltf::Document,
    bin: Option<&[u8]>,
    dir: &Path,
) -> Result<Vec<Vec<u8>>> {
    document
        .buffers()
        .map(|buffer| {
            let element = format!("buffer {}", buffer.index());
            let data = match buffer.source() {
                Source::Bin => bin.map(<[u8]>::to_vec).ok_or_else(|| {
                    ctx.err(
                        &element,
                        "the buffer has no uri, so it refers to the GLB binary chunk, but the file has none; \
                         the file is corrupted or a .gltf lost its buffer uri",
                    )
                })?,
                Source::Uri(uri) => match uri.strip_prefix("data:") {
                    Some(data_uri) => decode_data_uri(ctx, &element, data_uri)?,
                    None => read_external(ctx, &element, dir, uri)?,
                },
            };
            if data.len() < buffer.length() {
                return Err(ctx.err(
                    element,
                    format!(
                        "the buffer declares {} bytes but only {} were loaded; the buffer data is truncated, export the file again",
                        buffer.length(),
                        data.len()
                    ),
                ));
            }
            Ok(data)
        })
        .collect()
}

fn decode_data_uri(ctx: Ctx<'_>, element: &str, data_uri: &str) -> Result<Vec<u8>> {
    let Some((media, payload)) = data_uri.split_once(',') else {
        return Err(ctx.err(
            element,
            "the data: URI has no ',' before its payload; the URI is malformed",
        ));
    };
    if !media.ends_with(";base64") {
        return Err(ctx.err(
            element,
            format!("the data: URI has media type '{media}' without ';base64'; only base64 data URIs are supported"),
        ));
    }
    base64::engine::general_purpose::STANDARD
        .decode(payload)
        .map_err(|e| {
            ctx.err(
                element,
                format!("the base64 payload of the data: URI is invalid: {e}"),
            )
        })
}

fn read_external(ctx: Ctx<'_>, element: &str, dir: &Path, uri: &str) -> Result<Vec<u8>> {
    if uri.contains("://") {
        return Err(ctx.err(
            element,
            format!("the uri '{uri}' is not a relative file path; only relative paths and data: URIs are supported, download the buffer next to the file"),
        ));
    }
    let file = dir.join(percent_decode(uri));
    std::fs::read(&file).map_err(|e| {
        ctx.err(
            element,
            format!(
                "cannot read the buffer file {} (uri '{uri}'): {e}; put it next to the .gltf file",
                file.display()
            ),
        )
    })
}

/// Decodes `%XX` escapes of a relative URI (spaces in file names are the common case); malformed
/// escapes are kept verbatim.
fn percent_decode(uri: &str) -> String {
    let bytes = uri.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = bytes
            .get(i + 1..i + 3)
            .and_then(|h| std::str::from_utf8(h).ok())
            .and_then(|h| u8::from_str_radix(h, 16).ok());
        match (bytes[i], hex) {
            (b'%', Some(byte)) => {
                out.push(byte);
                i += 3;
            }
            (byte, _) => {
                out.push(byte);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The checked byte layout of an accessor: `count` elements of `components` components each,
/// element `i` starting at `bytes[i * stride]`.
struct Layout<'b> {
    bytes: &'b [u8],
    stride: usize,
    count: usize,
    components: usize,
    data_type: DataType,
    normalized: bool,
}

impl Layout<'_> {
    fn component(&self, element: usize, component: usize) -> f64 {
        let size = self.data_type.size();
        let at = element * self.stride + component * size;
        let b = &self.bytes[at..at + size];
        let norm = self.normalized;
        match self.data_type {
            DataType::I8 => {
                let v = f64::from(b[0] as i8);
                if norm { (v / 127.0).max(-1.0) } else { v }
            }
            DataType::U8 => {
                let v = f64::from(b[0]);
                if norm { v / 255.0 } else { v }
            }
            DataType::I16 => {
                let v = f64::from(i16::from_le_bytes([b[0], b[1]]));
                if norm { (v / 32767.0).max(-1.0) } else { v }
            }
            DataType::U16 => {
                let v = f64::from(u16::from_le_bytes([b[0], b[1]]));
                if norm { v / 65535.0 } else { v }
            }
            DataType::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            DataType::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        }
    }
}

/// Checks an accessor's type and byte ranges against the loaded buffers.
fn layout<'b>(
    ctx: Ctx<'_>,
    buffers: &'b [Vec<u8>],
    accessor: &gltf::Accessor<'_>,
    element: &str,
    dimensions: Dimensions,
) -> Result<Layout<'b>> {
    let index = accessor.index();
    let element = format!("{element} (accessor {index})");
    if accessor.dimensions() != dimensions {
        return Err(ctx.err(
            element,
            format!(
                "the accessor type is {:?} but {dimensions:?} is required",
                accessor.dimensions()
            ),
        ));
    }
    if accessor.sparse().is_some() {
        return Err(ctx.err(
            element,
            "sparse accessors are not supported here; export the file without sparse storage",
        ));
    }
    let Some(view) = accessor.view() else {
        return Err(ctx.err(
            element,
            "the accessor has no bufferView (it would be all zeros); export the file with the data stored",
        ));
    };
    let buffer = view.buffer().index();
    let data = buffers.get(buffer).map_or(&[][..], Vec::as_slice);
    let view_range = view
        .offset()
        .checked_add(view.length())
        .filter(|&end| end <= data.len() && end <= view.buffer().length())
        .map(|end| view.offset()..end);
    let Some(view_range) = view_range else {
        return Err(ctx.err(
            format!("bufferView {}", view.index()),
            format!(
                "the view covers bytes {}..{} of buffer {buffer}, which has only {} bytes; the file is corrupted",
                view.offset(),
                view.offset().saturating_add(view.length()),
                data.len().min(view.buffer().length())
            ),
        ));
    };
    let view_bytes = &data[view_range];

    let data_type = accessor.data_type();
    let components = dimensions.multiplicity();
    let element_size = components * data_type.size();
    let stride = view.stride().unwrap_or(element_size);
    if stride < element_size {
        return Err(ctx.err(
            format!("bufferView {}", view.index()),
            format!(
                "the byteStride {stride} is smaller than the {element_size}-byte elements of accessor {index}; the file is corrupted"
            ),
        ));
    }
    let count = accessor.count();
    let offset = accessor.offset();
    let end = match count {
        0 => Some(offset),
        _ => (count - 1)
            .checked_mul(stride)
            .and_then(|last| last.checked_add(offset))
            .and_then(|last| last.checked_add(element_size)),
    };
    let Some(end) = end.filter(|&end| end <= view_bytes.len()) else {
        return Err(ctx.err(
            element,
            format!(
                "{count} elements of {element_size} bytes (stride {stride}) from byte {offset} run past the end of bufferView {}, which has {} bytes; the file is corrupted",
                view.index(),
                view_bytes.len()
            ),
        ));
    };
    Ok(Layout {
        bytes: &view_bytes[offset..end],
        stride,
        count,
        components,
        data_type,
        normalized: accessor.normalized(),
    })
}

/// Decodes an accessor to f64, `count × components` values element by element (normalized
/// integers mapped to [0, 1] or [-1, 1]); fails on a non-finite float.
pub(super) fn read_f64(
    ctx: Ctx<'_>,
    buffers: &[Vec<u8>],
    accessor: &gltf::Accessor<'_>,
    element: &str,
    dimensions: Dimensions,
) -> Result<Vec<f64>> {
    let layout = layout(ctx, buffers, accessor, element, dimensions)?;
    let mut values = Vec::with_capacity(layout.count * layout.components);
    for i in 0..layout.count {
        for c in 0..layout.components {
            let v = layout.component(i, c);
            if !v.is_finite() {
                return Err(ctx.err(
                    format!("{element} (accessor {})", accessor.index()),
                    format!("element {i} component {c} is {v}; the data must be finite"),
                ));
            }
            values.push(v);
        }
    }
    Ok(values)
}

/// Decodes an accessor of unsigned integers (indices, joint numbers), `count × components` values.
pub(super) fn read_u32(
    ctx: Ctx<'_>,
    buffers: &[Vec<u8>],
    accessor: &gltf::Accessor<'_>,
    element: &str,
    dimensions: Dimensions,
) -> Result<Vec<u32>> {
    let layout = layout(ctx, buffers, accessor, element, dimensions)?;
    if !matches!(
        layout.data_type,
        DataType::U8 | DataType::U16 | DataType::U32
    ) {
        return Err(ctx.err(
            format!("{element} (accessor {})", accessor.index()),
            format!(
                "the component type is {:?} but an unsigned integer type (U8, U16 or U32) is required",
                layout.data_type
            ),
        ));
    }
    let mut values = Vec::with_capacity(layout.count * layout.components);
    for i in 0..layout.count {
        for c in 0..layout.components {
            // Exact: the component is an unsigned integer of at most 32 bits.
            values.push(layout.component(i, c) as u32);
        }
    }
    Ok(values)
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use super::*;
    use npr_geom::GeomError;

    fn glb(version: u32, chunks: &[(&[u8; 4], &[u8])]) -> Vec<u8> {
        let mut out = b"glTF".to_vec();
        out.extend_from_slice(&version.to_le_bytes());
        out.extend_from_slice(&0u32.to_le_bytes());
        for (kind, data) in chunks {
            out.extend_from_slice(&(data.len() as u32).to_le_bytes());
            out.extend_from_slice(*kind);
            out.extend_from_slice(data);
        }
        let len = out.len() as u32;
        out[8..12].copy_from_slice(&len.to_le_bytes());
        out
    }

    fn split(bytes: &[u8]) -> Result<(Vec<u8>, Option<Vec<u8>>)> {
        let path = PathBuf::from("x.glb");
        split_glb(Ctx { path: &path }, bytes).map(|(j, b)| (j.to_vec(), b.map(<[u8]>::to_vec)))
    }

    fn message(result: Result<(Vec<u8>, Option<Vec<u8>>)>) -> String {
        match result {
            Err(e @ GeomError::Gltf { .. }) => e.to_string(),
            other => panic!("expected a glTF error, got {other:?}"),
        }
    }

    #[test]
    fn splits_chunks_and_skips_unknown_ones() {
        let bytes = glb(
            2,
            &[(b"JSON", b"{}  "), (b"XTRA", b"zz"), (b"BIN\0", b"1234")],
        );
        let (json, bin) = split(&bytes).unwrap();
        assert_eq!(json, b"{}  ");
        assert_eq!(bin.as_deref(), Some(&b"1234"[..]));
        let (_, bin) = split(&glb(2, &[(b"JSON", b"{}  ")])).unwrap();
        assert!(bin.is_none());
    }

    #[test]
    fn rejects_broken_containers() {
        let good = glb(2, &[(b"JSON", b"{}  "), (b"BIN\0", b"1234")]);
        assert!(message(split(&good[..7])).contains("x.glb: GLB header: the file has 7 bytes"));
        let mut magic = good.clone();
        magic[0] = b'G';
        assert!(message(split(&magic)).contains("magic"));
        assert!(message(split(&glb(1, &[(b"JSON", b"{}  ")]))).contains("version is 1"));
        assert!(message(split(&good[..good.len() - 2])).contains("truncated"));
        let mut long_chunk = good.clone();
        long_chunk[12..16].copy_from_slice(&100u32.to_le_bytes());
        assert!(message(split(&long_chunk)).contains("GLB chunk 0: the chunk declares 100 bytes"));
        assert!(message(split(&glb(2, &[(b"BIN\0", b"1234")]))).contains("instead of \"JSON\""));
        let mut cut_header = glb(2, &[(b"JSON", b"{}  "), (b"BIN\0", b"")]);
        cut_header.truncate(cut_header.len() - 3);
        let len = cut_header.len() as u32;
        cut_header[8..12].copy_from_slice(&len.to_le_bytes());
        assert!(message(split(&cut_header)).contains("GLB chunk 1: the chunk header"));
    }

    #[test]
    fn percent_decoding() {
        assert_eq!(percent_decode("my%20mesh.bin"), "my mesh.bin");
        assert_eq!(percent_decode("a%2"), "a%2");
        assert_eq!(percent_decode("100%zz"), "100%zz");
    }
}
