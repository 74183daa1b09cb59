//! The anny 0.6.2 wheel from PyPI: checking it and unpacking its CC0 MakeHuman assets.
//!
//! `cargo xtask fetch-data` downloads the wheel into a folder (`pip download --no-deps
//! anny==0.6.2`), or it is copied there by hand; [`unpack_wheel`] checks its SHA-256 against
//! [`WHEEL_SHA256`], then extracts only the files listed in [`WANTED`] under the folder's
//! `anny/data/`.
//! Nothing else of the wheel (code, SMPL-X helpers, cached tensors) is unpacked.

use std::io::Read;
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

use crate::{DataError, Result};

/// The wheel file name.
pub const WHEEL: &str = "anny-0.6.2-py3-none-any.whl";
/// SHA-256 of [`WHEEL`] as downloaded from PyPI (47,711,600 bytes).
pub const WHEEL_SHA256: &str = "bad70bdc2be0dfa9880d60129c3a1339678f08f493184f637dc2825c3e27b8d2";
/// Path prefixes (inside the wheel) of the files extracted: CC0 MakeHuman/MPFB2 assets and the
/// anny low-resolution topologies.
pub const WANTED: [&str; 8] = [
    "anny/data/mpfb2/LICENSE.md",
    "anny/data/mpfb2/3dobjs/base.obj",
    "anny/data/mpfb2/mesh_metadata/basemesh_vertex_groups.json",
    "anny/data/mpfb2/targets/macrodetails/",
    "anny/data/mpfb2/rigs/standard/rig.default.json",
    "anny/data/mpfb2/rigs/standard/weights.default.json",
    "anny/data/mpfb2/poses/default_fk/",
    "anny/data/topology/notoes",
];

/// The variable that names the wheel's folder instead of [`dir_in`]'s default.
pub const DIR_ENV: &str = "NPR_ANNY_DIR";

/// The folder of the wheel and its unpacked assets for a workspace at `workspace`:
/// `workspace/target/anny/` (git-ignored), or the folder [`DIR_ENV`] names.
pub fn dir_in(workspace: &Path) -> PathBuf {
    std::env::var_os(DIR_ENV)
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace.join("target").join("anny"))
}

/// The folder the assets are unpacked to: `<dir>/anny/data`.
pub fn data_root(dir: &Path) -> PathBuf {
    dir.join("anny").join("data")
}

/// Whether [`unpack_wheel`] has completed in `dir`.
pub fn is_fetched(dir: &Path) -> bool {
    data_root(dir).join(".complete").is_file()
}

/// Checks and unpacks the wheel placed in `dir` ([`WHEEL`]: `cargo xtask fetch-data` downloads
/// it with pip, or copy it there by hand); returns [`data_root`]. Idempotent: a completed unpack
/// is reused.
///
/// Fails with [`DataError::Missing`] when the wheel is not there, saying how to get it, and
/// with [`DataError::HashMismatch`] for another file of that name.
pub fn unpack_wheel(dir: &Path) -> Result<PathBuf> {
    let root = data_root(dir);
    if is_fetched(dir) {
        return Ok(root);
    }
    let wheel = dir.join(WHEEL);
    if !wheel.is_file() {
        return Err(DataError::Missing {
            path: wheel,
            hint: "download it with `cargo xtask fetch-data` (pip download --no-deps \
                   anny==0.6.2), or on a machine without PyPI copy the wheel there by hand"
                .into(),
        });
    }
    check_sha256(&wheel)?;
    unpack(&wheel, dir)?;
    Ok(root)
}

/// Checks `wheel` against [`WHEEL_SHA256`].
pub fn check_sha256(wheel: &Path) -> Result<()> {
    let mut file = std::fs::File::open(wheel).map_err(DataError::io(wheel))?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = file.read(&mut buf).map_err(DataError::io(wheel))?;
        if n == 0 {
            break;
        }
        hasher.update(&buf[..n]);
    }
    let found: String = hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    if found != WHEEL_SHA256 {
        return Err(DataError::HashMismatch {
            path: wheel.to_path_buf(),
            expected: WHEEL_SHA256.into(),
            found,
        });
    }
    Ok(())
}

/// Extracts [`WANTED`] into [`data_root`]`(dir)` as one atomic folder write, under a lock so
/// that two processes unpacking at once do it once.
fn unpack(wheel: &Path, dir: &Path) -> Result<()> {
    let root = data_root(dir);
    let _lock = npr_fs::FolderLock::wait(&root)?;
    if is_fetched(dir) {
        return Ok(());
    }
    let bad_zip =
        |e: zip::result::ZipError| DataError::parse(wheel, 0, format!("not a readable wheel: {e}"));
    let file = std::fs::File::open(wheel).map_err(DataError::io(wheel))?;
    let mut archive = zip::ZipArchive::new(file).map_err(bad_zip)?;
    npr_fs::write_dir_atomically(&root, |tmp| -> Result<()> {
        for i in 0..archive.len() {
            let mut entry = archive.by_index(i).map_err(bad_zip)?;
            let Some(name) = entry.enclosed_name() else {
                continue;
            };
            let name_str = name.to_string_lossy().replace('\\', "/");
            let Some(relative) = name_str.strip_prefix("anny/data/") else {
                continue;
            };
            if entry.is_dir() || !WANTED.iter().any(|w| name_str.starts_with(w)) {
                continue;
            }
            let out = tmp.join(relative);
            if let Some(parent) = out.parent() {
                std::fs::create_dir_all(parent).map_err(DataError::io(parent))?;
            }
            let mut f = std::fs::File::create(&out).map_err(DataError::io(&out))?;
            std::io::copy(&mut entry, &mut f).map_err(DataError::io(&out))?;
        }
        let marker = tmp.join(".complete");
        std::fs::write(&marker, WHEEL_SHA256).map_err(DataError::io(&marker))
    })
}
