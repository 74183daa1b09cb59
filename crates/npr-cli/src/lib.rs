//! The `npr` command line as a library: [`Cli`] parses it and [`run`] runs it (the `npr`
//! binary is these two calls); `cargo xtask train-identity` calls [`train`] with the
//! workspace's default output folder, and the fuzz suite parses mutated command lines.
//!
//! Subcommands: `train`, one identity's pose model (g and h) from a pose set, `report`, a geometry report that exercises the whole geometry kernel on real
//! meshes (loading, validation, cleaning, normalization, the differential operators with a
//! consistency check between them, face Jacobians of animated frames, farthest-point keypoints;
//! with no mesh given it runs on the characters bundled in `assets/`), `render`, PNG images
//! of meshes and animation clips from several views, `transfer`, poses and motion
//! sequences of a trained model's source identity moved onto new target templates,
//! `refine`, the per-identity refinement α of a model fitted for target templates, and
//! `train-diffusion` / `generate`, new poses sampled from a per-identity diffusion model.
//!
//! ```
//! use clap::Parser;
//! use npr_cli::{Cli, Command};
//!
//! // `npr train` on the embedded body, as a user types it (parsed only: running it trains).
//! let cli = Cli::try_parse_from(["npr", "train", "--steps", "300", "--seed", "3"])?;
//! let Command::Train(args) = &cli.command else {
//!     panic!("parsed as {:?}", cli.command)
//! };
//! assert_eq!((args.steps, args.seed, args.poses.as_ref()), (Some(300), 3, None));
//! // A typo is refused with clap's message naming the flag.
//! let err = Cli::try_parse_from(["npr", "train", "--stpes", "300"]).unwrap_err();
//! assert!(err.to_string().contains("--stpes"), "{err}");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

pub mod allocator;
pub mod device;
pub mod generate;
pub mod pictures;
pub mod protocol;
pub mod refine;
pub mod render;
pub mod report;
pub mod train;
pub mod train_diffusion;
pub mod transfer;

/// `npr --version`: the crate version and whether this build can run on a GPU, so a binary
/// copied to a GPU machine (scripts/cuda/train-paper.sh prints it) says what it is.
#[cfg(feature = "cuda")]
const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (cuda)");
#[cfg(not(feature = "cuda"))]
const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (cpu only)");

/// Neural pose representation: learn, transfer and generate poses of 3D meshes.
#[derive(Parser, Debug)]
#[command(name = "npr", version = VERSION, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands of `npr`.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Train one identity's pose model (g and h jointly, Adam) from a pose set: a folder of OBJ
    /// poses, a glTF/GLB with animation clips or a .poseset(.gz) cache; with none given, the
    /// embedded body. Held-out evaluation, a JSON lines log, checkpoints a killed run resumes
    /// from bit for bit, the model in `<out>/model/` (what `npr transfer --model` reads).
    Train(train::TrainArgs),
    /// Inspect meshes: defects, cleaning, normalization, operators, keypoints and, for animated
    /// glTF files, how far each clip moves the mesh. Writes the cleaned, normalized meshes and
    /// their keypoints as OBJ files.
    Report(report::ReportArgs),
    /// Render meshes to a PNG: shaded views side by side, back faces tinted, optionally a
    /// wireframe and the frames of an animation clip.
    Render(render::RenderArgs),
    /// Transfer poses and motion sequences of a trained model's source identity to new target
    /// templates: OBJ files in the target's own frame, animated glTF (morph targets) for
    /// sequences, optional PNG previews.
    Transfer(transfer::TransferArgs),
    /// Fit the per-identity refinement α (paper Sec. 3.4) of a model for target templates, with
    /// g and h frozen, from the source's training poses; stored in the model folder's
    /// `refined/<target>/` and used by `npr transfer --refine`.
    Refine(refine::RefineArgs),
    /// Train the cascaded diffusion model (paper Sec. 3.5) of a model's source identity on the
    /// latents of its training poses; stored in the model folder's `diffusion/`.
    TrainDiffusion(train_diffusion::TrainDiffusionArgs),
    /// Generate new poses with a model's diffusion model and put them on target templates: OBJ
    /// files, a PNG grid and optionally a GLB per target.
    Generate(generate::GenerateArgs),
}

/// Runs one parsed command line, as the `npr` binary does.
pub fn run(command: &Command) -> Result<()> {
    match command {
        Command::Train(args) => train::train_identity(args, Path::new("npr-train")).map(|_| ()),
        Command::Report(args) => report::run(args),
        Command::Render(args) => render::run(args),
        Command::Transfer(args) => transfer::run(args),
        Command::Refine(args) => refine::run(args),
        Command::TrainDiffusion(args) => train_diffusion::run(args),
        Command::Generate(args) => generate::run(args),
    }
}

/// Runs `f`, returning its value and the elapsed milliseconds.
fn timed<T>(f: impl FnOnce() -> T) -> (T, f64) {
    let t = Instant::now();
    let v = f();
    (v, t.elapsed().as_secs_f64() * 1e3)
}

/// Creates `dir` and its parents, with the path in the error.
fn ensure_dir(dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output folder {}", dir.display()))
}
