//! Atomic folder writes: a reader (or a resumed run) sees the old folder or the new one, never
//! a half-written one.
//!
//! Checkpoint folders of the trainer (npr-pipeline), model folders and refinement checkpoints
//! (npr-refine) are all written this way; the functions are generic over the caller's error type
//! so `fill` can fail with it.

use std::path::{Path, PathBuf};

use crate::NetsError;

/// Writes a folder by filling a fresh sibling `.<name>.tmp` with `fill`, syncing it, and renaming
/// it over `dir` (the previous `dir`, if any, is first renamed to `.<name>.old` and removed
/// after the swap). A crash between the two renames leaves `.<name>.old`, which
/// [`recover_dir`] puts back. A failing `fill` leaves `dir` as it was.
pub fn write_dir_atomically<E: From<NetsError>>(
    dir: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let (tmp, old) = siblings(dir)?;
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    fill(&tmp)?;
    for entry in std::fs::read_dir(&tmp).map_err(io(&tmp))? {
        let path = entry.map_err(io(&tmp))?.path();
        std::fs::File::open(&path)
            .and_then(|f| f.sync_all())
            .map_err(io(&path))?;
    }
    recover_dir(dir)?;
    if dir.exists() {
        std::fs::rename(dir, &old).map_err(io(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(io(dir))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(io(&old))?;
    }
    Ok(())
}

/// Restores `dir` from `.<name>.old` when a write was killed between its two renames.
pub fn recover_dir(dir: &Path) -> Result<(), NetsError> {
    let (_, old) = siblings(dir)?;
    if !dir.exists() && old.exists() {
        std::fs::rename(&old, dir).map_err(io(&old))?;
    }
    Ok(())
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> NetsError + '_ {
    move |source| NetsError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn siblings(dir: &Path) -> Result<(PathBuf, PathBuf), NetsError> {
    let name = dir
        .file_name()
        .ok_or_else(|| NetsError::Io {
            path: dir.to_path_buf(),
            source: std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                "a folder written atomically needs a final path component (a name, not `..` or `/`)",
            ),
        })?
        .to_string_lossy()
        .into_owned();
    let parent = dir.parent().unwrap_or(Path::new("."));
    Ok((
        parent.join(format!(".{name}.tmp")),
        parent.join(format!(".{name}.old")),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> Result<(), NetsError> {
        std::fs::write(dir.join(name), text).map_err(io(dir))
    }

    #[test]
    fn replaces_and_recovers() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("model");
        write_dir_atomically(&dir, |t| write(t, "a", "1")).unwrap();
        write_dir_atomically(&dir, |t| write(t, "b", "2")).unwrap();
        assert!(!dir.join("a").exists());
        assert_eq!(std::fs::read_to_string(dir.join("b")).unwrap(), "2");
        // A failing fill leaves the previous folder untouched.
        let err = write_dir_atomically(&dir, |_| Err(NetsError::InvalidConfig("fails".into())));
        assert!(err.is_err());
        assert_eq!(std::fs::read_to_string(dir.join("b")).unwrap(), "2");
        // Killed between the renames: the old folder comes back.
        std::fs::rename(&dir, root.path().join(".model.old")).unwrap();
        recover_dir(&dir).unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("b")).unwrap(), "2");
    }
}
