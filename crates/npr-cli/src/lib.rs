//! The parts of the `npr` command line that the repository's `cargo xtask` drivers share:
//! `npr train` ([`train`]), which `cargo xtask train-identity` runs with the workspace's
//! default output folder, and the picture grids of transfers ([`pictures`]).

pub mod pictures;
pub mod train;
