//! PoseSet construction and the binary cache: exact round trip, corruption detection,
//! connectivity mismatch.

use std::path::Path;
use std::sync::Arc;

use npr_data::{DataError, PoseSet};
use npr_geom::primitives::torus;
use npr_geom::{DVec3, GeomError, TriMesh};
use npr_io::obj::write_obj;

/// A torus template and `n` deterministic non-rigid poses (bit patterns that do not survive
/// a decimal round trip, so the cache test checks exact f64 storage).
fn generated_set(n: usize) -> PoseSet {
    let template = torus(24, 12, 1.0, 0.3, 0.0, 1).unwrap();
    let poses = (0..n)
        .map(|k| {
            let a = 0.1 + k as f64 / 7.0;
            let positions = template
                .positions()
                .iter()
                .map(|p| DVec3::new(p.x + a * (p.y * 3.1).sin(), p.y * (1.0 + a / 3.0), p.z + a))
                .collect();
            template
                .with_positions(format!("pose-{k}"), positions)
                .unwrap()
        })
        .collect();
    PoseSet::new("torus", template, poses).unwrap()
}

fn assert_bit_identical(a: &PoseSet, b: &PoseSet) {
    assert_eq!(a.name(), b.name());
    assert_eq!(a.len(), b.len());
    assert_eq!(a.template().faces(), b.template().faces());
    assert_eq!(a.template().name(), b.template().name());
    assert_eq!(a.transform(), b.transform());
    let bits = |m: &TriMesh| {
        m.positions()
            .iter()
            .flat_map(|p| p.to_array().map(f64::to_bits))
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(a.template()), bits(b.template()));
    for (p, q) in a.poses().iter().zip(b.poses()) {
        assert_eq!(p.name(), q.name());
        assert_eq!(bits(p), bits(q));
    }
}

#[test]
fn cache_round_trip_is_bit_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sub/torus.nprpose");
    for set in [generated_set(5), generated_set(3).normalized().unwrap()] {
        set.write_cache(&path).unwrap();
        let back = PoseSet::read_cache(&path).unwrap();
        assert_bit_identical(&set, &back);
        for pose in back.poses() {
            assert!(Arc::ptr_eq(pose.face_list(), back.face_list()));
        }
    }
    // No temporary file is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(path.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(leftovers, ["torus.nprpose"]);
}

#[test]
fn corrupted_cache_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("torus.nprpose");
    generated_set(2).write_cache(&path).unwrap();
    let good = std::fs::read(&path).unwrap();
    let check = |bytes: &[u8]| {
        let p = dir.path().join("bad.nprpose");
        std::fs::write(&p, bytes).unwrap();
        PoseSet::read_cache(&p).unwrap_err()
    };

    let mut flipped = good.clone();
    let middle = flipped.len() / 2;
    flipped[middle] ^= 0x10;
    let err = check(&flipped);
    assert!(matches!(err, DataError::CacheChecksum { .. }), "{err}");
    assert!(err.to_string().contains("delete it"), "{err}");

    let err = check(&good[..good.len() - 100]);
    assert!(
        matches!(err, DataError::CacheTruncated { actual, .. } if actual as usize == good.len() - 100),
        "{err}"
    );
    let err = check(&good[..20]);
    assert!(matches!(err, DataError::CacheTruncated { .. }), "{err}");

    let mut magic = good.clone();
    magic[0] = b'X';
    assert!(matches!(check(&magic), DataError::CacheBadMagic { .. }));
    assert!(matches!(check(b""), DataError::CacheBadMagic { .. }));

    let mut version = good.clone();
    version[8] = 99;
    assert!(matches!(
        check(&version),
        DataError::CacheVersion { found: 99, .. }
    ));
}

/// A gzip cache whose header claims 10¹² vertices (checksum and all else intact) is refused
/// from its header, before the 24 TB it implies are read or allocated; so is one whose
/// stream holds more than the header says.
#[test]
fn gzip_cache_claiming_more_than_it_holds_is_refused_before_reading() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let plain = dir.path().join("torus.poseset");
    generated_set(2).write_cache(&plain).unwrap();
    let gzip = |bytes: &[u8], name: &str| {
        let mut enc = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        enc.write_all(bytes).unwrap();
        let path = dir.path().join(name);
        std::fs::write(&path, enc.finish().unwrap()).unwrap();
        PoseSet::read_cache_gz(&path)
    };
    let good = std::fs::read(&plain).unwrap();
    assert!(gzip(&good, "good.poseset.gz").is_ok());

    let mut huge = good.clone();
    huge[16..24].copy_from_slice(&1_000_000_000_000u64.to_le_bytes());
    let body = huge.len() - 4;
    let crc = crc32fast::hash(&huge[..body]);
    huge[body..].copy_from_slice(&crc.to_le_bytes());
    let err = gzip(&huge, "huge.poseset.gz").unwrap_err();
    assert!(
        matches!(&err, DataError::CacheMalformed { message, .. } if message.contains("compressed bytes")),
        "{err}"
    );

    let mut long = good.clone();
    long.extend_from_slice(&[0; 1000]);
    let err = gzip(&long, "long.poseset.gz").unwrap_err();
    assert!(
        matches!(err, DataError::CacheTruncated { actual, .. } if actual as usize == good.len() + 1),
        "{err}"
    );
}

#[test]
fn load_or_build_builds_once() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c.nprpose");
    let built = PoseSet::load_or_build(&path, || Ok(generated_set(2))).unwrap();
    let loaded = PoseSet::load_or_build(&path, || panic!("must read the cache")).unwrap();
    assert_bit_identical(&built, &loaded);
}

fn write_folder(dir: &Path, set: &PoseSet) {
    write_obj(dir.join("rest.obj"), set.template()).unwrap();
    for (i, pose) in set.poses().iter().enumerate() {
        write_obj(dir.join(format!("{}.obj", i + 1)), pose).unwrap();
    }
}

#[test]
fn obj_folder_loads_in_natural_order_and_shares_faces() {
    let dir = tempfile::tempdir().unwrap();
    let set = generated_set(11);
    write_folder(dir.path(), &set);
    let loaded = PoseSet::from_obj_folder("torus", dir.path(), "rest.obj").unwrap();
    assert_eq!(loaded.len(), 11);
    let names: Vec<_> = loaded
        .pose_names()
        .map(|n| {
            Path::new(n)
                .file_name()
                .unwrap()
                .to_string_lossy()
                .into_owned()
        })
        .collect();
    assert_eq!(names[..3], ["1.obj", "2.obj", "3.obj"]);
    assert_eq!(names[10], "11.obj");
    for pose in loaded.poses() {
        assert!(Arc::ptr_eq(pose.face_list(), loaded.face_list()));
    }
}

#[test]
fn mismatched_pose_is_rejected_naming_both_files() {
    let dir = tempfile::tempdir().unwrap();
    write_folder(dir.path(), &generated_set(2));
    // Pose 2 gets another torus: other vertex count.
    write_obj(
        dir.path().join("2.obj"),
        &torus(20, 12, 1.0, 0.3, 0.0, 1).unwrap(),
    )
    .unwrap();
    let err = PoseSet::from_obj_folder("torus", dir.path(), "rest.obj").unwrap_err();
    let message = err.to_string();
    assert!(
        matches!(err, DataError::Geom(GeomError::ConnectivityMismatch { .. })),
        "{message}"
    );
    assert!(
        message.contains("rest.obj") && message.contains("2.obj"),
        "{message}"
    );

    // Same vertex count, one face changed.
    let t = generated_set(0).template().clone();
    let mut faces = t.faces().to_vec();
    faces[7].swap(0, 1);
    let other = TriMesh::new("flipped.obj", t.positions().to_vec(), faces).unwrap();
    let err = PoseSet::new("t", t, vec![other]).unwrap_err();
    assert!(err.to_string().contains("face 7"), "{err}");
}

#[test]
fn missing_template_and_empty_folder_are_clear() {
    let dir = tempfile::tempdir().unwrap();
    let err = PoseSet::from_obj_folder("x", dir.path(), "rest.obj").unwrap_err();
    assert!(matches!(err, DataError::Missing { .. }), "{err}");
    write_obj(dir.path().join("rest.obj"), generated_set(0).template()).unwrap();
    let err = PoseSet::from_obj_folder("x", dir.path(), "rest.obj").unwrap_err();
    assert!(matches!(err, DataError::NoPoses { .. }), "{err}");
}

#[test]
fn normalized_set_fits_unit_cube_and_maps_back() {
    let set = generated_set(2);
    let n = set.normalized().unwrap();
    let b = n.template().bounding_box();
    assert!((b.extent().max_element() - 1.0).abs() < 1e-12);
    let t = n.transform().unwrap();
    let twice = n.normalized().unwrap();
    let t2 = twice.transform().unwrap();
    for (p, q) in set
        .pose(1)
        .unwrap()
        .positions()
        .iter()
        .zip(twice.pose(1).unwrap().positions())
    {
        assert!(p.distance(t2.invert(*q)) < 1e-12);
        assert!(p.distance(t.invert(t.apply(*p))) < 1e-12);
    }
}

#[test]
fn gltf_clips_become_one_set() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../assets/gltf/RiggedSimple.glb"
    );
    if !Path::new(path).is_file() {
        eprintln!("skipping: {path} is absent");
        return;
    }
    let set = npr_data::characters::gltf_pose_set(path, 5).unwrap();
    assert_eq!(set.name(), "RiggedSimple");
    assert_eq!(set.len(), 5);
    for pose in set.poses() {
        assert!(Arc::ptr_eq(pose.face_list(), set.face_list()));
    }
}

/// 300 poses of a 13380-vertex mesh (the size of the anny body): 96 MB of f64 positions.
/// Ignored by default because it writes 96 MB; run with
/// `cargo test -p npr-data --test pose_set_cache -- --ignored --nocapture`.
#[test]
#[ignore = "writes a 96 MB cache; a timing check"]
fn cache_loads_300_body_sized_poses_under_a_second() {
    let template = torus(223, 60, 1.0, 0.3, 0.0, 1).unwrap();
    assert_eq!(template.vertex_count(), 13380);
    let poses = (0..300)
        .map(|k| {
            let s = 1.0 + k as f64 * 1e-3;
            let positions = template.positions().iter().map(|p| *p * s).collect();
            template
                .with_positions(format!("pose-{k}"), positions)
                .unwrap()
        })
        .collect();
    let set = PoseSet::new("body-sized", template, poses).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.nprpose");
    let start = std::time::Instant::now();
    set.write_cache(&path).unwrap();
    let written = start.elapsed();
    let start = std::time::Instant::now();
    let back = PoseSet::read_cache(&path).unwrap();
    let read = start.elapsed();
    eprintln!(
        "{} bytes: write {written:?}, read {read:?}",
        std::fs::metadata(&path).unwrap().len()
    );
    assert_eq!(back.len(), 300);
    assert!(read.as_secs_f64() < 1.0, "{read:?}");
}
