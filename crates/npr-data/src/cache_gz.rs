//! Gzip-compressed pose caches (`*.poseset.gz`): the [`crate::cache`] format inside a gzip
//! stream, for committed assets. The same errors as the plain cache, plus
//! [`DataError::Io`] for a stream that is not gzip.

use std::io::Read;
use std::path::Path;

use flate2::Compression;
use flate2::read::GzDecoder;
use flate2::write::GzEncoder;

use crate::{DataError, PoseSet, Result};

impl PoseSet {
    /// Writes the set as a gzip-compressed cache (best compression), atomically
    /// ([`npr_fs::write_file_atomically`]), creating parent folders.
    pub fn write_cache_gz(&self, path: impl AsRef<Path>) -> Result<()> {
        npr_fs::write_file_atomically(path.as_ref(), |tmp| {
            let file = std::fs::File::create(tmp).map_err(DataError::io(tmp))?;
            let gz = GzEncoder::new(std::io::BufWriter::new(file), Compression::best());
            let out = crate::cache::encode(gz, self)
                .and_then(GzEncoder::finish)
                .map_err(DataError::io(tmp))?;
            out.into_inner()
                .map_err(|e| DataError::io(tmp)(e.into_error()))?;
            Ok(())
        })
    }

    /// Reads a cache written by [`write_cache_gz`](Self::write_cache_gz).
    ///
    /// The header is decompressed first and the length it implies checked against what the
    /// compressed file can hold (deflate expands at most about 1032 to 1), so a header claiming
    /// 10¹² vertices is refused before anything is allocated; the rest is read only as far as
    /// that length.
    pub fn read_cache_gz(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let file = std::fs::File::open(path).map_err(DataError::io(path))?;
        let compressed = file.metadata().map_err(DataError::io(path))?.len();
        decode_gz(path, std::io::BufReader::new(file), compressed)
    }

    /// Decodes a gzip cache held in memory (as [`read_cache_gz`](Self::read_cache_gz) reads
    /// one from a file, with the same checks); `label` names it in errors, for example the file
    /// it was embedded from.
    pub fn from_cache_gz_bytes(label: impl AsRef<Path>, bytes: &[u8]) -> Result<Self> {
        decode_gz(label.as_ref(), bytes, bytes.len() as u64)
    }
}

/// The header is decompressed first and the length it implies checked against what
/// `compressed` bytes can hold, then the rest is read only as far as that length.
fn decode_gz(path: &Path, input: impl Read, compressed: u64) -> Result<PoseSet> {
    let mut decoder = GzDecoder::new(input);
    let mut bytes = Vec::new();
    (&mut decoder)
        .take(crate::cache::HEADER_LEN as u64)
        .read_to_end(&mut bytes)
        .map_err(DataError::io(path))?;
    let implied = crate::cache::implied_len(path, &bytes)?;
    let most = compressed
        .saturating_mul(MAX_DEFLATE_RATIO)
        .saturating_add(1 << 16);
    if implied > most {
        return Err(DataError::CacheMalformed {
            path: path.to_path_buf(),
            message: format!(
                "the header claims a {implied}-byte cache but {compressed} compressed bytes \
                 hold at most {most}; the file is damaged: rebuild it"
            ),
        });
    }
    // One byte past the implied length, so trailing data shows up as a length mismatch.
    decoder
        .take(implied - bytes.len() as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(DataError::io(path))?;
    crate::cache::decode(path, &bytes)
}

/// The largest expansion deflate allows (RFC 1951: a 258-byte match in about 2 bits), rounded up.
const MAX_DEFLATE_RATIO: u64 = 1032;
