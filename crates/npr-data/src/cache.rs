//! A compact, checksummed binary cache of a [`PoseSet`].
//!
//! Layout (all integers and floats little-endian):
//!
//! | offset | size | content |
//! | --- | --- | --- |
//! | 0 | 8 | magic `NPRPOSE\0` |
//! | 8 | 4 | format version ([`CACHE_VERSION`]) |
//! | 12 | 4 | flags: bit 0 = a unit-cube transform is stored |
//! | 16 | 8 | `#V` |
//! | 24 | 8 | `#F` |
//! | 32 | 8 | N, the pose count |
//! | 40 | 8 | byte length of the name block |
//! | 48 | 32 | transform: centre x, y, z and scale as f64 (zeros when absent) |
//! | 80 | names | set name, template name, N pose names, each `u32` length + UTF-8 |
//! | … | `12 #F` | `F  #F by 3` u32 |
//! | … | `24 #V` | template `V  #V by 3` f64 |
//! | … | `24 #V N` | poses, one `#V by 3` f64 block each |
//! | end − 4 | 4 | CRC-32 (IEEE) of every byte before it |
//!
//! Positions are stored as f64 bit patterns, so a round trip is exact. The whole file is read
//! at once and decoded with bulk copies: 300 poses of a 13k-vertex body (96 MB) load in a
//! fraction of a second. Writes go to a temporary file in the same folder, renamed over the
//! destination when complete, so a reader never sees a half-written cache.

use std::io::Write;
use std::path::Path;

use npr_geom::{DVec3, TriMesh, UnitCubeTransform};

use crate::{DataError, PoseSet, Result};

/// The magic bytes at the start of every cache file.
pub const CACHE_MAGIC: [u8; 8] = *b"NPRPOSE\0";
/// The format version this build reads and writes.
pub const CACHE_VERSION: u32 = 1;

pub(crate) const HEADER_LEN: usize = 80;
const CHECKSUM_LEN: usize = 4;

impl PoseSet {
    /// Writes the set to `path` atomically ([`npr_fs::write_file_atomically`]), creating parent
    /// folders.
    pub fn write_cache(&self, path: impl AsRef<Path>) -> Result<()> {
        npr_fs::write_file_atomically(path.as_ref(), |tmp| {
            let file = std::fs::File::create(tmp).map_err(DataError::io(tmp))?;
            let out = encode(std::io::BufWriter::with_capacity(1 << 20, file), self)
                .map_err(DataError::io(tmp))?;
            out.into_inner()
                .map_err(|e| DataError::io(tmp)(e.into_error()))?;
            Ok(())
        })
    }

    /// Reads a cache written by [`write_cache`](Self::write_cache).
    ///
    /// Fails with [`DataError::CacheBadMagic`], [`DataError::CacheVersion`],
    /// [`DataError::CacheTruncated`], [`DataError::CacheChecksum`] or
    /// [`DataError::CacheMalformed`] when the file is not an intact cache of this version.
    pub fn read_cache(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(DataError::io(path))?;
        decode(path, &bytes)
    }

    /// Reads the cache at `path` when it exists, otherwise builds the set with `build` and
    /// writes the cache. A damaged cache is an error (not silently rebuilt): delete it.
    pub fn load_or_build(
        path: impl AsRef<Path>,
        build: impl FnOnce() -> Result<Self>,
    ) -> Result<Self> {
        let path = path.as_ref();
        if path.is_file() {
            return Self::read_cache(path);
        }
        let set = build()?;
        set.write_cache(path)?;
        Ok(set)
    }
}

/// Everything before the checksum, streamed through a CRC.
struct Sink<W: Write> {
    out: W,
    crc: crc32fast::Hasher,
}

impl<W: Write> Sink<W> {
    fn put(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.crc.update(bytes);
        self.out.write_all(bytes)
    }
}

/// Writes `set` in the cache format to `out`, checksum last; returns `out` (for the caller to
/// flush or finish).
pub(crate) fn encode<W: Write>(out: W, set: &PoseSet) -> std::io::Result<W> {
    let mut sink = Sink {
        out,
        crc: crc32fast::Hasher::new(),
    };
    let mut names = Vec::new();
    let mut push_name = |s: &str| {
        names.extend_from_slice(&(s.len() as u32).to_le_bytes());
        names.extend_from_slice(s.as_bytes());
    };
    push_name(set.name());
    push_name(set.template().name());
    for pose in set.poses() {
        push_name(pose.name());
    }
    let mut header = Vec::with_capacity(HEADER_LEN);
    header.extend_from_slice(&CACHE_MAGIC);
    header.extend_from_slice(&CACHE_VERSION.to_le_bytes());
    header.extend_from_slice(&u32::from(set.transform().is_some()).to_le_bytes());
    for n in [set.vertex_count(), set.face_count(), set.len(), names.len()] {
        header.extend_from_slice(&(n as u64).to_le_bytes());
    }
    let t = set.transform().copied().unwrap_or(UnitCubeTransform {
        center: DVec3::ZERO,
        scale: 0.0,
    });
    for x in [t.center.x, t.center.y, t.center.z, t.scale] {
        header.extend_from_slice(&x.to_le_bytes());
    }
    debug_assert_eq!(header.len(), HEADER_LEN);
    sink.put(&header)?;
    sink.put(&names)?;
    put_pod(&mut sink, set.template().faces())?;
    put_pod(&mut sink, set.template().positions())?;
    for pose in set.poses() {
        put_pod(&mut sink, pose.positions())?;
    }
    let crc = sink.crc.clone().finalize();
    sink.out.write_all(&crc.to_le_bytes())?;
    Ok(sink.out)
}

/// Writes plain-old-data as little-endian bytes.
fn put_pod<W: Write, T: bytemuck::Pod>(sink: &mut Sink<W>, data: &[T]) -> std::io::Result<()> {
    if cfg!(target_endian = "little") {
        sink.put(bytemuck::cast_slice(data))
    } else {
        let mut bytes = bytemuck::cast_slice::<T, u8>(data).to_vec();
        swap_words(&mut bytes, word_size::<T>());
        sink.put(&bytes)
    }
}

/// Reads plain-old-data from little-endian bytes (`bytes.len()` a multiple of `size_of::<T>`).
fn get_pod<T: bytemuck::Pod>(bytes: &[u8]) -> Vec<T> {
    if cfg!(target_endian = "little") {
        bytemuck::pod_collect_to_vec(bytes)
    } else {
        let mut owned = bytes.to_vec();
        swap_words(&mut owned, word_size::<T>());
        bytemuck::pod_collect_to_vec(&owned)
    }
}

/// The scalar size inside the stored types: u32 faces, f64 positions.
fn word_size<T>() -> usize {
    match std::mem::size_of::<T>() {
        12 => 4,
        _ => 8,
    }
}

fn swap_words(bytes: &mut [u8], word: usize) {
    for chunk in bytes.chunks_exact_mut(word) {
        chunk.reverse();
    }
}

/// The length of the whole cache file that the header in `head` (its first [`HEADER_LEN`]
/// bytes or more) implies, after checking the magic and the version; the counts are checked
/// for overflow, so a header claiming 10¹² vertices yields a length the caller can compare
/// with what it has before allocating anything.
pub(crate) fn implied_len(path: &Path, head: &[u8]) -> Result<u64> {
    if head.len() < CACHE_MAGIC.len() || head[..8] != CACHE_MAGIC {
        return Err(DataError::CacheBadMagic {
            path: path.to_path_buf(),
            found: head[..head.len().min(8)].to_vec(),
        });
    }
    if head.len() < HEADER_LEN {
        return Err(DataError::CacheTruncated {
            path: path.to_path_buf(),
            expected: (HEADER_LEN + CHECKSUM_LEN) as u64,
            actual: head.len() as u64,
        });
    }
    let u32_at = |o: usize| u32::from_le_bytes(head[o..o + 4].try_into().expect("4 bytes"));
    let u64_at = |o: usize| u64::from_le_bytes(head[o..o + 8].try_into().expect("8 bytes"));
    let version = u32_at(8);
    if version != CACHE_VERSION {
        return Err(DataError::CacheVersion {
            path: path.to_path_buf(),
            found: version,
            expected: CACHE_VERSION,
        });
    }
    let (nv, nf, np, names_len) = (u64_at(16), u64_at(24), u64_at(32), u64_at(40));
    (|| {
        let positions = nv.checked_mul(24)?.checked_mul(np.checked_add(1)?)?;
        (HEADER_LEN as u64 + CHECKSUM_LEN as u64)
            .checked_add(names_len)?
            .checked_add(nf.checked_mul(12)?)?
            .checked_add(positions)
    })()
    .ok_or_else(|| DataError::CacheMalformed {
        path: path.to_path_buf(),
        message: format!("counts overflow ({nv} vertices, {nf} faces, {np} poses)"),
    })
}

pub(crate) fn decode(path: &Path, bytes: &[u8]) -> Result<PoseSet> {
    let malformed = |message: String| DataError::CacheMalformed {
        path: path.to_path_buf(),
        message,
    };
    let truncated = |expected: u64| DataError::CacheTruncated {
        path: path.to_path_buf(),
        expected,
        actual: bytes.len() as u64,
    };
    let expected = implied_len(path, bytes)?;
    let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().expect("4 bytes"));
    let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().expect("8 bytes"));
    let f64_at = |o: usize| f64::from_bits(u64_at(o));
    let flags = u32_at(12);
    let (nv, nf, np, names_len) = (u64_at(16), u64_at(24), u64_at(32), u64_at(40));
    if expected != bytes.len() as u64 {
        return Err(truncated(expected));
    }
    let body = bytes.len() - CHECKSUM_LEN;
    let stored = u32_at(body);
    let computed = crc32fast::hash(&bytes[..body]);
    if stored != computed {
        return Err(DataError::CacheChecksum {
            path: path.to_path_buf(),
            stored,
            computed,
        });
    }
    // The length check above bounds every count by the file size, so these fit in usize.
    let (nv, nf, np, names_len) = (nv as usize, nf as usize, np as usize, names_len as usize);
    let transform = (flags & 1 == 1).then(|| UnitCubeTransform {
        center: DVec3::new(f64_at(48), f64_at(56), f64_at(64)),
        scale: f64_at(72),
    });

    let mut cursor = HEADER_LEN;
    let names_end = HEADER_LEN + names_len;
    let mut names = Vec::with_capacity(np + 2);
    while cursor < names_end {
        if cursor + 4 > names_end {
            return Err(malformed("a name length runs past the name block".into()));
        }
        let len = u32_at(cursor) as usize;
        cursor += 4;
        let end = cursor
            .checked_add(len)
            .filter(|&e| e <= names_end)
            .ok_or_else(|| malformed("a name runs past the name block".into()))?;
        let name = std::str::from_utf8(&bytes[cursor..end])
            .map_err(|_| malformed("a name is not UTF-8".into()))?;
        names.push(name.to_owned());
        cursor = end;
    }
    if names.len() != np + 2 {
        return Err(malformed(format!(
            "{} names for {np} poses (expected set, template and one per pose)",
            names.len()
        )));
    }
    let faces_end = cursor + 12 * nf;
    let faces: Vec<[u32; 3]> = get_pod(&bytes[cursor..faces_end]);
    cursor = faces_end;
    let block = 24 * nv;
    let mut names = names.into_iter();
    let set_name = names.next().expect("checked count");
    let template_name = names.next().expect("checked count");
    let template_positions: Vec<DVec3> = get_pod(&bytes[cursor..cursor + block]);
    cursor += block;
    // A set that passes the checksum but not the mesh checks was damaged before it was
    // checksummed (or written by something else): the file is named, not just the mesh.
    let invalid = |e: &dyn std::fmt::Display| malformed(e.to_string());
    let template =
        TriMesh::new(template_name, template_positions, faces).map_err(|e| invalid(&e))?;
    let mut poses = Vec::with_capacity(np);
    for name in names {
        let positions: Vec<DVec3> = get_pod(&bytes[cursor..cursor + block]);
        cursor += block;
        poses.push(
            template
                .with_positions(name, positions)
                .map_err(|e| invalid(&e))?,
        );
    }
    debug_assert_eq!(cursor, body);
    Ok(PoseSet::new(set_name, template, poses)
        .map_err(|e| invalid(&e))?
        .with_transform(transform))
}
