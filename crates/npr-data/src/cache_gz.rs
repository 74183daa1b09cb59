//! Gzip-compressed pose caches (`*.poseset.gz`): the [`crate::cache`] format inside a gzip
//! stream, for committed assets. The same errors as the plain cache, plus
//! [`DataError::Io`] for a stream that is not gzip.

use std::io::{Read, Write};
use std::path::Path;

use flate2::Compression;
use flate2::read::GzDecoder;
use flate2::write::GzEncoder;

use crate::{DataError, PoseSet, Result};

impl PoseSet {
    /// Writes the set as a gzip-compressed cache (best compression), atomically.
    pub fn write_cache_gz(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let mut plain = path.as_os_str().to_os_string();
        plain.push(format!(".plain{}", std::process::id()));
        let plain = std::path::PathBuf::from(plain);
        self.write_cache(&plain)?;
        let bytes = std::fs::read(&plain).map_err(DataError::io(&plain));
        let _ = std::fs::remove_file(&plain);
        let mut enc = GzEncoder::new(Vec::new(), Compression::best());
        enc.write_all(&bytes?).map_err(DataError::io(path))?;
        let gz = enc.finish().map_err(DataError::io(path))?;
        let mut tmp = path.as_os_str().to_os_string();
        tmp.push(format!(".tmp{}", std::process::id()));
        std::fs::write(&tmp, gz).map_err(DataError::io(&tmp))?;
        std::fs::rename(&tmp, path).map_err(DataError::io(path))
    }

    /// Reads a cache written by [`write_cache_gz`](Self::write_cache_gz).
    pub fn read_cache_gz(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let file = std::fs::File::open(path).map_err(DataError::io(path))?;
        let mut bytes = Vec::new();
        GzDecoder::new(file)
            .read_to_end(&mut bytes)
            .map_err(DataError::io(path))?;
        crate::cache::decode(path, &bytes)
    }
}
