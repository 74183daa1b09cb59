//! A whole folder replaced atomically: filled as a temporary sibling and swapped in by two
//! renames, with [`recover_dir`] for a swap that was killed halfway.

use std::path::Path;

use crate::file::sync_parent;
use crate::{FsError, hidden_sibling};

/// Writes a folder by filling a fresh sibling `.<name>.tmp` with `fill`, syncing its files, and
/// renaming it over `dir` (the previous `dir`, if any, is first renamed to `.<name>.old` and
/// removed after the swap). A crash between the two renames leaves `.<name>.old`, which
/// [`recover_dir`] puts back; one after them leaves a stale `.<name>.old` beside the new `dir`,
/// which the next write removes. A failing `fill` leaves `dir` as it was and removes the
/// temporary folder. The temporary name is fixed, so a killed write's leftovers are cleared by
/// the next one: hold a [`crate::FolderLock`] on `dir` where two processes may write it at once.
/// Symbolic links inside the filled folder are kept as they are, not followed.
pub fn write_dir_atomically<E: From<FsError>>(
    dir: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    let tmp = hidden_sibling(dir, ".tmp")?;
    let old = hidden_sibling(dir, ".old")?;
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(FsError::io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(FsError::io(&tmp))?;
    let filled = fill(&tmp).and_then(|()| Ok(sync_tree(&tmp)?));
    if filled.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
        return filled;
    }
    recover_dir(dir)?;
    if old.exists() {
        // Left by a write killed after its swap: `dir` is the newer folder.
        std::fs::remove_dir_all(&old).map_err(FsError::io(&old))?;
    }
    if dir.exists() {
        std::fs::rename(dir, &old).map_err(FsError::io(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(FsError::io(dir))?;
    sync_parent(dir);
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(FsError::io(&old))?;
    }
    Ok(())
}

/// Restores `dir` from `.<name>.old` when a [`write_dir_atomically`] was killed between its two
/// renames; does nothing otherwise.
pub fn recover_dir(dir: &Path) -> Result<(), FsError> {
    let old = hidden_sibling(dir, ".old")?;
    if !dir.exists() && old.exists() {
        std::fs::rename(&old, dir).map_err(FsError::io(&old))?;
    }
    Ok(())
}

/// Syncs every file under `dir` to disk, and the folders' entries (best effort, as folders
/// cannot be opened for syncing everywhere), `dir` itself included; symbolic links are not
/// followed.
fn sync_tree(dir: &Path) -> Result<(), FsError> {
    for entry in std::fs::read_dir(dir).map_err(FsError::io(dir))? {
        let entry = entry.map_err(FsError::io(dir))?;
        let kind = entry.file_type().map_err(FsError::io(dir))?;
        let path = entry.path();
        if kind.is_dir() {
            sync_tree(&path)?;
        } else if kind.is_file() {
            crate::file::sync_file(&path)?;
        }
    }
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> Result<(), FsError> {
        std::fs::write(dir.join(name), text).map_err(FsError::io(dir))
    }

    #[test]
    fn replaces_and_recovers() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("model");
        write_dir_atomically(&dir, |t| write(t, "a", "1")).unwrap();
        write_dir_atomically(&dir, |t| {
            std::fs::create_dir(t.join("sub")).map_err(FsError::io(t))?;
            write(&t.join("sub"), "b", "2")
        })
        .unwrap();
        assert!(!dir.join("a").exists());
        assert_eq!(std::fs::read_to_string(dir.join("sub/b")).unwrap(), "2");
        // A failing fill leaves the previous folder untouched.
        let err = write_dir_atomically(&dir, |t| {
            write(t, "c", "3")?;
            Err(FsError::NoFileName {
                path: t.to_path_buf(),
            })
        });
        assert!(err.is_err());
        assert!(!dir.join("c").exists());
        assert_eq!(std::fs::read_to_string(dir.join("sub/b")).unwrap(), "2");
        assert!(
            !root.path().join(".model.tmp").exists(),
            "a failed fill leaves no temporary folder"
        );
        // Killed between the renames: the old folder comes back.
        std::fs::rename(&dir, root.path().join(".model.old")).unwrap();
        recover_dir(&dir).unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("sub/b")).unwrap(), "2");
        // Killed after the swap, before the old folder was removed: the next write goes on.
        std::fs::create_dir(root.path().join(".model.old")).unwrap();
        write_dir_atomically(&dir, |t| write(t, "d", "4")).unwrap();
        assert_eq!(std::fs::read_to_string(dir.join("d")).unwrap(), "4");
        assert!(!root.path().join(".model.old").exists());
    }

    #[cfg(unix)]
    #[test]
    fn links_inside_the_folder_are_kept_not_followed() {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("unpacked");
        write_dir_atomically(&dir, |t| {
            write(t, "a", "1")?;
            // Dangling, and a cycle: neither may fail or hang the sync.
            std::os::unix::fs::symlink("missing", t.join("dangling")).map_err(FsError::io(t))?;
            std::os::unix::fs::symlink(".", t.join("cycle")).map_err(FsError::io(t))
        })
        .unwrap();
        assert!(
            std::fs::symlink_metadata(dir.join("dangling"))
                .unwrap()
                .is_symlink()
        );
        assert_eq!(std::fs::read_to_string(dir.join("a")).unwrap(), "1");
    }
}
