//! Shared by the anny test binaries.

use std::sync::OnceLock;

use npr_data::anny::{AnnyModel, fetch};

/// The anny body model, loaded once per test binary; `None` (with a message) when
/// `cargo xtask fetch-data` has not unpacked it in target/anny/.
pub fn model() -> Option<&'static AnnyModel> {
    static MODEL: OnceLock<Option<AnnyModel>> = OnceLock::new();
    MODEL
        .get_or_init(|| {
            let dir =
                fetch::dir_in(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
            if !fetch::is_fetched(&dir) {
                eprintln!(
                    "skipping: anny assets absent in {} (run `cargo xtask fetch-data`)",
                    dir.display()
                );
                return None;
            }
            Some(AnnyModel::load(fetch::data_root(&dir)).unwrap())
        })
        .as_ref()
}
