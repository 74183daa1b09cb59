//! Unpacking `*.tar.xz` and `*.xz` archives into a cache folder (the `tar` and `xz2` crates; no
//! program on the `PATH` is needed).
//!
//! Archives are never unpacked in place. Each archive goes to `<cache>/<stem>/`, unpacked first
//! into a temporary sibling and renamed when complete ([`npr_fs::write_dir_atomically`]), so an
//! interrupted run never leaves a half-unpacked folder behind that later looks complete; a
//! [`npr_fs::FolderLock`] makes a concurrent run wait for the first and reuse its folder.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use xz2::read::XzDecoder;

use crate::{DataError, Result};

/// Unpacks `archive` (a `.tar.xz`) into `<cache>/<stem>/` unless that folder already exists;
/// returns the folder. `<stem>` is the file name without `.tar.xz`.
///
/// Entries that would land outside the folder (absolute paths, `..`) are refused by the `tar`
/// crate's `unpack`; a corrupt archive fails with [`DataError::Parse`] naming it.
pub fn unpack_tar_xz(archive: &Path, cache: &Path) -> Result<PathBuf> {
    let stem = stem_of(archive, ".tar.xz")?;
    let dest = cache.join(&stem);
    unpack_once(&dest, |tmp| {
        let file = File::open(archive).map_err(DataError::io(archive))?;
        let mut tar = tar::Archive::new(XzDecoder::new(BufReader::new(file)));
        tar.unpack(tmp).map_err(|e| corrupt(archive, &e))
    })?;
    Ok(dest)
}

/// Decompresses `archive` (a single-file `.xz`) into `<cache>/<stem>/<stem>` unless it exists;
/// returns the file. `<stem>` is the file name without `.xz`.
pub fn unpack_xz(archive: &Path, cache: &Path) -> Result<PathBuf> {
    let stem = stem_of(archive, ".xz")?;
    let dest = cache.join(&stem);
    unpack_once(&dest, |tmp| {
        let out_path = tmp.join(&stem);
        let mut out = File::create(&out_path).map_err(DataError::io(&out_path))?;
        let input = File::open(archive).map_err(DataError::io(archive))?;
        std::io::copy(&mut XzDecoder::new(BufReader::new(input)), &mut out)
            .map_err(|e| corrupt(archive, &e))?;
        Ok(())
    })?;
    Ok(dest.join(&stem))
}

/// Fills `dest` with `unpack` as one atomic folder write unless it is already there; a second
/// process arriving meanwhile waits for the first and reuses its folder.
fn unpack_once(dest: &Path, unpack: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    if dest.is_dir() {
        return Ok(());
    }
    let _lock = npr_fs::FolderLock::wait(dest)?;
    if dest.is_dir() {
        return Ok(());
    }
    npr_fs::write_dir_atomically(dest, unpack)
}

fn corrupt(archive: &Path, e: &std::io::Error) -> DataError {
    DataError::Parse {
        path: archive.to_path_buf(),
        line: 0,
        message: format!(
            "cannot unpack ({e}); the archive is damaged or not xz-compressed: restore it from \
             the shared data"
        ),
    }
}

fn stem_of(archive: &Path, suffix: &str) -> Result<String> {
    let name = archive
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default();
    name.strip_suffix(suffix)
        .filter(|s| !s.is_empty())
        .map(str::to_owned)
        .ok_or_else(|| DataError::InvalidArgument {
            name: "archive",
            message: format!("{} does not end in {suffix}", archive.display()),
        })
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use super::*;

    fn xz(bytes: &[u8]) -> Vec<u8> {
        let mut enc = xz2::write::XzEncoder::new(Vec::new(), 6);
        enc.write_all(bytes).unwrap();
        enc.finish().unwrap()
    }

    #[test]
    fn unpacks_tar_xz_and_xz_once_and_refuses_damaged_archives_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let mut tar = tar::Builder::new(Vec::new());
        let body = b"v 0 0 0\n";
        let mut header = tar::Header::new_gnu();
        header.set_size(body.len() as u64);
        header.set_mode(0o644);
        header.set_cksum();
        tar.append_data(&mut header, "set/a.obj", &body[..])
            .unwrap();
        let archive = dir.path().join("set.tar.xz");
        std::fs::write(&archive, xz(&tar.into_inner().unwrap())).unwrap();
        let cache = dir.path().join("cache");
        let out = unpack_tar_xz(&archive, &cache).unwrap();
        assert_eq!(std::fs::read(out.join("set/a.obj")).unwrap(), body);
        // Unpacked once: a second call reuses the folder even when the archive is gone.
        std::fs::remove_file(&archive).unwrap();
        assert_eq!(unpack_tar_xz(&archive, &cache).unwrap(), out);

        let single = dir.path().join("mesh.obj.xz");
        std::fs::write(&single, xz(body)).unwrap();
        let file = unpack_xz(&single, &cache).unwrap();
        assert_eq!(std::fs::read(&file).unwrap(), body);

        let damaged = dir.path().join("broken.tar.xz");
        std::fs::write(&damaged, b"not xz at all").unwrap();
        let err = unpack_tar_xz(&damaged, &cache).unwrap_err().to_string();
        assert!(
            err.contains("broken.tar.xz") && err.contains("damaged"),
            "{err}"
        );
        assert!(!cache.join("broken").exists());
        assert!(unpack_tar_xz(Path::new("set.zip"), &cache).is_err());
    }
}
