//! glTF reading on the shared sample assets (skipped when `/work/shared/data` is absent) and on
//! corrupted and hand-made files.

use std::borrow::Cow;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use base64::Engine as _;
use npr_geom::{DVec3, GeomError, TriMesh};
use npr_io::gltf::GltfAsset;

fn data_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/gltf");
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!("skipping: {} is absent", dir.display());
        None
    }
}

fn temp_path(name: &str) -> PathBuf {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "npr-gltf-io-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn max_displacement(a: &TriMesh, b: &TriMesh) -> f64 {
    a.positions()
        .iter()
        .zip(b.positions())
        .map(|(p, q)| (*p - *q).length())
        .fold(0.0, f64::max)
}

struct Expected {
    file: &'static str,
    vertices: usize,
    faces: usize,
    clips: &'static [(&'static str, f64)],
    /// Bounding box diagonal range: the assets use very different units.
    diagonal: (f64, f64),
}

const ASSETS: [Expected; 4] = [
    Expected {
        file: "Fox.glb",
        vertices: 290,
        faces: 576,
        clips: &[
            ("Survey", 3.4166667),
            ("Walk", 0.7083333),
            ("Run", 1.1583333),
        ],
        diagonal: (100.0, 300.0),
    },
    Expected {
        file: "CesiumMan.glb",
        vertices: 2338,
        faces: 4672,
        clips: &[("clip 0", 2.0)],
        diagonal: (1.0, 3.0),
    },
    Expected {
        file: "RiggedFigure.glb",
        vertices: 130,
        faces: 256,
        clips: &[("clip 0", 1.25)],
        diagonal: (1.0, 3.0),
    },
    Expected {
        file: "RiggedSimple.glb",
        vertices: 96,
        faces: 188,
        clips: &[("clip 0", 2.0833333)],
        diagonal: (5.0, 20.0),
    },
];

#[test]
fn sample_assets_weld_and_animate_on_one_face_list() {
    let Some(dir) = data_dir() else { return };
    for expected in &ASSETS {
        let path = dir.join(expected.file);
        let asset = GltfAsset::open(&path).unwrap();
        let rest = asset.rest_mesh().unwrap();
        let file = expected.file;
        assert_eq!(rest.name(), path.display().to_string());
        assert_eq!(
            (rest.vertex_count(), rest.face_count()),
            (expected.vertices, expected.faces),
            "{file}"
        );

        let stat = asset.static_mesh().unwrap();
        assert_eq!(stat.positions(), rest.positions(), "{file}");
        assert!(Arc::ptr_eq(stat.face_list(), rest.face_list()));

        let diagonal = rest.bounding_box().diagonal();
        assert!(
            (expected.diagonal.0..expected.diagonal.1).contains(&diagonal),
            "{file}: diagonal {diagonal}"
        );

        let clips = asset.clips();
        assert_eq!(clips.len(), expected.clips.len(), "{file}");
        for (clip, &(name, duration)) in clips.iter().zip(expected.clips) {
            assert_eq!(clip.name, name);
            assert!(
                (clip.duration - duration).abs() < 1e-6,
                "{file} {name}: {}",
                clip.duration
            );
            let frames = asset.sample_clip(clip.index, 5).unwrap();
            assert_eq!(frames.len(), 5);
            for frame in &frames {
                assert!(
                    Arc::ptr_eq(frame.face_list(), rest.face_list()),
                    "{}",
                    frame.name()
                );
                assert_eq!(frame.vertex_count(), rest.vertex_count());
                assert!(frame.positions().iter().all(|p| p.is_finite()));
                // A skinned frame stays within a few body sizes of the rest pose.
                assert!(
                    max_displacement(frame, &rest) < diagonal,
                    "{}",
                    frame.name()
                );
            }
            assert!(
                frames[4]
                    .name()
                    .ends_with(&format!("#clip={name}@t={}", clip.duration))
            );
        }
    }
}

#[test]
fn fox_walk_moves_away_from_rest() {
    let Some(dir) = data_dir() else { return };
    let asset = GltfAsset::open(dir.join("Fox.glb")).unwrap();
    let walk = asset
        .clips()
        .into_iter()
        .find(|c| c.name == "Walk")
        .unwrap();
    let rest = asset.rest_mesh().unwrap();
    let frame = asset.skinned_mesh_at(walk.index, 0.5).unwrap();
    let diagonal = rest.bounding_box().diagonal();
    assert!(max_displacement(&frame, &rest) > 0.01 * diagonal);
    // Two different times of one clip differ too.
    let other = asset.skinned_mesh_at(walk.index, 0.1).unwrap();
    assert!(max_displacement(&frame, &other) > 0.01 * diagonal);
}

#[test]
fn rigged_simple_starts_at_its_bind_pose() {
    let Some(dir) = data_dir() else { return };
    let asset = GltfAsset::open(dir.join("RiggedSimple.glb")).unwrap();
    let rest = asset.rest_mesh().unwrap();
    let diagonal = rest.bounding_box().diagonal();
    // The clip's first keyframe is the bind pose: skinning reproduces the rest mesh.
    let start = asset.skinned_mesh_at(0, 0.0).unwrap();
    assert!(max_displacement(&start, &rest) < 1e-6 * diagonal);
    let middle = asset.skinned_mesh_at(0, 1.0).unwrap();
    assert!(max_displacement(&middle, &rest) > 0.01 * diagonal);
}

fn fox_bytes() -> Option<Vec<u8>> {
    Some(std::fs::read(data_dir()?.join("Fox.glb")).unwrap())
}

/// Opens `bytes` written as `name`; it must fail with an error naming the file.
fn assert_rejected(name: &str, bytes: &[u8]) -> GeomError {
    let path = temp_path(name);
    std::fs::write(&path, bytes).unwrap();
    let err = GltfAsset::open(&path).expect_err(name);
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    assert!(
        matches!(err, GeomError::Gltf { .. } | GeomError::Io { .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains(name), "{err}");
    err
}

#[test]
fn corrupted_glb_files_are_rejected() {
    let Some(fox) = fox_bytes() else { return };

    let err = assert_rejected("Fox_half.glb", &fox[..fox.len() / 2]);
    assert!(err.to_string().contains("truncated"), "{err}");

    let mut magic = fox.clone();
    magic[..4].copy_from_slice(b"Ftlg");
    let err = assert_rejected("Fox_magic.glb", &magic);
    assert!(err.to_string().contains("magic"), "{err}");

    let glb = gltf::binary::Glb::from_slice(&fox).unwrap();
    let mut root: gltf::json::Root = gltf::json::deserialize::from_slice(&glb.json).unwrap();
    root.buffer_views[0].byte_length = 10_000_000u64.into();
    let json = gltf::json::serialize::to_vec(&root).unwrap();
    let bad_view = gltf::binary::Glb {
        header: glb.header,
        json: Cow::Owned(json),
        bin: glb.bin.clone(),
    };
    let err = assert_rejected("Fox_view.glb", &bad_view.to_vec().unwrap());
    match err {
        GeomError::Gltf {
            element, message, ..
        } => {
            assert_eq!(element, "bufferView 0");
            assert!(message.contains("buffer 0"), "{message}");
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn truncation_at_any_length_is_an_error_not_a_panic() {
    let Some(fox) = fox_bytes() else { return };
    for len in (0..fox.len()).step_by(fox.len() / 97) {
        // Patch the declared length so the chunk parser, not the header check, meets the cut.
        let mut cut = fox[..len].to_vec();
        if len >= 12 {
            let declared = len as u32;
            cut[8..12].copy_from_slice(&declared.to_le_bytes());
        }
        assert_rejected(&format!("Fox_cut_{len}.glb"), &cut);
    }
}

#[test]
fn altered_json_numbers_never_panic() {
    let Some(fox) = fox_bytes() else { return };
    let json_len = u32::from_le_bytes(fox[12..16].try_into().unwrap()) as usize;
    let digits: Vec<usize> = (20..20 + json_len)
        .filter(|&i| fox[i].is_ascii_digit())
        .collect();
    let mut opened = 0;
    for (n, &i) in digits.iter().step_by(digits.len() / 300 + 1).enumerate() {
        let mut bytes = fox.clone();
        bytes[i] = if bytes[i] == b'9' { b'0' } else { b'9' };
        let path = temp_path(&format!("Fox_digit_{n}.glb"));
        std::fs::write(&path, &bytes).unwrap();
        let result = GltfAsset::open(&path);
        std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
        match result {
            Ok(asset) => {
                opened += 1;
                for clip in asset.clips() {
                    asset.skinned_mesh_at(clip.index, 0.3).ok();
                }
            }
            Err(err) => assert!(
                err.to_string().contains(&format!("Fox_digit_{n}.glb")),
                "{err}"
            ),
        }
    }
    eprintln!("{opened} of the altered files still opened");
}

#[test]
fn reads_a_gltf_with_a_data_uri_buffer() {
    let positions: [f32; 9] = [0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 3.0, 0.0];
    let mut bin: Vec<u8> = positions.iter().flat_map(|v| v.to_le_bytes()).collect();
    bin.extend([0u16, 1, 2, 0].iter().flat_map(|v| v.to_le_bytes()));
    let uri = base64::engine::general_purpose::STANDARD.encode(&bin);
    let json = format!(
        r#"{{
  "asset": {{"version": "2.0"}},
  "scene": 0,
  "scenes": [{{"nodes": [0]}}],
  "nodes": [{{"mesh": 0, "scale": [1, 1, 2], "translation": [0, 0, 1]}}],
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0}}, "indices": 1}}]}}],
  "buffers": [{{"byteLength": {}, "uri": "data:application/gltf-buffer;base64,{uri}"}}],
  "bufferViews": [
    {{"buffer": 0, "byteOffset": 0, "byteLength": 36}},
    {{"buffer": 0, "byteOffset": 36, "byteLength": 6}}
  ],
  "accessors": [
    {{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3", "min": [0, 0, 0], "max": [2, 3, 0]}},
    {{"bufferView": 1, "componentType": 5123, "count": 3, "type": "SCALAR"}}
  ]
}}"#,
        bin.len()
    );
    let path = temp_path("triangle.gltf");
    std::fs::write(&path, json).unwrap();
    let asset = GltfAsset::open(&path).unwrap();
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    let mesh = asset.static_mesh().unwrap();
    assert_eq!(mesh.faces(), &[[0, 1, 2]]);
    assert_eq!(
        mesh.positions(),
        &[
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(2.0, 0.0, 1.0),
            DVec3::new(0.0, 3.0, 1.0)
        ]
    );
    assert!(asset.clips().is_empty());
}

#[test]
fn missing_file_is_an_io_error() {
    let path = temp_path("absent.glb");
    std::fs::remove_dir_all(path.parent().unwrap()).unwrap();
    let err = GltfAsset::open(&path).unwrap_err();
    assert!(matches!(err, GeomError::Io { .. }), "{err:?}");
    assert!(err.to_string().contains("absent.glb"));
}
