//! `npr report`: the geometry report.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use npr_data::{InputKind, PoseFileOptions, input_stem, open_poses};
use npr_geom::normalize::normalize_unit_cube;
use npr_geom::ops::{
    FaceGradients, FaceJacobians, GradLayout, MassKind, cotmatrix, double_area, face_centroids,
    massmatrix,
};
use npr_geom::sampling::{KnnIndex, farthest_point_sampling};
use npr_geom::{CleanOptions, DVec3, TriMesh, ValidationOptions, clean, validate};
use npr_io::gltf::GltfAsset;
use npr_io::obj::write_obj;
use npr_io::{MeshFile, open_mesh_file};

use crate::{ensure_dir, timed};

/// Options of `npr report`.
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// Meshes to inspect: .obj, .glb or .gltf files (the repository bundles two characters in
    /// assets/gltf), .poseset(.gz) pose caches or folders of OBJ poses with their template.obj
    /// (the template is reported, then how far its poses move from it).
    #[arg(required = true)]
    meshes: Vec<PathBuf>,
    /// Folder for the cleaned, normalized meshes and their keypoints.
    #[arg(long, default_value = "target/npr-report")]
    out: PathBuf,
    /// Number of farthest-point keypoints taken on the face centroids (the paper uses 100).
    #[arg(long, default_value_t = 100)]
    keypoints: usize,
    /// Keep only the largest connected component when cleaning.
    #[arg(long)]
    keep_largest_component: bool,
    /// Weld vertices closer than this fraction of the bounding-box diagonal (0: identical only).
    #[arg(long, default_value_t = 0.0)]
    weld_tolerance: f64,
    /// Frames sampled per animation clip of a glTF file.
    #[arg(long, default_value_t = 8)]
    frames: usize,
}

/// Runs the report on every mesh; fails after reporting all of them if any failed.
pub fn run(args: &ReportArgs) -> Result<()> {
    let meshes = &args.meshes;
    ensure_dir(&args.out)?;
    let mut failed = 0;
    for path in meshes {
        if let Err(e) = report_one(path, args) {
            failed += 1;
            eprintln!("error: {e:#}");
        }
        println!();
    }
    if failed > 0 {
        bail!("{failed} of {} meshes could not be processed", meshes.len());
    }
    println!("outputs written to {}", args.out.display());
    Ok(())
}

/// What an input holds besides its rest mesh: nothing, animation clips, or poses.
enum Motion {
    Still,
    Clips(Box<GltfAsset>),
    Poses(Vec<TriMesh>),
}

/// Reads a mesh file, a pose cache or a folder of OBJ poses as a rest mesh and its motion.
fn load(path: &Path) -> Result<(TriMesh, Motion)> {
    Ok(match InputKind::of(path)? {
        InputKind::PoseCache { .. } | InputKind::ObjFolder => {
            let (template, poses) = open_poses(path, &PoseFileOptions::default())?.into_parts();
            (template, Motion::Poses(poses))
        }
        InputKind::Mesh(_) => match open_mesh_file(path)? {
            MeshFile::Obj(mesh) => (mesh, Motion::Still),
            MeshFile::Gltf(asset) => (asset.rest_mesh()?, Motion::Clips(asset)),
        },
    })
}

fn report_one(path: &Path, args: &ReportArgs) -> Result<()> {
    let (loaded, ms) = timed(|| load(path));
    let (mesh, motion) = loaded?;
    println!("== {} (loaded in {ms:.1} ms)", path.display());

    let options = ValidationOptions::default();
    let (report, ms) = timed(|| validate(&mesh, &options));
    print!("{report}");
    println!("  validation: {ms:.1} ms");

    let clean_options = CleanOptions {
        weld_tolerance: args.weld_tolerance,
        keep_largest_component: args.keep_largest_component,
    };
    let cleaned = clean(&mesh, &clean_options)?;
    println!("  clean: {}", cleaned.summary);
    let after = validate(&cleaned.mesh, &options);
    if let Err(e) = after.check(&options) {
        println!("  after cleaning the mesh still has a defect: {e}");
        bail!(
            "{}: not usable for the Poisson solve as it is",
            path.display()
        );
    }
    println!(
        "  after cleaning: {} vertices, {} faces, valid",
        cleaned.mesh.vertex_count(),
        cleaned.mesh.face_count()
    );

    let (normalized, transform) = normalize_unit_cube(&cleaned.mesh)?;
    println!(
        "  unit cube: centre ({:.4}, {:.4}, {:.4}), scale {:.4}",
        transform.center.x, transform.center.y, transform.center.z, transform.scale
    );
    operator_summary(&normalized)?;
    keypoint_summary(&normalized, args.keypoints)?;

    let stem = input_stem(path);
    let out_mesh = args.out.join(format!("{stem}.normalized.obj"));
    write_obj(&out_mesh, &normalized)?;
    println!("  wrote {}", out_mesh.display());

    let frame = PoseFrame {
        cleaned: &cleaned,
        transform: &transform,
        normalized: &normalized,
    };
    match motion {
        Motion::Still => {}
        Motion::Clips(asset) => {
            let clips = asset.clips();
            if clips.is_empty() {
                println!("  no animation clips");
            }
            for clip in &clips {
                let frames = asset
                    .sample_clip(clip.index, args.frames.max(1))
                    .with_context(|| format!("sampling clip {}", clip.name))?;
                let label = format!(
                    "clip '{}' ({:.2} s, {} frames)",
                    clip.name,
                    clip.duration,
                    frames.len()
                );
                let last = args
                    .out
                    .join(format!("{stem}.{}.last-frame.obj", sanitize(&clip.name)));
                motion_summary(&label, &frames, &frame, &last)?;
            }
        }
        Motion::Poses(poses) if poses.is_empty() => println!("  no poses"),
        Motion::Poses(poses) => {
            let label = format!("{} poses", poses.len());
            let last = args.out.join(format!("{stem}.last-pose.obj"));
            motion_summary(&label, &poses, &frame, &last)?;
        }
    }
    Ok(())
}

/// Assembles G, M and L, and checks the identity Gᵀ M G = −2 L that the Poisson solve relies on.
fn operator_summary(mesh: &TriMesh) -> Result<()> {
    let (grads, ms_g) = timed(|| FaceGradients::new(mesh));
    let grads = grads?;
    let g = grads.matrix(GradLayout::Blocked);
    let (l, ms_l) = timed(|| cotmatrix(mesh));
    let l = l?;
    let dbl_a = double_area(mesh);
    let area: f64 = dbl_a.iter().sum::<f64>() / 2.0;
    let voronoi: f64 = massmatrix(mesh, MassKind::Voronoi)?.iter().sum();
    // Gᵀ M G x for a few fields x, against −2 L x: matrix-free, no V × V dense matrix.
    let n = mesh.vertex_count();
    let nf = mesh.face_count();
    let mut worst: f64 = 0.0;
    for field in 0..3 {
        let x: Vec<f64> = mesh
            .positions()
            .iter()
            .map(|p| (p[field] * 7.0 + p[(field + 1) % 3] * 3.0).sin())
            .collect();
        let gx: Vec<f64> = g
            .outer_iterator()
            .map(|row| row.iter().map(|(c, &w)| w * x[c]).sum())
            .collect();
        let mut lhs = vec![0.0; n];
        for (r, row) in g.outer_iterator().enumerate() {
            let m = dbl_a[r % nf];
            for (c, &w) in row.iter() {
                lhs[c] += w * m * gx[r];
            }
        }
        let lx: Vec<f64> = l
            .outer_iterator()
            .map(|row| row.iter().map(|(c, &w)| w * x[c]).sum())
            .collect();
        let scale = lx.iter().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-300);
        for i in 0..n {
            worst = worst.max((lhs[i] + 2.0 * lx[i]).abs() / scale);
        }
    }
    println!(
        "  operators: G {}x{} ({} nonzeros, {ms_g:.1} ms), L {}x{} ({} nonzeros, {ms_l:.1} ms)",
        g.rows(),
        g.cols(),
        g.nnz(),
        l.rows(),
        l.cols(),
        l.nnz()
    );
    println!(
        "  surface area {area:.6} (Voronoi mass total {voronoi:.6}); max |GᵀMG + 2L| / max|L x| = {worst:.2e}"
    );
    if worst > 1e-9 {
        bail!("operator identity GᵀMG = −2L violated ({worst:.2e}): please report this mesh");
    }
    Ok(())
}

/// Farthest-point keypoints on the face centroids, as the pose extractor uses them.
fn keypoint_summary(mesh: &TriMesh, k: usize) -> Result<()> {
    let centroids = face_centroids(mesh);
    let k = k.min(centroids.len());
    let (fps, ms) = timed(|| farthest_point_sampling(&centroids, k, 0));
    let fps = fps?;
    let keypoints: Vec<DVec3> = fps.indices.iter().map(|&i| centroids[i as usize]).collect();
    let index = KnnIndex::new(&keypoints)?;
    let (nn, ms_knn) = timed(|| index.query(&centroids, 1));
    let nn = nn?;
    let coverage = nn.distances.iter().fold(0.0f64, |a, &d| a.max(d));
    println!(
        "  keypoints: {k} by farthest point sampling ({ms:.1} ms); last spacing {:.4}; every face centroid within {coverage:.4} of a keypoint ({ms_knn:.1} ms kNN)",
        fps.distances.last().copied().unwrap_or(0.0)
    );
    Ok(())
}

/// The rest mesh as reported: cleaned (with the map that replays the cleaning on a pose), the
/// transform into the unit cube, and the result.
struct PoseFrame<'a> {
    cleaned: &'a npr_geom::CleanedMesh,
    transform: &'a npr_geom::UnitCubeTransform,
    normalized: &'a TriMesh,
}

/// Cleans and normalizes each frame (a clip's samples or a pose set's poses) like the rest mesh,
/// reports how far they move from the rest pose (vertex displacement and Jacobian deviation from
/// the rest one) and writes the last one to `last`.
fn motion_summary(label: &str, frames: &[TriMesh], rest: &PoseFrame, last: &Path) -> Result<()> {
    let grads = FaceGradients::new(rest.normalized)?;
    let rest_j = FaceJacobians::of_pose(&grads, rest.normalized)?;
    let mut max_disp: f64 = 0.0;
    let mut mean_dev = 0.0;
    let mut last_pose = None;
    for frame in frames {
        let pose = rest.transform.apply_mesh(&rest.cleaned.map.apply(frame)?)?;
        let disp = pose
            .positions()
            .iter()
            .zip(rest.normalized.positions())
            .fold(0.0f64, |a, (p, q)| a.max(p.distance(*q)));
        max_disp = max_disp.max(disp);
        let j = FaceJacobians::of_pose(&grads, &pose)?;
        let dev: f64 = j
            .per_face()
            .iter()
            .zip(rest_j.per_face())
            .map(|(a, b)| frobenius_distance(a, b))
            .sum::<f64>()
            / j.face_count() as f64;
        mean_dev += dev / frames.len() as f64;
        last_pose = Some(pose);
    }
    if let Some(pose) = last_pose {
        write_obj(last, &pose)?;
    }
    println!(
        "  {label}: max vertex displacement {max_disp:.4} (unit cube), mean ‖J − J_rest‖_F {mean_dev:.4}"
    );
    Ok(())
}

fn frobenius_distance(a: &npr_geom::ops::Jacobian, b: &npr_geom::ops::Jacobian) -> f64 {
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .map(|(x, y)| (x - y) * (x - y))
        .sum::<f64>()
        .sqrt()
}

fn sanitize(name: &str) -> String {
    name.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect()
}
