//! The workspace as others see it: the crate graph that docs/architecture.md draws is the one the
//! Cargo.toml files declare, and a crate builds from a project outside the workspace.

use std::path::{Path, PathBuf};
use std::process::Command;

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .canonicalize()
        .expect("the workspace root exists")
}

fn cargo() -> Command {
    Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()))
}

#[test]
fn architecture_doc_draws_the_crate_graph_of_the_manifests() {
    let root = workspace_root();
    let output = cargo()
        .args([
            "metadata",
            "--no-deps",
            "--offline",
            "--format-version",
            "1",
        ])
        .current_dir(&root)
        .output()
        .expect("cargo runs");
    assert!(
        output.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let metadata: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let graph = npr_tests::crate_graph(&metadata);
    let doc = std::fs::read_to_string(root.join("docs/architecture.md")).unwrap();
    assert!(
        doc.contains(&graph),
        "docs/architecture.md does not hold the crate graph of the Cargo.toml files; replace its \
         mermaid block with:\n\n{graph}"
    );
}

/// A project outside the workspace that depends on npr-io (and so npr-geom) by path, with the
/// workspace's lock file so the build needs no network: it must build and run.
#[test]
fn a_crate_builds_and_runs_from_a_project_outside_the_workspace() {
    let root = workspace_root();
    let project = tempfile::tempdir().unwrap();
    let dir = project.path();
    std::fs::create_dir_all(dir.join("src")).unwrap();
    std::fs::write(
        dir.join("Cargo.toml"),
        format!(
            "[package]\nname = \"outside\"\nversion = \"0.0.0\"\nedition = \"2024\"\n\n\
             [dependencies]\nnpr-io = {{ path = {:?} }}\nnpr-geom = {{ path = {:?} }}\n",
            root.join("crates/npr-io"),
            root.join("crates/npr-geom")
        ),
    )
    .unwrap();
    std::fs::write(
        dir.join("src/main.rs"),
        r#"fn main() {
    let mesh = npr_geom::primitives::torus(12, 6, 1.0, 0.3, 0.0, 0).unwrap();
    let path = std::env::temp_dir().join(format!("outside-{}.obj", std::process::id()));
    npr_io::obj::write_obj(&path, &mesh).unwrap();
    let back = npr_io::open_mesh(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    let l = npr_geom::ops::cotmatrix(&back).unwrap();
    println!("{} faces, L {} by {}", back.face_count(), l.rows(), l.cols());
}
"#,
    )
    .unwrap();
    std::fs::copy(root.join("Cargo.lock"), dir.join("Cargo.lock")).unwrap();
    let output = cargo()
        .args(["run", "--offline", "--quiet"])
        .current_dir(dir)
        // Its own target folder, reused between runs, apart from the workspace's build lock.
        .env("CARGO_TARGET_DIR", root.join("target/outside-project"))
        .env_remove("RUSTFLAGS")
        .output()
        .expect("cargo runs");
    assert!(
        output.status.success(),
        "building the outside project failed:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(
        String::from_utf8_lossy(&output.stdout).trim(),
        "144 faces, L 72 by 72"
    );
}
