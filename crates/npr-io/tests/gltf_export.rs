//! Morph-target export of motion sequences, read back with the `gltf` crate (the workspace builds
//! it without its `import` feature, so buffers are resolved here) and with npr's own reader.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use base64::Engine as _;
use gltf::animation::util::ReadOutputs;
use gltf::animation::{Interpolation, Property};
use gltf::json::Value;
use npr_geom::primitives::torus;
use npr_geom::{DVec3, GeomError, TriMesh};
use npr_io::gltf::{
    GltfAsset, MorphExportOptions, morph_animation_glb, morph_animation_gltf, write_morph_animation,
};

fn temp_path(name: &str) -> PathBuf {
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let dir = std::env::temp_dir().join(format!(
        "npr-gltf-export-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A jittered torus and `n` frames: a growing twist about z, a lift and a squash.
fn sequence(n: usize) -> (TriMesh, Vec<TriMesh>) {
    let base = torus(24, 16, 1.0, 0.3, 0.1, 3).unwrap();
    let frames = (0..n)
        .map(|k| {
            let s = k as f64 / n.max(2) as f64;
            let positions = base
                .positions()
                .iter()
                .map(|p| {
                    let (sin, cos) = (0.8 * s * p.z).sin_cos();
                    DVec3::new(
                        cos * p.x - sin * p.y,
                        sin * p.x + cos * p.y,
                        (1.0 - 0.3 * s) * p.z + 0.2 * s,
                    )
                })
                .collect();
            base.with_positions(format!("frame_{k:02}"), positions)
                .unwrap()
        })
        .collect();
    (base, frames)
}

fn options(frame_rate: f64) -> MorphExportOptions {
    MorphExportOptions {
        name: "twist".to_owned(),
        frame_rate,
        ..MorphExportOptions::default()
    }
}

/// A parsed export: the validated document, its buffers and the raw JSON.
struct ReadBack {
    document: gltf::Document,
    buffers: Vec<Vec<u8>>,
    json: Value,
}

fn read_glb(bytes: &[u8]) -> ReadBack {
    let gltf = gltf::Gltf::from_slice(bytes).expect("valid glTF");
    let glb = gltf::binary::Glb::from_slice(bytes).unwrap();
    let json = gltf::json::deserialize::from_slice(&glb.json).unwrap();
    let blob = gltf.blob.clone().expect("a BIN chunk");
    let buffers = gltf
        .document
        .buffers()
        .map(|b| match b.source() {
            gltf::buffer::Source::Bin => blob.clone(),
            gltf::buffer::Source::Uri(uri) => panic!("unexpected external buffer {uri}"),
        })
        .collect();
    ReadBack {
        document: gltf.document,
        buffers,
        json,
    }
}

fn read_gltf(text: &[u8]) -> ReadBack {
    let gltf = gltf::Gltf::from_slice(text).expect("valid glTF");
    assert!(gltf.blob.is_none());
    let json = gltf::json::deserialize::from_slice(text).unwrap();
    let buffers = gltf
        .document
        .buffers()
        .map(|b| match b.source() {
            gltf::buffer::Source::Uri(uri) => {
                let payload = uri
                    .strip_prefix("data:application/octet-stream;base64,")
                    .expect("an embedded base64 buffer");
                let bytes = base64::engine::general_purpose::STANDARD
                    .decode(payload)
                    .unwrap();
                assert_eq!(bytes.len(), b.length());
                bytes
            }
            gltf::buffer::Source::Bin => panic!("a .gltf file has no BIN chunk"),
        })
        .collect();
    ReadBack {
        document: gltf.document,
        buffers,
        json,
    }
}

fn f32_bounds(values: &[[f32; 3]]) -> (Vec<f32>, Vec<f32>) {
    let mut lo = vec![f32::INFINITY; 3];
    let mut hi = vec![f32::NEG_INFINITY; 3];
    for v in values {
        for a in 0..3 {
            lo[a] = lo[a].min(v[a]);
            hi[a] = hi[a].max(v[a]);
        }
    }
    (lo, hi)
}

fn json_f32s(value: Option<Value>) -> Vec<f32> {
    value
        .expect("min/max present")
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect()
}

/// Everything the export promises, checked on a read-back file.
fn check_contents(r: &ReadBack, base: &TriMesh, frames: &[TriMesh], rate: f64, normals: bool) {
    let doc = &r.document;
    let get = |b: gltf::Buffer<'_>| Some(&r.buffers[b.index()][..]);
    assert_eq!(doc.meshes().count(), 1);
    assert_eq!(doc.nodes().count(), 1);
    assert_eq!(doc.scenes().count(), 1);
    assert_eq!(doc.default_scene().unwrap().nodes().count(), 1);
    assert_eq!(r.json["asset"]["generator"], "npr");
    assert_eq!(r.json["asset"]["version"], "2.0");

    let mesh = doc.meshes().next().unwrap();
    assert_eq!(mesh.name(), Some("twist"));
    assert_eq!(mesh.primitives().count(), 1);
    let n = frames.len();
    assert_eq!(mesh.weights(), Some(&vec![0.0f32; n][..]));
    let names: Vec<&str> = r.json["meshes"][0]["extras"]["targetNames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let expected: Vec<&str> = frames.iter().map(TriMesh::name).collect();
    assert_eq!(names, expected);

    let primitive = mesh.primitives().next().unwrap();
    assert_eq!(primitive.mode(), gltf::mesh::Mode::Triangles);
    let reader = primitive.reader(get);
    let positions: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
    let stored: Vec<[f32; 3]> = base
        .positions()
        .iter()
        .map(|p| p.as_vec3().into())
        .collect();
    assert_eq!(positions, stored);
    let position_accessor = primitive.get(&gltf::Semantic::Positions).unwrap();
    let (lo, hi) = f32_bounds(&positions);
    assert_eq!(json_f32s(position_accessor.min()), lo);
    assert_eq!(json_f32s(position_accessor.max()), hi);

    let base_normals: Vec<[f32; 3]> = reader.read_normals().unwrap().collect();
    assert_eq!(base_normals.len(), base.vertex_count());
    for (v, n) in base_normals.iter().enumerate() {
        let n = DVec3::new(n[0].into(), n[1].into(), n[2].into());
        assert!(
            (n.length() - 1.0).abs() < 1e-6,
            "vertex {v}: |n| = {}",
            n.length()
        );
        // The torus lies around the z axis with its tube about the major circle: the outward
        // normal points away from the tube's centre line.
        let p = base.positions()[v];
        let centre = DVec3::new(p.x, p.y, 0.0).normalize();
        assert!(n.dot(p - centre) > 0.0, "vertex {v} normal points inwards");
    }
    let indices: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
    let faces: Vec<u32> = base.faces().iter().flatten().copied().collect();
    assert_eq!(indices, faces);

    assert_eq!(primitive.morph_targets().count(), n);
    for (k, ((displacements, normal_displacements, tangents), target)) in reader
        .read_morph_targets()
        .zip(primitive.morph_targets())
        .enumerate()
    {
        assert!(tangents.is_none());
        let d: Vec<[f32; 3]> = displacements.unwrap().collect();
        assert_eq!(d.len(), base.vertex_count());
        for (v, (p, d)) in positions.iter().zip(&d).enumerate() {
            let expected = frames[k].positions()[v];
            for a in 0..3 {
                let morphed = f64::from(p[a] + d[a]);
                let tolerance = 4.0 * f64::from(f32::EPSILON) * expected[a].abs().max(1.0);
                assert!(
                    (morphed - expected[a]).abs() <= tolerance,
                    "frame {k} vertex {v} axis {a}: {morphed} instead of {}",
                    expected[a]
                );
            }
        }
        let accessor = target.positions().unwrap();
        let (lo, hi) = f32_bounds(&d);
        assert_eq!(json_f32s(accessor.min()), lo, "frame {k} min");
        assert_eq!(json_f32s(accessor.max()), hi, "frame {k} max");

        match normal_displacements {
            Some(nd) => {
                assert!(normals);
                for (v, (n, d)) in base_normals.iter().zip(nd).enumerate() {
                    let m = DVec3::new(
                        (n[0] + d[0]).into(),
                        (n[1] + d[1]).into(),
                        (n[2] + d[2]).into(),
                    );
                    assert!(
                        (m.length() - 1.0).abs() < 1e-5,
                        "frame {k} vertex {v}: morphed normal |n| = {}",
                        m.length()
                    );
                }
            }
            None => assert!(!normals),
        }
    }

    assert_eq!(doc.animations().count(), 1);
    let animation = doc.animations().next().unwrap();
    assert_eq!(animation.name(), Some("twist"));
    assert_eq!(animation.channels().count(), 1);
    let channel = animation.channels().next().unwrap();
    assert_eq!(channel.target().property(), Property::MorphTargetWeights);
    assert_eq!(channel.target().node().index(), 0);
    assert_eq!(channel.sampler().interpolation(), Interpolation::Linear);
    let reader = channel.reader(get);
    let times: Vec<f32> = reader.read_inputs().unwrap().collect();
    let expected: Vec<f32> = (0..n).map(|k| (k as f64 / rate) as f32).collect();
    assert_eq!(times, expected);
    let input = channel.sampler().input();
    assert_eq!(json_f32s(input.min()), [0.0]);
    assert_eq!(json_f32s(input.max()), [expected[n - 1]]);
    let Some(ReadOutputs::MorphTargetWeights(weights)) = reader.read_outputs() else {
        panic!("the channel animates morph target weights");
    };
    let weights: Vec<f32> = weights.into_f32().collect();
    assert_eq!(weights.len(), n * n);
    for (i, w) in weights.iter().enumerate() {
        let (key, target) = (i / n, i % n);
        assert_eq!(
            *w,
            if key == target { 1.0 } else { 0.0 },
            "key {key} target {target}"
        );
    }

    for view in doc.views() {
        assert_eq!(view.offset() % 4, 0, "bufferView {}", view.index());
        assert_eq!(view.length() % 4, 0, "bufferView {}", view.index());
    }
}

#[test]
fn glb_round_trip_reproduces_every_frame() {
    let (base, frames) = sequence(5);
    let path = temp_path("twist.glb");
    write_morph_animation(&path, &base, &frames, &options(24.0)).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(
        bytes,
        morph_animation_glb(&base, &frames, &options(24.0)).unwrap()
    );
    check_contents(&read_glb(&bytes), &base, &frames, 24.0, true);
}

#[test]
fn gltf_round_trip_embeds_the_buffer() {
    let (base, frames) = sequence(4);
    // Upper-case extensions choose the format as well.
    let path = temp_path("twist.GLTF");
    write_morph_animation(&path, &base, &frames, &options(12.5)).unwrap();
    let text = std::fs::read(&path).unwrap();
    assert!(text.starts_with(b"{"));
    assert_eq!(
        text,
        morph_animation_gltf(&base, &frames, &options(12.5))
            .unwrap()
            .into_bytes()
    );
    check_contents(&read_gltf(&text), &base, &frames, 12.5, true);
}

#[test]
fn morph_normals_are_optional() {
    let (base, frames) = sequence(3);
    let without = MorphExportOptions {
        morph_normals: false,
        ..options(30.0)
    };
    let small = morph_animation_glb(&base, &frames, &without).unwrap();
    check_contents(&read_glb(&small), &base, &frames, 30.0, false);
    let large = morph_animation_glb(&base, &frames, &options(30.0)).unwrap();
    assert!(large.len() >= small.len() + 3 * 12 * base.vertex_count());
}

#[test]
fn a_single_frame_is_one_keyframe() {
    let (base, frames) = sequence(1);
    let bytes = morph_animation_glb(&base, &frames, &options(30.0)).unwrap();
    check_contents(&read_glb(&bytes), &base, &frames, 30.0, true);
}

#[test]
fn glb_layout_follows_the_spec() {
    let (base, mut frames) = sequence(3);
    // A frame name appears once in the JSON (as a target name), so names of other lengths
    // shift the JSON length and some export needs JSON padding.
    let mut padded = false;
    for name in ["a", "ab", "abc", "abcd"] {
        frames[0].set_name(name);
        let bytes = morph_animation_glb(&base, &frames, &options(30.0)).unwrap();
        let word = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
        assert_eq!(&bytes[..4], b"glTF");
        assert_eq!(word(4), 2);
        assert_eq!(word(8), bytes.len());
        let json_len = word(12);
        assert_eq!(&bytes[16..20], b"JSON");
        assert_eq!(json_len % 4, 0);
        let json = &bytes[20..20 + json_len];
        let text = std::str::from_utf8(json).unwrap();
        let trimmed = text.trim_end_matches(' ');
        assert!(
            trimmed.ends_with('}'),
            "the JSON chunk is padded with spaces only"
        );
        assert!(json_len - trimmed.len() < 4);
        padded |= trimmed.len() != json_len;
        let bin_at = 20 + json_len;
        let bin_len = word(bin_at);
        assert_eq!(&bytes[bin_at + 4..bin_at + 8], b"BIN\0");
        assert_eq!(bin_len % 4, 0);
        assert_eq!(bin_at + 8 + bin_len, bytes.len());
        let root: Value = gltf::json::deserialize::from_str(trimmed).unwrap();
        let byte_length = root["buffers"][0]["byteLength"].as_u64().unwrap() as usize;
        assert!(byte_length <= bin_len && bin_len - byte_length < 4);
        assert!(root["buffers"][0].get("uri").is_none());
        assert!(bytes[bin_at + 8 + byte_length..].iter().all(|&b| b == 0));
    }
    assert!(padded, "no name length exercised the JSON padding");
}

#[test]
fn npr_reader_opens_the_export() {
    let (base, frames) = sequence(4);
    for name in ["twist.glb", "twist.gltf"] {
        let path = temp_path(name);
        write_morph_animation(&path, &base, &frames, &options(30.0)).unwrap();
        let asset = GltfAsset::open(&path).unwrap();
        let rest = asset.rest_mesh().unwrap();
        assert_eq!(rest.faces(), base.faces());
        for (p, q) in rest.positions().iter().zip(base.positions()) {
            assert_eq!(*p, q.as_vec3().as_dvec3(), "{name}");
        }
        // npr's reader ignores morph targets, so the weights-only clip has duration 0.
        let clips = asset.clips();
        assert_eq!(clips.len(), 1);
        assert_eq!(clips[0].name, "twist");
        assert_eq!(clips[0].duration, 0.0);
    }
}

fn export_error(result: npr_geom::Result<impl std::fmt::Debug>) -> (String, String, String) {
    match result {
        Err(GeomError::GltfExport {
            destination,
            element,
            message,
        }) => (destination, element, message),
        other => panic!("expected GeomError::GltfExport, got {other:?}"),
    }
}

#[test]
fn rejects_zero_frames_and_bad_frame_rates() {
    let (base, frames) = sequence(3);
    let e = morph_animation_glb(&base, &[], &options(30.0)).unwrap_err();
    assert!(
        matches!(e, GeomError::InvalidArgument { name: "frames", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("at least one frame"), "{e}");
    for rate in [0.0, -24.0, f64::NAN, f64::INFINITY] {
        let e = morph_animation_glb(&base, &frames, &options(rate)).unwrap_err();
        assert!(
            matches!(
                e,
                GeomError::InvalidArgument {
                    name: "frame_rate",
                    ..
                }
            ),
            "{rate}: {e}"
        );
    }
    // Finite and positive, but the keyframe times collapse (1e300) or overflow (1e-300) in f32.
    for rate in [1e300, 1e-300] {
        let e = morph_animation_gltf(&base, &frames, &options(rate)).unwrap_err();
        assert!(
            matches!(
                e,
                GeomError::InvalidArgument {
                    name: "frame_rate",
                    ..
                }
            ),
            "{rate}: {e}"
        );
        assert!(e.to_string().contains("frame 1"), "{e}");
    }
}

#[test]
fn rejects_frames_with_other_connectivity() {
    let (base, mut frames) = sequence(3);
    // The same vertices on another face list (one face flipped).
    let mut faces = base.faces().to_vec();
    faces[7].swap(1, 2);
    frames[1] = TriMesh::new("flipped", frames[1].positions().to_vec(), faces).unwrap();
    let e = morph_animation_glb(&base, &frames, &options(30.0)).unwrap_err();
    match &e {
        GeomError::ConnectivityMismatch { pose, detail, .. } => {
            assert_eq!(pose, "flipped (frame 1)");
            assert!(detail.contains("face 7"), "{detail}");
        }
        other => panic!("expected ConnectivityMismatch, got {other}"),
    }
    let other = torus(12, 8, 1.0, 0.3, 0.0, 0).unwrap();
    frames[1] = other;
    let e = morph_animation_glb(&base, &frames, &options(30.0)).unwrap_err();
    assert!(matches!(e, GeomError::ConnectivityMismatch { .. }), "{e}");
    assert!(e.to_string().contains("96 vertices instead of 384"), "{e}");
}

#[test]
fn rejects_non_finite_and_f32_overflowing_coordinates() {
    let (base, frames) = sequence(3);
    // NaN never reaches the exporter: TriMesh rejects it, naming the vertex.
    let mut nan = frames[2].positions().to_vec();
    nan[5].y = f64::NAN;
    assert!(matches!(
        base.with_positions("nan", nan),
        Err(GeomError::NonFiniteCoordinate {
            vertex: 5,
            axis: 1,
            ..
        })
    ));

    // Finite in f64 but not in glTF's f32: a frame position, a displacement, the base.
    let mut frames = frames;
    let mut far = frames[2].positions().to_vec();
    far[5].y = 1e39;
    frames[2] = base.with_positions("far", far).unwrap();
    let (destination, element, message) =
        export_error(morph_animation_glb(&base, &frames, &options(30.0)));
    assert_eq!(destination, "GLB bytes");
    assert_eq!(element, "frame 2 (`far`) vertex 5");
    assert!(message.contains("position 1e39 on axis y"), "{message}");
    assert!(message.contains("scale the sequence down"), "{message}");

    let mut base_positions = base.positions().to_vec();
    base_positions[9].z = 3e38;
    let high = base.with_positions("high", base_positions).unwrap();
    let mut low = high.positions().to_vec();
    low[9].z = -3e38;
    let low = high.with_positions("low", low).unwrap();
    let (_, element, message) = export_error(morph_animation_gltf(&high, &[low], &options(30.0)));
    assert_eq!(element, "frame 0 (`low`) vertex 9");
    assert!(
        message.contains("displacement -6e38 on axis z"),
        "{message}"
    );

    let mut huge = base.positions().to_vec();
    huge[0].x = -1e300;
    let huge = base.with_positions("huge", huge).unwrap();
    let (_, element, _) = export_error(morph_animation_glb(
        &huge,
        std::slice::from_ref(&huge),
        &options(1.0),
    ));
    assert_eq!(element, "base mesh `huge` vertex 0");
}

#[test]
fn rejects_unknown_extensions_and_writes_nothing() {
    let (base, frames) = sequence(2);
    for name in ["twist.obj", "twist.glb.tmp", "twist"] {
        let path = temp_path(name);
        let (destination, element, message) =
            export_error(write_morph_animation(&path, &base, &frames, &options(30.0)));
        assert_eq!(destination, path.display().to_string());
        assert_eq!(element, "file name");
        assert!(
            message.contains("`*.glb`") && message.contains("`*.gltf`"),
            "{message}"
        );
        assert!(!path.exists(), "{name} was written");
    }
    // A directory that does not exist is an I/O error naming the file.
    let path = Path::new("/nonexistent-npr-dir/twist.glb");
    match write_morph_animation(path, &base, &frames, &options(30.0)) {
        Err(GeomError::Io { path: p, .. }) => assert_eq!(p, path),
        other => panic!("expected an I/O error, got {other:?}"),
    }
}

#[test]
fn rejects_sequences_beyond_the_glb_size_limit() {
    // 33 000 frames of one triangle: 4.36 GB of animation weights, refused before allocating.
    let base = TriMesh::new(
        "tri",
        vec![DVec3::ZERO, DVec3::X, DVec3::Y],
        vec![[0, 1, 2]],
    )
    .unwrap();
    let frames = vec![base.clone(); 33_000];
    let (_, element, message) = export_error(morph_animation_glb(&base, &frames, &options(30.0)));
    assert_eq!(element, "binary buffer");
    assert!(message.contains("4356000000 bytes"), "{message}");
    assert!(message.contains("fewer frames"), "{message}");
}
