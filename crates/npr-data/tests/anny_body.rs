//! The anny body model; skips unless `cargo xtask fetch-data` has unpacked it in target/anny/.

use npr_data::anny::benchmark::Resolution;
use npr_data::anny::pose_stats::{Regions, joint_angle_statistics, pose_statistics};
use npr_data::anny::{
    BODY_VERTICES, IdentitySampler, MAIN_JOINT_LIMITS, MacroParams, RACES, SamplerKind, read_target,
};

mod common;
use common::model;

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
fn default_identity_is_base_plus_the_average_race() {
    let Some(m) = model() else { return };
    let id = m.identity(&MacroParams::default()).unwrap();
    // MakeHuman's default: base + Σ over races and genders of 1/6 · <race>-<gender>-young (the
    // universal young/average targets are empty).
    let mut expected = m.base().positions().to_vec();
    for race in RACES {
        for gender in ["female", "male"] {
            let path = m.root().join(format!(
                "mpfb2/targets/macrodetails/{race}-{gender}-young.target.gz"
            ));
            for (v, d) in read_target(&path).unwrap() {
                expected[v as usize] += d / 6.0;
            }
        }
    }
    let err = id
        .positions()
        .iter()
        .zip(&expected)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(err < 1e-12, "{err}");
    let offset = id
        .positions()
        .iter()
        .zip(m.body().positions())
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    eprintln!("default identity vs raw base.obj body: max offset {offset:.3} dm");
}

#[test]
fn height_weight_and_proportions_move_the_body() {
    let Some(m) = model() else { return };
    let h = |height| {
        let p = MacroParams {
            height,
            ..MacroParams::default()
        };
        m.identity(&p).unwrap().bounding_box().extent().y
    };
    let (short, mid, tall) = (h(0.0), h(0.5), h(1.0));
    eprintln!("body height at height 0 / 0.5 / 1: {short:.2} / {mid:.2} / {tall:.2} dm");
    assert!(short < mid - 0.5 && tall > mid + 0.5);
    let heavy = MacroParams {
        weight: 1.0,
        ..MacroParams::default()
    };
    // Weight moves the body outwards: the mean distance to the vertical axis grows.
    let spread = |p: &MacroParams| {
        let b = m.identity(p).unwrap();
        let c = b.bounding_box().center();
        b.positions()
            .iter()
            .map(|q| ((q.x - c.x).powi(2) + (q.z - c.z).powi(2)).sqrt())
            .sum::<f64>()
            / b.vertex_count() as f64
    };
    let (heavy_r, mid_r) = (spread(&heavy), spread(&MacroParams::default()));
    eprintln!("mean distance to the vertical axis at weight 0.5 / 1: {mid_r:.3} / {heavy_r:.3} dm");
    assert!(heavy_r > mid_r);
    let other = MacroParams {
        proportions: 1.0,
        ..MacroParams::default()
    };
    let shift = m
        .identity(&other)
        .unwrap()
        .positions()
        .iter()
        .zip(m.identity(&MacroParams::default()).unwrap().positions())
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(shift > 0.05, "{shift}");
    assert!(m.identity(&MacroParams { age: 2.0, ..other }).is_err());
}

#[test]
fn sampled_identities_are_valid_bodies() {
    let Some(m) = model() else { return };
    let ids = IdentitySampler::new(5).test_identities(1, 2);
    for p in &ids {
        let body = m.identity(p).unwrap();
        let e = body.bounding_box().extent();
        // An adult: between 1.3 and 2.2 m tall (decimetres), not degenerate.
        assert!(e.y > 13.0 && e.y < 22.0, "{p:?}: {e}");
    }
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

#[test]
fn pose_statistics_of_plausible_poses() {
    let Some(m) = model() else { return };
    // 30 poses here (debug build); `cargo run --release -p npr-data --example body_poses`
    // measures 300 (docs/data.md).
    let set = m.pose_set(&MacroParams::default(), 30, 11).unwrap();
    let regions = Regions::new(m.rig(), m.weights());
    eprintln!(
        "{} torso and {} forearm/hand vertices, {} edges",
        regions.torso.len(),
        regions.forearm_hand.len(),
        npr_geom::ops::unique_edges(set.template().faces()).len()
    );
    let s = pose_statistics(set.template(), set.poses(), &regions).unwrap();
    eprintln!("{s:?}");
    assert_eq!(s.poses_penetrating, 0.0);
    assert_eq!(s.poses_in_capsule, 0.0);
    assert!(s.edge_mean < 0.05 && s.edge_above_one < 0.002, "{s:?}");
    let rest = pose_statistics(set.template(), &[set.template().clone()], &regions).unwrap();
    assert_eq!((rest.edge_max, rest.inside_max), (0.0, 0.0));
}

#[test]
fn wide_poses_are_plausible_and_out_of_distribution() {
    let Some(m) = model() else { return };
    // 20 poses here (debug build); `cargo run --release -p npr-data --example body_poses`
    // measures 300 of each sampler (docs/data.md).
    let (poses, rejected) = m.plausible_poses(SamplerKind::Wide, 13, 20).unwrap();
    let (again, _) = m.plausible_poses(SamplerKind::Wide, 13, 20).unwrap();
    assert_eq!(poses, again);
    let (main, _) = m.plausible_poses(SamplerKind::Main, 13, 20).unwrap();
    eprintln!("wide: 20 kept, {rejected} rejected");
    let set = Resolution::Full
        .posed_set(m, "wide", &MacroParams::default(), &poses)
        .unwrap();
    let regions = Regions::new(m.rig(), m.weights());
    let s = pose_statistics(set.template(), set.poses(), &regions).unwrap();
    eprintln!("{s:?}");
    // The rejection keeps forearms and hands out of the torso and out of the rest of the body.
    assert_eq!((s.poses_penetrating, s.poses_penetrating_body), (0.0, 0.0));
    let rest = set.template().bounding_box().diagonal();
    for pose in set.poses() {
        let d = pose.bounding_box().diagonal();
        assert!(d > 0.5 * rest && d < 1.5 * rest, "{d} vs {rest}");
    }
    let wide = joint_angle_statistics(m.rig(), &MAIN_JOINT_LIMITS, &poses).unwrap();
    let narrow = joint_angle_statistics(m.rig(), &MAIN_JOINT_LIMITS, &main).unwrap();
    eprintln!(
        "mean joint angle: main {:.1}°, wide {:.1}°",
        narrow.mean, wide.mean
    );
    assert!(wide.mean > 1.5 * narrow.mean);
    assert_eq!(wide.poses_outside, 1.0);
}

#[test]
fn identity_rotations_reproduce_the_rest_mesh() {
    let Some(m) = model() else { return };
    for params in [MacroParams::default(), IdentitySampler::new(7).sample(0.2)] {
        let all = m.identity_positions(&params).unwrap();
        let joints = m.joints(&params).unwrap();
        let rest = &all[..BODY_VERTICES];
        let identity = vec![glam::DMat3::IDENTITY; m.rig().bones().len()];
        let posed = joints.pose(m.rig(), rest, m.weights(), &identity).unwrap();
        let worst = posed
            .iter()
            .zip(rest)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0f64, f64::max);
        assert!(
            worst < 1e-12,
            "identity rotations moved a vertex by {worst:e}"
        );
    }
}
