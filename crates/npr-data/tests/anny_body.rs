//! The anny body model; skips unless `cargo xtask fetch-data` has unpacked it in target/anny/.

use std::sync::OnceLock;

use npr_data::anny::{AnnyModel, BODY_VERTICES, MacroParams, fetch};

fn model() -> Option<&'static AnnyModel> {
    static MODEL: OnceLock<Option<AnnyModel>> = OnceLock::new();
    MODEL
        .get_or_init(|| {
            let dir = fetch::default_dir();
            if !fetch::is_fetched(&dir) {
                eprintln!(
                    "skipping: anny assets absent in {} (run `cargo xtask fetch-data`)",
                    dir.display()
                );
                return None;
            }
            Some(AnnyModel::load(fetch::data_root(&dir)).unwrap())
        })
        .as_ref()
}

#[test]
fn body_mesh_and_weights() {
    let Some(m) = model() else { return };
    assert_eq!(m.base().vertex_count(), 19158);
    assert_eq!(m.body().vertex_count(), BODY_VERTICES);
    assert_eq!(m.body().face_count(), 2 * 13378);
    assert_eq!(m.rig().bones().len(), 163);
    assert_eq!(m.weights().vertex_count(), BODY_VERTICES);
    let err = m.weights().max_sum_error();
    eprintln!("max |Σw − 1| over body vertices: {err:.2e}");
    assert!(err < 1e-9, "{err}");
}

#[test]
fn default_identity_is_the_rest_mesh() {
    let Some(m) = model() else { return };
    let id = m.identity(&MacroParams::default()).unwrap();
    let max = id
        .positions()
        .iter()
        .zip(m.body().positions())
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(max < 1e-12, "{max}");
    // Another identity moves the body.
    let other = MacroParams {
        gender: 1.0,
        age: 0.8,
        muscle: 0.7,
        weight: 0.3,
    };
    let moved = m.identity(&other).unwrap();
    let shift = moved
        .positions()
        .iter()
        .zip(m.body().positions())
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(shift > 0.05, "{shift}");
}

#[test]
fn same_seed_same_poses() {
    let Some(m) = model() else { return };
    let p = MacroParams::default();
    let a = m.pose_set(&p, 3, 7).unwrap();
    let b = m.pose_set(&p, 3, 7).unwrap();
    let c = m.pose_set(&p, 3, 8).unwrap();
    for i in 0..3 {
        assert_eq!(a.poses()[i].positions(), b.poses()[i].positions());
        assert_ne!(a.poses()[i].positions(), c.poses()[i].positions());
    }
    // Poses move the body but keep it near its size (no exploding transforms).
    let rest = a.template().bounding_box().diagonal();
    for pose in a.poses() {
        let d = pose.bounding_box().diagonal();
        assert!(d > 0.5 * rest && d < 1.5 * rest, "{d} vs {rest}");
    }
}
