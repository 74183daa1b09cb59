//! Property tests of the atomic writes: whatever was written last is what is read, and a write
//! that fails part way changes nothing.

use npr_fs::{FsError, write_bytes_atomically, write_dir_atomically, write_file_atomically};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// A sequence of writes, some failing after writing part of their content: the file holds
    /// the last successful write's bytes, and only the file is in its folder.
    #[test]
    fn the_last_successful_write_is_what_is_read(
        writes in proptest::collection::vec(
            (proptest::collection::vec(any::<u8>(), 0..2048), any::<bool>()), 1..8)
    ) {
        let root = tempfile::tempdir().unwrap();
        let path = root.path().join("file.bin");
        let mut expected: Option<Vec<u8>> = None;
        for (bytes, fails) in &writes {
            let result = write_file_atomically(&path, |tmp| {
                std::fs::write(tmp, &bytes[..bytes.len() / 2]).map_err(FsError::io(tmp))?;
                if *fails {
                    return Err(FsError::NoFileName { path: tmp.to_path_buf() });
                }
                std::fs::write(tmp, bytes).map_err(FsError::io(tmp))
            });
            prop_assert_eq!(result.is_err(), *fails);
            if !fails {
                expected = Some(bytes.clone());
            }
            prop_assert_eq!(std::fs::read(&path).ok(), expected.clone());
            let entries = std::fs::read_dir(root.path()).unwrap().count();
            prop_assert_eq!(entries, usize::from(expected.is_some()));
        }
    }

    /// A folder written file by file: after each successful write it holds exactly the files of
    /// that write; after a failed one, the previous write's.
    #[test]
    fn a_folder_holds_exactly_the_last_successful_writes_files(
        writes in proptest::collection::vec(
            (proptest::collection::btree_set("[a-z]{1,6}", 0..5), any::<bool>()), 1..6)
    ) {
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("model");
        let mut expected: Option<Vec<String>> = None;
        for (names, fails) in &writes {
            let result = write_dir_atomically(&dir, |tmp| {
                for name in names {
                    write_bytes_atomically(&tmp.join(name), name.as_bytes())?;
                }
                if *fails {
                    return Err(FsError::NoFileName { path: tmp.to_path_buf() });
                }
                Ok(())
            });
            prop_assert_eq!(result.is_err(), *fails);
            if !fails {
                expected = Some(names.iter().cloned().collect());
            }
            let found = std::fs::read_dir(&dir).ok().map(|entries| {
                let mut names: Vec<String> = entries
                    .map(|e| e.unwrap().file_name().into_string().unwrap())
                    .collect();
                names.sort();
                names
            });
            prop_assert_eq!(&found, &expected);
            for name in found.iter().flatten() {
                prop_assert_eq!(std::fs::read(dir.join(name)).unwrap(), name.as_bytes());
            }
        }
    }
}
