//! `npr`: the command line of npr (see [`npr_cli::Command`] for the subcommands).

use clap::Parser;

/// mimalloc reuses the buffers candle allocates for every op's output instead of mapping fresh
/// pages each time (see the workspace `Cargo.toml`).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> anyhow::Result<()> {
    npr_cli::allocator::keep_freed_memory();
    npr_cli::run(&npr_cli::Cli::parse().command)
}
