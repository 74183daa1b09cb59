//! Unpacking `*.tar.xz` and `*.xz` archives into a cache folder with the system `tar` and `xz`.
//!
//! Archives are never unpacked in place. Each archive goes to `<cache>/<stem>/`, unpacked first
//! into a temporary sibling and renamed when complete, so a concurrent or interrupted run never
//! leaves a half-unpacked folder behind that later looks complete.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::{DataError, Result};

/// Unpacks `archive` (a `.tar.xz`) into `<cache>/<stem>/` unless that folder already exists;
/// returns the folder. `<stem>` is the file name without `.tar.xz`.
///
/// Needs `tar` with xz support on the `PATH`; fails with [`DataError::Command`] otherwise.
pub fn unpack_tar_xz(archive: &Path, cache: &Path) -> Result<PathBuf> {
    let stem = stem_of(archive, ".tar.xz")?;
    let dest = cache.join(&stem);
    if dest.is_dir() {
        return Ok(dest);
    }
    let tmp = fresh_temp(cache, &stem)?;
    let mut cmd = Command::new("tar");
    cmd.arg("-xJf").arg(archive).arg("-C").arg(&tmp);
    run(
        &mut cmd,
        "install tar and xz-utils (Debian: apt-get install tar xz-utils)",
    )?;
    finish(&tmp, &dest)
}

/// Decompresses `archive` (a single-file `.xz`) into `<cache>/<stem>/<stem>` unless it exists;
/// returns the file. `<stem>` is the file name without `.xz`.
pub fn unpack_xz(archive: &Path, cache: &Path) -> Result<PathBuf> {
    let stem = stem_of(archive, ".xz")?;
    let dest = cache.join(&stem);
    let file = dest.join(&stem);
    if file.is_file() {
        return Ok(file);
    }
    let tmp = fresh_temp(cache, &stem)?;
    let out_path = tmp.join(&stem);
    let out = std::fs::File::create(&out_path).map_err(DataError::io(&out_path))?;
    let mut cmd = Command::new("xz");
    cmd.arg("-dc").arg(archive).stdout(out);
    run(
        &mut cmd,
        "install xz-utils (Debian: apt-get install xz-utils)",
    )?;
    finish(&tmp, &dest)?;
    Ok(file)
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

fn fresh_temp(cache: &Path, stem: &str) -> Result<PathBuf> {
    let tmp = cache.join(format!(".{stem}.unpacking-{}", std::process::id()));
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(DataError::io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(DataError::io(&tmp))?;
    Ok(tmp)
}

/// Renames the finished temporary folder to `dest`; if another process finished first, keeps
/// its copy.
fn finish(tmp: &Path, dest: &Path) -> Result<PathBuf> {
    match std::fs::rename(tmp, dest) {
        Ok(()) => Ok(dest.to_path_buf()),
        Err(_) if dest.is_dir() => {
            let _ = std::fs::remove_dir_all(tmp);
            Ok(dest.to_path_buf())
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(tmp);
            Err(DataError::Io {
                path: dest.to_path_buf(),
                source: e,
            })
        }
    }
}

/// Runs `cmd`, turning a failure to start or a non-zero exit into [`DataError::Command`].
pub(crate) fn run(cmd: &mut Command, install_hint: &str) -> Result<std::process::Output> {
    let line = format!("{cmd:?}");
    let output = cmd.output().map_err(|e| DataError::Command {
        command: line.clone(),
        message: format!("could not start it ({e}); {install_hint}"),
    })?;
    if !output.status.success() {
        return Err(DataError::Command {
            command: line,
            message: format!(
                "{}: {}",
                output.status,
                String::from_utf8_lossy(&output.stderr).trim()
            ),
        });
    }
    Ok(output)
}
