//! The committed body subset in assets/body/ (no network, no anny wheel needed, except for the
//! regeneration check).

use npr_data::anny::MacroParams;
use npr_data::anny::benchmark::Resolution;
use npr_data::embedded::{
    OOD_POSES, TEST_IDENTITIES, TEST_POSES, TRAIN_POSES, TRAIN_WIDE_POSES, default_body,
};

mod common;
use common::model;

#[test]
fn embedded_body_loads() {
    let body = default_body().unwrap();
    let (test, ood) = (body.eval().unwrap(), body.out_of_distribution().unwrap());
    assert!(body.held_out_marks().iter().all(|&h| h));
    assert_eq!(body.train().len(), TRAIN_POSES + TRAIN_WIDE_POSES);
    assert_eq!(test.source().len(), TEST_POSES);
    assert_eq!(test.targets().len(), TEST_IDENTITIES.len());
    let faces = body.train().template().faces();
    assert_eq!(body.train().vertex_count(), 1229);
    for set in [test.source()].into_iter().chain(test.targets()) {
        assert_eq!(set.len(), TEST_POSES);
        assert_eq!(set.template().faces(), faces);
    }
    assert_eq!(ood.targets().len(), TEST_IDENTITIES.len());
    for set in [ood.source()].into_iter().chain(ood.targets()) {
        assert_eq!(set.len(), OOD_POSES);
        assert_eq!(set.template().faces(), faces);
    }
    // The out-of-distribution sets: the same identities at rest, in other poses.
    assert_eq!(
        ood.source().template().positions(),
        body.train().template().positions()
    );
    for (ood, test) in ood.targets().iter().zip(test.targets()) {
        assert_eq!(ood.template().positions(), test.template().positions());
        assert_ne!(ood.poses()[0].positions(), test.poses()[0].positions());
    }
    assert_eq!(
        body.train().template().positions(),
        test.source().template().positions()
    );
    // Test identities differ from the default and from each other.
    assert_ne!(
        test.targets()[0].template().positions(),
        body.train().template().positions()
    );
    assert_ne!(
        test.targets()[0].template().positions(),
        test.targets()[1].template().positions()
    );
    // A human-sized body in decimetres (y up).
    let h = body.train().template().bounding_box().extent().y;
    assert!(h > 15.0 && h < 18.0, "{h}");
}

/// The committed training, test and out-of-distribution poses are what the samplers draw today
/// (so neither sampler changed); skips unless `cargo xtask fetch-data` has run.
#[test]
fn embedded_poses_match_the_samplers() {
    let Some(m) = model() else { return };
    let body = default_body().unwrap();
    let (test, ood) = (body.eval().unwrap(), body.out_of_distribution().unwrap());
    let resolution = Resolution::of(m, &npr_data::embedded::config()).unwrap();
    let default = MacroParams::default();
    let poses = npr_data::embedded::poses(m).unwrap();
    for (committed, rotations) in [
        (body.train(), &poses.train),
        (test.source(), &poses.test),
        (ood.source(), &poses.ood),
    ] {
        let fresh = resolution
            .posed_set(m, "fresh", &default, rotations)
            .unwrap();
        for (a, b) in committed.poses().iter().zip(fresh.poses()) {
            // The committed positions are rounded to f32 (relative error ≤ 6e-8).
            let worst = a
                .positions()
                .iter()
                .zip(b.positions())
                .map(|(p, q)| (*p - *q).abs().max_element() / (1.0 + q.abs().max_element()))
                .fold(0.0, f64::max);
            assert!(worst < 1e-7, "{}: {worst:e}", a.name());
        }
    }
}

/// The sets compiled into the crate are the committed files, set by set and pose by pose.
#[test]
fn compiled_in_sets_are_the_committed_files() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/body");
    let (built, files) = (
        default_body().unwrap(),
        npr_data::embedded::load_from(&dir).unwrap(),
    );
    let sets = |b: &npr_data::TransferSet| {
        let (test, ood) = (b.eval().unwrap(), b.out_of_distribution().unwrap());
        let mut all = vec![
            b.train().clone(),
            test.source().clone(),
            ood.source().clone(),
        ];
        all.extend(test.targets().iter().cloned());
        all.extend(ood.targets().iter().cloned());
        all
    };
    for (a, b) in sets(&built).iter().zip(sets(&files)) {
        assert_eq!(a.name(), b.name());
        assert_eq!(a.template().positions(), b.template().positions());
        for (p, q) in a.poses().iter().zip(b.poses()) {
            assert_eq!(p.positions(), q.positions());
        }
    }
}
