//! Atomic folder writes: a reader (or a resumed run) sees the old folder or the new one, never
//! a half-written one.

use std::path::{Path, PathBuf};

use crate::{PipelineError, Result};

/// Writes a folder by filling a fresh sibling `.<name>.tmp` with `fill`, syncing it, and renaming
/// it over `dir` (the previous `dir`, if any, is first renamed to `.<name>.old` and removed
/// after the swap). A crash between the two renames leaves `.<name>.old`, which
/// [`recover_dir`] puts back.
pub fn write_dir_atomically(dir: &Path, fill: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let (tmp, old) = siblings(dir)?;
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(PipelineError::io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(PipelineError::io(&tmp))?;
    fill(&tmp)?;
    for entry in std::fs::read_dir(&tmp).map_err(PipelineError::io(&tmp))? {
        let path = entry.map_err(PipelineError::io(&tmp))?.path();
        std::fs::File::open(&path)
            .and_then(|f| f.sync_all())
            .map_err(PipelineError::io(&path))?;
    }
    recover_dir(dir)?;
    if dir.exists() {
        std::fs::rename(dir, &old).map_err(PipelineError::io(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(PipelineError::io(dir))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(PipelineError::io(&old))?;
    }
    Ok(())
}

/// Restores `dir` from `.<name>.old` when a write was killed between its two renames.
pub fn recover_dir(dir: &Path) -> Result<()> {
    let (_, old) = siblings(dir)?;
    if !dir.exists() && old.exists() {
        std::fs::rename(&old, dir).map_err(PipelineError::io(&old))?;
    }
    Ok(())
}

fn siblings(dir: &Path) -> Result<(PathBuf, PathBuf)> {
    let name = dir
        .file_name()
        .ok_or_else(|| PipelineError::InvalidArgument {
            name: "folder",
            message: format!("{} has no final component", dir.display()),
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

    #[test]
    fn replaces_and_recovers() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("model");
        write_dir_atomically(&dir, |t| {
            std::fs::write(t.join("a"), "1").map_err(PipelineError::io(t))
        })
        .unwrap();
        write_dir_atomically(&dir, |t| {
            std::fs::write(t.join("b"), "2").map_err(PipelineError::io(t))
        })
        .unwrap();
        assert!(!dir.join("a").exists());
        assert_eq!(std::fs::read_to_string(dir.join("b")).unwrap(), "2");
        // A failing fill leaves the previous folder untouched.
        let err = write_dir_atomically(&dir, |_| {
            Err(PipelineError::InvalidArgument {
                name: "x",
                message: "fails".into(),
            })
        });
        assert!(err.is_err());
        assert_eq!(std::fs::read_to_string(dir.join("b")).unwrap(), "2");
        // Killed between the renames: the old folder comes back.
        std::fs::rename(&dir, root.path().join(".model.old")).unwrap();
        recover_dir(&dir).unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("b")).unwrap(), "2");
    }
}
