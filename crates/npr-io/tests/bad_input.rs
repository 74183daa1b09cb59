//! Bad input: every defect gets its own error variant, and the message names the file and the
//! element; no input file makes the readers panic.

use std::path::{Path, PathBuf};

use npr_geom::{GeomError, TriMesh, ValidationOptions, validate};
use npr_io::obj::{parse_obj, read_obj};
use proptest::prelude::*;

/// A fresh folder under the system temp dir for this test binary.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("npr-geom-bad-input-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn write(name: &str, text: &str) -> PathBuf {
    let path = scratch(name);
    std::fs::write(&path, text).unwrap();
    path
}

/// Reads `text` as an OBJ file called `name` and validates it with `options`.
fn load_and_check(name: &str, text: &str, options: &ValidationOptions) -> (PathBuf, GeomError) {
    let path = write(name, text);
    let err = match read_obj(&path) {
        Err(e) => e,
        Ok(mesh) => validate(&mesh, options).check(options).unwrap_err(),
    };
    (path, err)
}

fn assert_names(err: &GeomError, path: &Path, element: &str) {
    let msg = err.to_string();
    assert!(
        msg.contains(&path.display().to_string()),
        "message does not name the file: {msg}"
    );
    assert!(
        msg.contains(element),
        "message does not name `{element}`: {msg}"
    );
}

/// Two triangles of a square: the healthy base every defect is added to.
const SQUARE: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n";

#[test]
fn zero_area_face() {
    let (p, e) = load_and_check(
        "zero_area.obj",
        &format!("{SQUARE}v 2 0 0\nf 1 2 3\nf 1 3 4\nf 1 2 5\n"),
        &ValidationOptions::default(),
    );
    assert!(matches!(e, GeomError::ZeroAreaFace { face: 2, .. }), "{e}");
    assert_names(&e, &p, "face 2");
}

#[test]
fn unreferenced_vertex() {
    let (p, e) = load_and_check(
        "unreferenced.obj",
        &format!("{SQUARE}v 5 5 5\nf 1 2 3\nf 1 3 4\n"),
        &ValidationOptions::default(),
    );
    assert!(
        matches!(
            e,
            GeomError::UnreferencedVertex {
                vertex: 4,
                count: 1,
                ..
            }
        ),
        "{e}"
    );
    assert_names(&e, &p, "vertex 4");
}

#[test]
fn duplicate_vertex() {
    let (p, e) = load_and_check(
        "duplicate.obj",
        &format!("{SQUARE}v 1 0 0\nf 1 2 3\nf 1 3 4\nf 5 4 3\n"),
        &ValidationOptions::default(),
    );
    assert!(
        matches!(
            e,
            GeomError::DuplicateVertex {
                vertex: 4,
                first: 1,
                ..
            }
        ),
        "{e}"
    );
    assert_names(&e, &p, "vertex 4 duplicates vertex 1");
}

#[test]
fn non_manifold_edge() {
    // Three faces on edge (0, 2).
    let (p, e) = load_and_check(
        "fin.obj",
        &format!("{SQUARE}v 0.5 0.5 1\nf 1 2 3\nf 1 3 4\nf 1 3 5\n"),
        &ValidationOptions::default(),
    );
    assert!(
        matches!(
            e,
            GeomError::NonManifoldEdge {
                edge: [0, 2],
                faces: 3,
                ..
            }
        ),
        "{e}"
    );
    assert_names(&e, &p, "edge (0, 2)");
}

#[test]
fn non_manifold_vertex() {
    // Two triangles touching at vertex 0 only (a bow tie).
    let (p, e) = load_and_check(
        "bowtie.obj",
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv -1 0 0\nv -1 -1 0\nf 1 2 3\nf 1 4 5\n",
        &ValidationOptions::default(),
    );
    assert!(
        matches!(
            e,
            GeomError::NonManifoldVertex {
                vertex: 0,
                fans: 2,
                ..
            }
        ),
        "{e}"
    );
    assert_names(&e, &p, "vertex 0");
}

#[test]
fn disconnected() {
    let (p, e) = load_and_check(
        "two_pieces.obj",
        &format!("{SQUARE}v 5 0 0\nv 6 0 0\nv 5 1 0\nf 1 2 3\nf 1 3 4\nf 5 6 7\n"),
        &ValidationOptions::default(),
    );
    assert!(
        matches!(
            e,
            GeomError::Disconnected {
                components: 2,
                largest_faces: 2,
                ..
            }
        ),
        "{e}"
    );
    assert_names(&e, &p, "2 connected components");
}

#[test]
fn boundary_when_closed_required() {
    let options = ValidationOptions {
        require_closed: true,
        ..Default::default()
    };
    let (p, e) = load_and_check("open.obj", &format!("{SQUARE}f 1 2 3\nf 1 3 4\n"), &options);
    assert!(matches!(e, GeomError::Boundary { loops: 1, .. }), "{e}");
    assert_names(&e, &p, "1 boundary loop");
}

#[test]
fn nan_coordinate() {
    let (p, e) = load_and_check(
        "nan.obj",
        "v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n",
        &ValidationOptions::default(),
    );
    assert!(
        matches!(
            e,
            GeomError::NonFiniteCoordinate {
                vertex: 1,
                axis: 1,
                ..
            }
        ),
        "{e}"
    );
    assert_names(&e, &p, "vertex 1");
}

#[test]
fn truncated_obj() {
    let (p, e) = load_and_check(
        "truncated.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2",
        &ValidationOptions::default(),
    );
    assert!(matches!(e, GeomError::Obj { line: 4, .. }), "{e}");
    assert_names(&e, &p, "truncated");
    let (p, e) = load_and_check(
        "truncated2.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1",
        &ValidationOptions::default(),
    );
    assert!(matches!(e, GeomError::Obj { line: 3, .. }), "{e}");
    assert_names(&e, &p, ":3:");
}

#[test]
fn face_index_past_the_end() {
    let (p, e) = load_and_check(
        "past_end.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
        &ValidationOptions::default(),
    );
    assert!(matches!(e, GeomError::Obj { line: 4, .. }), "{e}");
    assert_names(&e, &p, "index 9");
}

#[test]
fn missing_file() {
    let path = scratch("does-not-exist.obj");
    let e = read_obj(&path).unwrap_err();
    assert!(matches!(e, GeomError::Io { .. }), "{e}");
    assert_names(&e, &path, "does-not-exist.obj");
}

#[test]
fn mismatched_connectivity_between_template_and_pose() {
    let template = read_obj(write(
        "template.obj",
        &format!("{SQUARE}f 1 2 3\nf 1 3 4\n"),
    ))
    .unwrap();
    let pose = read_obj(write("pose.obj", &format!("{SQUARE}f 1 2 3\nf 1 4 3\n"))).unwrap();
    let e = template.check_same_connectivity(&pose).unwrap_err();
    assert!(matches!(e, GeomError::ConnectivityMismatch { .. }), "{e}");
    assert!(
        e.to_string().contains("template.obj") && e.to_string().contains("pose.obj"),
        "{e}"
    );
    assert!(e.to_string().contains("face 1"), "{e}");
    let fewer = read_obj(write("fewer.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")).unwrap();
    let e = template.check_same_connectivity(&fewer).unwrap_err();
    assert!(e.to_string().contains("3 vertices instead of 4"), "{e}");
}

#[test]
fn index_out_of_range_in_memory() {
    let e = TriMesh::new("in-memory", vec![glam::DVec3::ZERO; 3], vec![[0, 1, 7]]).unwrap_err();
    assert!(
        matches!(
            e,
            GeomError::IndexOutOfRange {
                face: 0,
                corner: 2,
                index: 7,
                ..
            }
        ),
        "{e}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Arbitrary bytes, and valid files with bytes flipped or cut, never panic the OBJ reader.
    #[test]
    fn obj_reader_never_panics(
        bytes in prop::collection::vec(any::<u8>(), 0..512),
        cut in 0usize..200,
        flips in prop::collection::vec((0usize..200, any::<u8>()), 0..6),
    ) {
        let _ = parse_obj(&bytes, Path::new("random.obj"));
        let mut good = format!("{SQUARE}vn 0 0 1\nf 1//1 2//1 3//1\nf -4 -2 -1\n").into_bytes();
        for (at, b) in flips {
            let n = good.len();
            good[at % n] = b;
        }
        good.truncate(cut.min(good.len()));
        let _ = parse_obj(&good, Path::new("mutated.obj"));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// A bundled GLB cut short or with bytes overwritten anywhere (header, JSON, binary chunk)
    /// gives an error or a mesh, never a panic.
    #[test]
    fn glb_reader_never_panics(
        cut_frac in 0.0..1.2f64,
        flips in prop::collection::vec((0.0..1.0f64, any::<u8>()), 0..8),
        case in any::<u32>(),
    ) {
        let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/gltf/RiggedSimple.glb");
        let mut bytes = std::fs::read(&source).unwrap();
        let n = bytes.len();
        for (at, b) in flips {
            bytes[((at * n as f64) as usize).min(n - 1)] = b;
        }
        bytes.truncate(((cut_frac * n as f64) as usize).min(n));
        let path = scratch(&format!("mutated-{case}.glb"));
        std::fs::write(&path, &bytes).unwrap();
        if let Ok(asset) = npr_io::gltf::GltfAsset::open(&path) {
            let _ = asset.rest_mesh();
            for clip in asset.clips() {
                let _ = asset.sample_clip(clip.index, 3);
            }
        }
        let _ = std::fs::remove_file(&path);
    }
}
