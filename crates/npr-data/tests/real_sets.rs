//! The real sets of the shared data folder; every test skips (with a message) when the folder
//! is absent. Archives are unpacked once into `target/shared-data/`.

use std::sync::Arc;
use std::time::Instant;

use npr_data::lbs::{CHARACTERS, RiggedMesh};
use npr_data::{DataPaths, PoseSet, characters, sumner};

fn paths() -> Option<DataPaths> {
    let mut paths =
        DataPaths::beside(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."));
    paths.shared = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data").into();
    if let Some(p) = std::env::var_os("NPR_SHARED_DATA") {
        paths.shared = p.into();
    }
    if paths.shared_available() {
        Some(paths)
    } else {
        eprintln!(
            "skipping: shared data folder {} is absent",
            paths.shared.display()
        );
        None
    }
}

fn assert_shares_one_face_list(set: &PoseSet) {
    for pose in set.poses() {
        assert!(
            Arc::ptr_eq(pose.face_list(), set.face_list()),
            "{}",
            pose.name()
        );
    }
}

#[test]
fn cat_lion_references_align() {
    let Some(paths) = paths() else { return };
    let pair = sumner::cat_lion(&paths).unwrap();
    assert_eq!(pair.source.len(), 9);
    assert_eq!(pair.target.len(), 9);
    assert_eq!(pair.source.vertex_count(), 7207);
    assert_eq!(pair.source.face_count(), 14410);
    assert_eq!(pair.target.vertex_count(), 5000);
    assert_eq!(pair.target.face_count(), 9996);
    assert_shares_one_face_list(&pair.source);
    assert_shares_one_face_list(&pair.target);
    assert!(pair.source.pose(6).unwrap().name().ends_with("cat-07.obj"));
    assert!(pair.target.pose(6).unwrap().name().ends_with("lion-07.obj"));
}

#[test]
fn horse_elephant_references_align() {
    let Some(paths) = paths() else { return };
    let pair = sumner::horse_elephant_poses(&paths).unwrap();
    assert_eq!((pair.source.len(), pair.target.len()), (10, 10));
    assert_eq!(pair.source.vertex_count(), 8431);
    assert_eq!(pair.source.face_count(), 16843);
    assert_eq!(pair.target.vertex_count(), 42321);
    assert_eq!(pair.target.face_count(), 84638);
    assert!(pair.source.pose(9).unwrap().name().ends_with("10.obj"));
    assert_shares_one_face_list(&pair.source);
    assert_shares_one_face_list(&pair.target);
}

#[test]
fn horse_elephant_gallop_references_align() {
    let Some(paths) = paths() else { return };
    let start = Instant::now();
    let pair = sumner::horse_elephant_gallop(&paths).unwrap();
    eprintln!("horse/elephant gallop loaded in {:?}", start.elapsed());
    assert_eq!((pair.source.len(), pair.target.len()), (48, 48));
    assert_eq!(pair.source.vertex_count(), 8431);
    assert_eq!(pair.target.vertex_count(), 42321);
    assert_shares_one_face_list(&pair.source);
    assert_shares_one_face_list(&pair.target);
    // Horse gallop frames share the horse-poses connectivity.
    let poses = sumner::horse_poses(&paths).unwrap();
    poses
        .template()
        .check_same_connectivity(pair.source.template())
        .unwrap();
}

#[test]
fn camel_reference_loads() {
    let Some(paths) = paths() else { return };
    let camel = sumner::camel_reference(&paths).unwrap();
    assert_eq!(camel.vertex_count(), 21887);
    assert_eq!(camel.face_count(), 43814);
}

#[test]
fn lbs_ground_truth_reproduces_posed_meshes() {
    let Some(paths) = paths() else { return };
    for (name, vertices, bones) in [
        ("wolf", 5075, 21),
        ("cow", 11666, 15),
        ("cheburashka", 6669, 11),
    ] {
        assert!(CHARACTERS.contains(&name));
        let rig = RiggedMesh::load(&paths, name).unwrap();
        assert_eq!(rig.rest.vertex_count(), vertices, "{name}");
        assert_eq!(rig.weights.bone_count(), bones, "{name}");
        assert!(!rig.poses.is_empty());
        let sum_error = rig.weights.max_sum_error();
        let r = rig.skinning_residuals().unwrap();
        let diagonal = rig.rest.bounding_box().diagonal();
        eprintln!(
            "{name}: {} V, {} bones, {} joints, {} poses, max |Σw − 1| = {sum_error:.2e}, skinning residual max {:.2e} / rms {:.2e} (bounding-box diagonal {diagonal:.2})",
            rig.rest.vertex_count(),
            rig.weights.bone_count(),
            rig.joints.len(),
            rig.poses.len(),
            r.max,
            r.rms
        );
        // The files print 6 or 7 significant digits. Measured (rms / max, bounding-box diagonal):
        // wolf 6.4e-7 / 7.3e-6 (10.3), cow 1.4e-4 / 2.0e-2 (268), cheburashka 8.7e-7 / 1.7e-4
        // (1.27): the rms is at print precision, a few vertices exceed it. Bounds relative to
        // the size:
        assert!(r.max < 5e-4 * diagonal, "{name}: {r:?}");
        assert!(r.rms < 2e-6 * diagonal, "{name}: {r:?}");
        assert_shares_one_face_list(&rig.pose_set().unwrap());
    }
}

#[test]
fn gltf_characters_sample_into_sets() {
    let Some(paths) = paths() else { return };
    let fox = characters::fox(&paths, 10).unwrap();
    assert_eq!(fox.len(), 30);
    assert_shares_one_face_list(&fox);
    let man = characters::cesium_man(&paths, 10).unwrap();
    assert_eq!(man.len(), 10);
    assert_shares_one_face_list(&man);
    eprintln!(
        "Fox: {} V / {} F; CesiumMan: {} V / {} F",
        fox.vertex_count(),
        fox.face_count(),
        man.vertex_count(),
        man.face_count()
    );
}

/// The animal set of the image metrics: every identity with its documented variation count, one
/// face list per identity, names as given; unknown names are refused by name.
#[test]
fn animal_set_has_every_identity_with_its_variations() {
    let Some(paths) = paths() else { return };
    let set = npr_data::animals::animal_set(&paths, &[], 5).unwrap();
    let counts: Vec<(&str, usize)> = set
        .iter()
        .map(|a| (a.poses.name(), a.poses.len()))
        .collect();
    assert_eq!(
        counts,
        [
            ("horse", 58),
            ("elephant", 58),
            ("cat", 9),
            ("lion", 9),
            ("wolf", 27),
            ("cow", 9),
            ("cheburashka", 16),
            ("fox", 15),
            ("cesium-man", 5),
        ]
    );
    for identity in &set {
        assert_shares_one_face_list(&identity.poses);
        assert!(!identity.source.is_empty());
    }
    let some = npr_data::animals::animal_set(&paths, &["lion".into(), "cat".into()], 5).unwrap();
    assert_eq!(
        some.iter().map(|a| a.poses.name()).collect::<Vec<_>>(),
        ["cat", "lion"]
    );
    let message = npr_data::animals::animal_set(&paths, &["camel".into()], 5)
        .unwrap_err()
        .to_string();
    assert!(
        message.contains("camel") && message.contains("cheburashka"),
        "{message}"
    );
}
