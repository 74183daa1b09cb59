//! What the end-to-end tests of the `npr` binary share.

use std::process::{Command, Output};

/// Runs the `npr` binary with `args` to completion, without backtraces in its error output (the
/// environment may ask for them; the tests read the error text).
pub fn npr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_npr"))
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap()
}
