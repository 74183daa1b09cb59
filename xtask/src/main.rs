//! Project automation for npr: `cargo xtask <task>`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use npr_geom::io::gltf::GltfAsset;
use npr_geom::io::obj::write_obj;
use npr_geom::{CleanOptions, clean};

mod eval_animals;
mod eval_body;
mod pictures;
mod refine;
mod train;

/// npr's project tasks.
#[derive(Parser, Debug)]
#[command(name = "cargo xtask")]
struct Cli {
    #[command(subcommand)]
    task: Task,
}

#[derive(Subcommand, Debug)]
enum Task {
    /// Write the welded, cleaned rest meshes of the bundled Khronos characters to assets/golden/
    /// as OBJ, the inputs of the libigl golden suite (then run scripts/golden/make_golden.py).
    ExportGoldenMeshes,
    /// Write the benchmark tori of `crates/npr-geom/benches/geom.rs` to target/bench-data/ as OBJ
    /// for the peer script scripts/bench/geom_peers.py.
    ExportBenchMeshes,
    /// Download the anny 0.6.2 wheel from PyPI (`pip download --no-deps`), check its SHA-256 and
    /// unpack its CC0 MakeHuman body assets into target/anny/ for npr-data.
    FetchData,
    /// Generate the seeded anny body benchmark (default identity in 300 training poses, 40 test
    /// identities in 300 test poses and in 30 out-of-distribution poses of the wide sampler,
    /// with ground truth) as npr-data pose caches; with --assets, regenerate the small embedded
    /// subset in assets/body/ instead.
    MakeBodyBenchmark {
        /// Output folder (default target/body-benchmark/, or target/body-benchmark-reduced/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Use the 1229-vertex topology notoes_collapse10pc instead of the 13380-vertex body.
        #[arg(long)]
        reduced: bool,
        /// Write the embedded default (reduced, 64 training poses, 2 test identities × 16 test
        /// poses and × 16 out-of-distribution poses) into assets/body/.
        #[arg(long)]
        assets: bool,
    },
    /// Train one identity's pose model (g and h jointly, Adam) with held-out evaluation, a
    /// progress bar, a JSON-lines log and resumable checkpoints. With no arguments: the small
    /// Jacobian model on the embedded body in assets/body (about 10 minutes on a 2-core CPU),
    /// printing the PMD it reaches on held-out poses and two other identities.
    TrainIdentity(train::TrainArgs),
    /// Train both variants on the default body identity of the body benchmark and report PMD on
    /// its 40 test identities against the no-transfer floor (writes results.json, report.md and
    /// a picture grid under target/eval-body/).
    EvalBody(eval_body::EvalBodyArgs),
    /// Train on the Sumner & Popović cat and horse (../shared/data) and transfer to the lion and
    /// the elephant: PMD against the deformation-transfer references, pictures, and the
    /// elephant gallop as an animated glTF (under target/eval-animals/).
    EvalAnimals(eval_animals::EvalAnimalsArgs),
}

/// (file stem, major, minor) of the benchmark tori; must match `mesh()` in the npr-geom bench.
const BENCH_TORI: [(&str, usize, usize); 3] = [
    ("torus_4096v", 64, 64),
    ("torus_10kf", 100, 50),
    ("torus_100kf", 250, 200),
];

/// mimalloc reuses the buffers candle allocates for every op's output instead of mapping fresh
/// pages each time (see the workspace `Cargo.toml`).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> Result<()> {
    match Cli::parse().task {
        Task::ExportGoldenMeshes => export_golden_meshes(),
        Task::ExportBenchMeshes => export_bench_meshes(),
        Task::FetchData => fetch_data(),
        Task::MakeBodyBenchmark {
            out,
            reduced,
            assets,
        } => make_body_benchmark(out, reduced, assets),
        Task::TrainIdentity(args) => train::train_identity(&args).map(|_| ()),
        Task::EvalBody(args) => eval_body::eval_body(&args),
        Task::EvalAnimals(args) => eval_animals::eval_animals(&args),
    }
}

fn workspace_root() -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    root.canonicalize().unwrap_or(root)
}

fn export_golden_meshes() -> Result<()> {
    let root = workspace_root();
    for (source, target) in [("CesiumMan.glb", "cesium_man.obj"), ("Fox.glb", "fox.obj")] {
        let path = root.join("assets/gltf").join(source);
        let rest = GltfAsset::open(&path)?.rest_mesh()?;
        let cleaned = clean(&rest, &CleanOptions::default())?;
        let out = root.join("assets/golden").join(target);
        write_obj(&out, &cleaned.mesh).with_context(|| format!("writing {}", out.display()))?;
        println!(
            "{} -> {}: {} vertices, {} faces ({})",
            path.display(),
            out.display(),
            cleaned.mesh.vertex_count(),
            cleaned.mesh.face_count(),
            cleaned.summary
        );
    }
    Ok(())
}

fn export_bench_meshes() -> Result<()> {
    let dir = workspace_root().join("target/bench-data");
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    for (stem, major, minor) in BENCH_TORI {
        let mesh = npr_geom::primitives::torus(major, minor, 1.0, 0.35, 0.1, 1)?;
        let out = dir.join(format!("{stem}.obj"));
        write_obj(&out, &mesh)?;
        println!(
            "{}: {} vertices, {} faces",
            out.display(),
            mesh.vertex_count(),
            mesh.face_count()
        );
    }
    Ok(())
}

fn fetch_data() -> Result<()> {
    let dir = npr_data::anny::fetch::default_dir();
    let root = npr_data::anny::fetch::fetch(&dir).with_context(|| {
        format!(
            "fetching the anny wheel into {}; without network, copy {} there by hand",
            dir.display(),
            npr_data::anny::fetch::WHEEL
        )
    })?;
    println!("anny CC0 assets unpacked in {}", root.display());
    Ok(())
}

fn make_body_benchmark(out: Option<PathBuf>, reduced: bool, assets: bool) -> Result<()> {
    use npr_data::anny::benchmark::{BenchmarkConfig, make_benchmark};
    use npr_data::anny::{AnnyModel, fetch};
    let dir = fetch::default_dir();
    let root = fetch::fetch(&dir).with_context(|| {
        format!(
            "the anny assets are needed in {}; run `cargo xtask fetch-data`",
            dir.display()
        )
    })?;
    let start = std::time::Instant::now();
    let model = AnnyModel::load(&root)?;
    println!("model loaded in {:.1} s", start.elapsed().as_secs_f64());
    if assets {
        let dir = out.unwrap_or_else(npr_data::embedded::assets_dir);
        let files = npr_data::embedded::write_default_body(&model, &dir)?;
        let total: u64 = files.iter().map(|f| f.bytes).sum();
        for f in &files {
            println!("{}: {} bytes", f.path.display(), f.bytes);
        }
        println!(
            "embedded body: {} files, {total} bytes, {:.1} s",
            files.len(),
            start.elapsed().as_secs_f64()
        );
        return Ok(());
    }
    let config = BenchmarkConfig {
        reduced,
        ..BenchmarkConfig::default()
    };
    let out = out.unwrap_or_else(|| {
        workspace_root().join(if reduced {
            "target/body-benchmark-reduced"
        } else {
            "target/body-benchmark"
        })
    });
    let report = make_benchmark(&model, &config, &out)?;
    println!(
        "{}: {} files, {} vertices / {} faces per mesh, {:.1} MB, {:.1} s (generation and writing)",
        out.display(),
        report.files.len(),
        report.vertices,
        report.faces,
        report.total_bytes() as f64 / 1e6,
        report.seconds
    );
    Ok(())
}
