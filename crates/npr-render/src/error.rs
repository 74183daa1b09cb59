//! The error type of npr-render.
//!
//! Every variant names what it is about (the file, the mesh or the argument) so a message can be
//! shown to a user as it is.

use std::path::PathBuf;

/// Result with [`RenderError`] as the default error.
pub type Result<T, E = RenderError> = std::result::Result<T, E>;

/// What went wrong while rendering or reading and writing an image.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// A file could not be created, written or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The PNG encoder failed.
    #[error("{}: cannot encode the PNG: {source}", path.display())]
    Encode {
        /// The file being written.
        path: PathBuf,
        /// The encoder's error.
        source: png::EncodingError,
    },
    /// A PNG file could not be decoded.
    #[error("{}: cannot decode the PNG: {source}", path.display())]
    Decode {
        /// The file being read.
        path: PathBuf,
        /// The decoder's error.
        source: png::DecodingError,
    },
    /// A PNG file decodes, but not to 8-bit RGB or RGBA.
    #[error("{}: the PNG is {detail}; only 8-bit RGB and RGBA images can be read", path.display())]
    UnsupportedPng {
        /// The file being read.
        path: PathBuf,
        /// Its colour type and bit depth.
        detail: String,
    },
    /// A PNG whose header claims more pixels than [`crate::MAX_PIXELS`].
    #[error(
        "{}: the PNG claims {width} × {height} pixels, more than the {} this reader decodes; \
         the file is damaged or not one of npr's images",
        path.display(),
        crate::MAX_PIXELS
    )]
    PngTooLarge {
        /// The file being read.
        path: PathBuf,
        /// Width from the header.
        width: u32,
        /// Height from the header.
        height: u32,
    },
    /// Per-vertex data whose length is not the mesh's vertex count.
    #[error("{mesh}: {what} has {got} entries but the mesh has {expected} vertices")]
    VertexCountMismatch {
        /// Mesh label.
        mesh: String,
        /// Which per-vertex data (colours, scalars).
        what: &'static str,
        /// Number of vertices of the mesh.
        expected: usize,
        /// Number of entries given.
        got: usize,
    },
    /// Images, features or a classifier made under another render protocol.
    #[error(
        "{what} was made under another render protocol: its {field} is {found}, this run's is \
         {expected}; render again under this protocol (image metrics are only comparable \
         between images made alike)"
    )]
    ProtocolMismatch {
        /// What was made under the other protocol (a file, a cache, a classifier).
        what: String,
        /// The first field that differs.
        field: &'static str,
        /// This run's value.
        expected: String,
        /// The other protocol's value.
        found: String,
    },
    /// An argument out of its domain (an empty image, a zero supersampling factor, …).
    #[error("invalid {name}: {message}")]
    InvalidArgument {
        /// The argument.
        name: &'static str,
        /// What is wrong and what is accepted.
        message: String,
    },
}
