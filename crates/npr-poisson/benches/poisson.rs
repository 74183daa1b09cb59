//! Benchmarks of npr-poisson (written in step 3).
fn main() {}
