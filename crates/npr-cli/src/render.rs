//! `npr render`: shaded PNG images of meshes, several views side by side, so results can be
//! looked at without a 3D viewer.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use npr_geom::{DVec3, TriMesh};
use npr_io::gltf::GltfAsset;
use npr_io::{MeshFile, open_mesh_file};
use npr_render::{
    Framing, GridOptions, Lens, Orientation, Panel, RenderOptions, Shading, View, Wireframe,
    render_grid, write_png,
};

/// Options of `npr render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Meshes to render (.obj, .glb or .gltf; a glTF file is drawn in its rest pose unless
    /// --clip is given).
    #[arg(required = true)]
    meshes: Vec<PathBuf>,
    /// Output PNG. With several meshes and no --grid, one file per mesh, named
    /// `<OUT stem>-<mesh stem>.png` next to OUT.
    #[arg(long, short)]
    out: PathBuf,
    /// Views, comma-separated, each a column (with --clip, each a row): front, back, left,
    /// right, top, three-quarter. Named for a model whose front faces the front axis (+Z for
    /// --up y).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "front,left,three-quarter"
    )]
    views: Vec<View>,
    /// Width and height of each panel in pixels.
    #[arg(long, default_value_t = 512)]
    size: usize,
    /// Draw the triangle edges over the shading.
    #[arg(long)]
    wireframe: bool,
    /// Put every mesh into one image, one row per mesh (with --clip, one row per mesh and view).
    #[arg(long)]
    grid: bool,
    /// Animation clip of the glTF meshes, by name or index: its frames are drawn in a row, one
    /// row per view, all frames of a row seen by the same camera.
    #[arg(long)]
    clip: Option<String>,
    /// Frames of the clip, at evenly spaced times from its start; the end is left out because a
    /// looping clip ends where it starts.
    #[arg(long, default_value_t = 4, requires = "clip")]
    frames: usize,
    /// Show the rest pose before the clip's frames.
    #[arg(long, requires = "clip")]
    rest: bool,
    /// The models' up axis: y (front +Z, glTF's convention), z (front −Y, Blender's), -y, -z, x
    /// or -x.
    #[arg(long, default_value = "y", value_parser = parse_up, allow_hyphen_values = true)]
    up: Orientation,
    /// Perspective projection with this vertical field of view in degrees (default:
    /// orthographic, which keeps sizes comparable across panels).
    #[arg(long, value_name = "FOV_DEGREES")]
    perspective: Option<f64>,
    /// Flat shading (one normal per face) instead of smooth vertex normals.
    #[arg(long)]
    flat: bool,
    /// Samples per pixel along each axis for anti-aliasing, 1 to 4 (2 is 2×2 = 4 samples).
    #[arg(long, default_value_t = 2)]
    supersample: usize,
}

/// A mesh file's poses to draw, with their captions.
struct Loaded {
    path: PathBuf,
    poses: Vec<(TriMesh, String)>,
}

/// Renders the meshes and writes the images.
pub fn run(args: &RenderArgs) -> Result<()> {
    if args.size == 0 || args.size > 8192 {
        bail!("--size {} is out of range; use 1 to 8192 pixels", args.size);
    }
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    if let Some(fov) = args.perspective
        && !(fov > 0.0 && fov < 180.0)
    {
        bail!("--perspective {fov} is not a field of view; use degrees between 0 and 180");
    }
    let loaded: Vec<Loaded> = args
        .meshes
        .iter()
        .map(|p| load(p, args))
        .collect::<Result<_>>()?;
    let options = GridOptions {
        render: RenderOptions {
            width: args.size,
            height: args.size,
            supersample: args.supersample,
            shading: if args.flat {
                Shading::Flat
            } else {
                Shading::Smooth
            },
            wireframe: args.wireframe.then(|| Wireframe {
                width: (args.size as f64 / 512.0).max(1.0),
                ..Wireframe::default()
            }),
            ..RenderOptions::default()
        },
        orientation: args.up,
        lens: args
            .perspective
            .map_or(Lens::Orthographic, |fov_y_degrees| Lens::Perspective {
                fov_y_degrees,
            }),
        // Frames of a clip share a camera so the motion shows; separate meshes are framed alone.
        framing: if args.clip.is_some() {
            Framing::PerRow
        } else {
            Framing::PerPanel
        },
        ..GridOptions::default()
    };
    if args.grid || loaded.len() == 1 {
        let rows: Vec<Vec<Panel>> = loaded.iter().flat_map(|l| rows(l, args)).collect();
        write(&args.out, &rows, &options)?;
    } else {
        for (i, l) in loaded.iter().enumerate() {
            let out = per_mesh_path(&args.out, &l.path, i, &args.meshes);
            write(&out, &rows(l, args), &options)?;
        }
    }
    Ok(())
}

/// Reads one mesh file and, with --clip, samples the clip's frames.
fn load(path: &Path, args: &RenderArgs) -> Result<Loaded> {
    let stem = path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    let poses = match (open_mesh_file(path)?, &args.clip) {
        (MeshFile::Obj(mesh), None) => vec![(mesh, stem)],
        (MeshFile::Obj(_), Some(_)) => bail!(
            "{}: an OBJ file has no animation; --clip needs a .glb or .gltf file",
            path.display()
        ),
        (MeshFile::Gltf(asset), None) => vec![(asset.rest_mesh()?, stem)],
        (MeshFile::Gltf(asset), Some(name)) => clip_poses(&asset, name, &stem, args)?,
    };
    Ok(Loaded {
        path: path.to_path_buf(),
        poses,
    })
}

/// The rest pose (with --rest) and the clip's frames, captioned with their times.
fn clip_poses(
    asset: &GltfAsset,
    name: &str,
    stem: &str,
    args: &RenderArgs,
) -> Result<Vec<(TriMesh, String)>> {
    let clips = asset.clips();
    let Some(clip) = clips
        .iter()
        .find(|c| c.name == name)
        .or_else(|| name.parse::<usize>().ok().and_then(|i| clips.get(i)))
    else {
        let names: Vec<String> = clips
            .iter()
            .map(|c| format!("{} ({})", c.name, c.index))
            .collect();
        bail!(
            "{}: no clip named {name:?}; its clips are: {}",
            asset.path().display(),
            if names.is_empty() {
                "none".to_owned()
            } else {
                names.join(", ")
            }
        );
    };
    let mut poses = Vec::with_capacity(args.frames + 1);
    if args.rest {
        poses.push((asset.rest_mesh()?, format!("{stem} rest")));
    }
    for i in 0..args.frames {
        let t = clip.duration * i as f64 / args.frames as f64;
        poses.push((
            asset.skinned_mesh_at(clip.index, t)?,
            format!("{} t={t:.2}s", clip.name),
        ));
    }
    Ok(poses)
}

/// The grid rows of one mesh file: its poses across with one row per view for a clip, else its
/// views across.
fn rows<'a>(loaded: &'a Loaded, args: &RenderArgs) -> Vec<Vec<Panel<'a>>> {
    if args.clip.is_some() {
        args.views
            .iter()
            .map(|&view| {
                loaded
                    .poses
                    .iter()
                    .map(|(mesh, caption)| {
                        Panel::new(mesh, view).with_label(format!("{caption} {view}"))
                    })
                    .collect()
            })
            .collect()
    } else {
        loaded
            .poses
            .iter()
            .map(|(mesh, caption)| {
                args.views
                    .iter()
                    .map(|&view| Panel::new(mesh, view).with_label(format!("{caption} {view}")))
                    .collect()
            })
            .collect()
    }
}

/// Renders and writes one image, reporting its path and size.
fn write(out: &Path, rows: &[Vec<Panel<'_>>], options: &GridOptions) -> Result<()> {
    let image = render_grid(rows, options)?;
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        crate::ensure_dir(dir)?;
    }
    write_png(out, &image).with_context(|| "cannot write the image".to_owned())?;
    println!(
        "wrote {} ({}×{})",
        out.display(),
        image.width(),
        image.height()
    );
    Ok(())
}

/// `<OUT stem>-<mesh stem>.<OUT ext>` next to `out`, with the mesh's position appended when two
/// inputs share a stem.
fn per_mesh_path(out: &Path, mesh: &Path, index: usize, all: &[PathBuf]) -> PathBuf {
    let stem = |p: &Path| p.file_stem().map(|s| s.to_string_lossy().into_owned());
    let mesh_stem = stem(mesh).unwrap_or_else(|| format!("{index}"));
    let clash = all
        .iter()
        .enumerate()
        .any(|(j, p)| j != index && stem(p).as_deref() == Some(&mesh_stem));
    let suffix = if clash {
        format!("{mesh_stem}-{index}")
    } else {
        mesh_stem
    };
    let ext = out
        .extension()
        .map_or("png".into(), |e| e.to_string_lossy());
    out.with_file_name(format!(
        "{}-{suffix}.{ext}",
        stem(out).unwrap_or_else(|| "render".to_owned())
    ))
}

/// Parses --up: an axis with an optional sign, and the front axis that goes with it.
fn parse_up(s: &str) -> Result<Orientation, String> {
    let (up, front) = match s.trim().to_ascii_lowercase().as_str() {
        "y" | "+y" => (DVec3::Y, DVec3::Z),
        "-y" => (DVec3::NEG_Y, DVec3::Z),
        "z" | "+z" => (DVec3::Z, DVec3::NEG_Y),
        "-z" => (DVec3::NEG_Z, DVec3::Y),
        "x" | "+x" => (DVec3::X, DVec3::Z),
        "-x" => (DVec3::NEG_X, DVec3::Z),
        other => {
            return Err(format!(
                "unknown up axis {other:?}; use y, z, -y, -z, x or -x"
            ));
        }
    };
    Orientation::new(up, front).map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn up_axes_parse_to_orthonormal_frames() {
        for s in ["y", "+Y", "-y", "z", "-z", "x", "-x"] {
            let o = parse_up(s).unwrap();
            assert!((o.right().length() - 1.0).abs() < 1e-12, "{s}");
        }
        assert_eq!(parse_up("z").unwrap(), Orientation::Z_UP);
        assert!(parse_up("w").unwrap_err().contains("unknown up axis"));
    }

    #[test]
    fn per_mesh_paths_are_distinct() {
        let all = [
            PathBuf::from("a/fox.glb"),
            PathBuf::from("b/fox.obj"),
            PathBuf::from("man.obj"),
        ];
        let out = Path::new("shots/r.png");
        let paths: Vec<PathBuf> = (0..3)
            .map(|i| per_mesh_path(out, &all[i], i, &all))
            .collect();
        assert_eq!(paths[0], Path::new("shots/r-fox-0.png"));
        assert_eq!(paths[1], Path::new("shots/r-fox-1.png"));
        assert_eq!(paths[2], Path::new("shots/r-man.png"));
    }

    /// Parses `npr render` arguments as the binary does.
    fn parse(args: &[&str]) -> RenderArgs {
        #[derive(clap::Parser)]
        struct Cli {
            #[command(flatten)]
            render: RenderArgs,
        }
        <Cli as clap::Parser>::try_parse_from(std::iter::once("render").chain(args.iter().copied()))
            .unwrap()
            .render
    }

    #[test]
    fn renders_an_obj_and_rejects_a_clip_for_it() {
        let mesh =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/golden/tetrahedron.obj");
        let out = std::env::temp_dir().join(format!("npr-render-test-{}.png", std::process::id()));
        let (mesh, out) = (mesh.to_str().unwrap(), out.to_str().unwrap());
        let args = parse(&[
            mesh,
            "-o",
            out,
            "--views",
            "front,top",
            "--size",
            "24",
            "--up",
            "-z",
        ]);
        assert_eq!(args.views, [View::Front, View::Top]);
        run(&args).unwrap();
        let image = npr_render::read_png(out).unwrap();
        std::fs::remove_file(out).unwrap();
        // Two 24-pixel panels with the default 4-pixel gaps.
        assert_eq!((image.width(), image.height()), (4 + 2 * 28, 4 + 28));

        let err = run(&parse(&[mesh, "-o", out, "--clip", "walk"])).unwrap_err();
        assert!(err.to_string().contains("--clip needs a .glb"), "{err}");
        assert!(!Path::new(out).exists());
    }
}
