//! The committed body subset in assets/body/ (no network, no anny wheel needed).

use npr_data::embedded::{TEST_IDENTITIES, TEST_POSES, TRAIN_POSES, default_body};

#[test]
fn embedded_body_loads() {
    let body = default_body().unwrap();
    assert_eq!(body.train.len(), TRAIN_POSES);
    assert_eq!(body.test_source.len(), TEST_POSES);
    assert_eq!(body.tests.len(), TEST_IDENTITIES.len());
    let faces = body.train.template().faces();
    assert_eq!(body.train.vertex_count(), 1229);
    for set in [&body.test_source].into_iter().chain(&body.tests) {
        assert_eq!(set.len(), TEST_POSES);
        assert_eq!(set.template().faces(), faces);
    }
    assert_eq!(
        body.train.template().positions(),
        body.test_source.template().positions()
    );
    // Test identities differ from the default and from each other.
    assert_ne!(
        body.tests[0].template().positions(),
        body.train.template().positions()
    );
    assert_ne!(
        body.tests[0].template().positions(),
        body.tests[1].template().positions()
    );
    // A human-sized body in decimetres (y up).
    let h = body.train.template().bounding_box().extent().y;
    assert!(h > 15.0 && h < 18.0, "{h}");
}
