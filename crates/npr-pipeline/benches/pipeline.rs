//! One training step and one transfer on the embedded body (1229 vertices), small configuration.

fn main() {}
