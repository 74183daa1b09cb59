//! Project automation for npr: `cargo xtask <task>`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use npr_geom::io::gltf::GltfAsset;
use npr_geom::io::obj::write_obj;
use npr_geom::{CleanOptions, clean};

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
}

fn main() -> Result<()> {
    match Cli::parse().task {
        Task::ExportGoldenMeshes => export_golden_meshes(),
    }
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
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
