//! The reduced topology mapping and the body benchmark; skips unless `cargo xtask fetch-data`
//! has unpacked the anny assets in target/anny/.

use std::sync::OnceLock;

use npr_data::PoseSet;
use npr_data::anny::benchmark::{
    BenchmarkConfig, BenchmarkManifest, Resolution, file_path, make_benchmark,
};
use npr_data::anny::{
    BODY_VERTICES, MacroParams, PoseSampler, REDUCED_TOPOLOGY, Retopology, TOPOLOGY_SCALE,
    mean_distance, read_topology_file,
};
use npr_geom::DVec3;

mod common;
use common::model;

fn retopology() -> Option<&'static Retopology> {
    static R: OnceLock<Option<Retopology>> = OnceLock::new();
    R.get_or_init(|| Some(Retopology::load(model()?, REDUCED_TOPOLOGY).unwrap()))
        .as_ref()
}

#[test]
fn reduced_topology_aligns_with_the_body() {
    let (Some(m), Some(r)) = (model(), retopology()) else {
        return;
    };
    assert_eq!(r.mesh().vertex_count(), 1229);
    let a = r.alignment();
    eprintln!("{REDUCED_TOPOLOGY} × {TOPOLOGY_SCALE}: {a:?}");
    assert!(a.mean < 1e-3 * a.body_height, "{a:?}");
    // anny's +90° about x applied to the topology alone (not to the body) does not fit.
    let file = read_topology_file(m, REDUCED_TOPOLOGY).unwrap();
    let rotated: Vec<DVec3> = file
        .positions()
        .iter()
        .map(|p| TOPOLOGY_SCALE * DVec3::new(p.x, -p.z, p.y))
        .collect();
    let off = mean_distance(m.body(), &rotated);
    eprintln!("with R_x(90°) on the topology only: mean distance {off:.3}");
    assert!(off > 100.0 * a.mean);
}

#[test]
fn reduced_weights_and_identities_follow_the_body() {
    let (Some(m), Some(r)) = (model(), retopology()) else {
        return;
    };
    assert!(r.weights().max_sum_error() < 1e-9);
    // A shaped identity maps by the same barycentric coordinates: the reduced body lies on the
    // shaped full body.
    let p = MacroParams {
        weight: 0.9,
        height: 0.2,
        ..MacroParams::default()
    };
    let all = m.identity_positions(&p).unwrap();
    let full = m
        .body()
        .with_positions("shaped", all[..BODY_VERTICES].to_vec())
        .unwrap();
    let reduced = r.map_positions(full.positions()).unwrap();
    let d = mean_distance(&full, &reduced);
    assert!(d < 1e-9, "{d}");
    // Posed: the reduced pose stays close to the full-resolution pose surface.
    let poses = &PoseSampler::main(m.rig(), 5).unwrap().take(2);
    let f = Resolution::Full.posed_set(m, "f", &p, poses).unwrap();
    let red = Resolution::Reduced(Box::new(r.clone()))
        .posed_set(m, "r", &p, poses)
        .unwrap();
    for (a, b) in f.poses().iter().zip(red.poses()) {
        let d = mean_distance(a, b.positions());
        eprintln!("reduced pose vs full pose surface: mean distance {d:.4} dm");
        assert!(d < 0.02, "{d}");
    }
}

#[test]
fn small_benchmark_is_seeded_and_complete() {
    let Some(m) = model() else { return };
    let config = BenchmarkConfig {
        train_poses: 3,
        test_poses: 2,
        close: 1,
        wide: 1,
        ood_poses: 2,
        reduced: true,
        ..BenchmarkConfig::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let report = make_benchmark(m, &config, dir.path()).unwrap();
    // train, test-source, ood-source, test-00, ood-00, test-01, ood-01, train-00, train-01,
    // benchmark.json
    assert_eq!((report.vertices, report.files.len()), (1229, 10));
    let train = PoseSet::read_cache(file_path(dir.path(), "train")).unwrap();
    let source = PoseSet::read_cache(file_path(dir.path(), "test-source")).unwrap();
    let t0 = PoseSet::read_cache(file_path(dir.path(), "test-00")).unwrap();
    let t1 = PoseSet::read_cache(file_path(dir.path(), "test-01")).unwrap();
    assert_eq!(
        (train.len(), source.len(), t0.len(), t1.len()),
        (3, 2, 2, 2)
    );
    assert_eq!(train.template().positions(), source.template().positions());
    assert_ne!(train.poses()[0].positions(), source.poses()[0].positions());
    assert_ne!(t0.template().positions(), t1.template().positions());
    assert_eq!(train.template().faces(), t1.template().faces());
    // The out-of-distribution files: the same identities in other poses.
    let ood = PoseSet::read_cache(file_path(dir.path(), "ood-source")).unwrap();
    let o1 = PoseSet::read_cache(file_path(dir.path(), "ood-01")).unwrap();
    assert_eq!((ood.len(), o1.len()), (2, 2));
    assert_eq!(ood.template().positions(), source.template().positions());
    assert_eq!(o1.template().positions(), t1.template().positions());
    assert_ne!(ood.poses()[0].positions(), source.poses()[0].positions());
    // The paper's protocol: the identities in the source's training poses.
    let s1 = PoseSet::read_cache(file_path(dir.path(), "train-01")).unwrap();
    assert_eq!(s1.len(), 3);
    assert_eq!(s1.template().positions(), t1.template().positions());
    assert_ne!(s1.poses()[0].positions(), t1.poses()[0].positions());
    // Regenerating gives the same bytes.
    let again = tempfile::tempdir().unwrap();
    make_benchmark(m, &config, again.path()).unwrap();
    for f in [
        "train",
        "test-source",
        "test-00",
        "test-01",
        "ood-source",
        "ood-00",
        "ood-01",
        "train-00",
        "train-01",
    ] {
        let a = std::fs::read(file_path(dir.path(), f)).unwrap();
        let b = std::fs::read(file_path(again.path(), f)).unwrap();
        assert!(a == b, "{f} differs between runs");
    }
    let manifest = BenchmarkManifest::read(dir.path()).unwrap();
    assert_eq!(manifest.test_identities.len(), 2);
    assert_eq!(manifest.ood_poses, 2);
    assert_eq!(manifest.ood_source, "ood-source.poseset");
    assert_eq!(manifest.test_identities[1].ood_file, "ood-01.poseset");
    assert_eq!(manifest.seeds.ood, config.ood_seed);
    // Every name in the manifest is a set of the folder, of the manifest's sizes.
    let names = [&manifest.train, &manifest.test_source, &manifest.ood_source]
        .into_iter()
        .chain(
            manifest
                .test_identities
                .iter()
                .flat_map(|t| [&t.file, &t.ood_file, &t.train_file]),
        );
    for name in names {
        let set = npr_data::PoseSet::read_cache(dir.path().join(name)).unwrap();
        assert_eq!(
            (set.vertex_count(), set.face_count()),
            (manifest.vertices, manifest.faces),
            "{name}"
        );
    }
    // What the evaluation reads is what the generator wrote.
    assert_eq!(BenchmarkManifest::read(again.path()).unwrap(), manifest);
    // As one transfer set: the test poses held out, the first training poses seen.
    let set = manifest.transfer_set(dir.path(), 2, true).unwrap();
    assert_eq!(set.held_out_marks(), [true, true, false, false]);
    let seen = set.seen().unwrap().unwrap();
    assert_eq!(
        seen.targets()[1].poses()[1].positions(),
        s1.poses()[1].positions()
    );
    assert_eq!(set.out_of_distribution().unwrap().targets().len(), 2);
    let missing = BenchmarkManifest::read(&dir.path().join("nowhere"))
        .unwrap_err()
        .to_string();
    assert!(missing.contains("make-body-benchmark"), "{missing}");
}
