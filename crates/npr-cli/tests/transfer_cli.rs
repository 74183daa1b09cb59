//! `npr transfer` end to end with an untrained model (the command's plumbing does not depend on
//! the weights): outputs per target and sequence, and friendly errors.

use std::path::{Path, PathBuf};
mod common;

use common::npr;

use candle_core::Device;
use npr_nets::{NetsConfig, PoseNets};
use npr_pipeline::{PoseModel, Variant};

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/body")
}

fn model_dir(root: &Path) -> PathBuf {
    let body = npr_data::embedded::default_body().unwrap();
    let nets = PoseNets::new(
        NetsConfig::small().with_variant(Variant::Jacobian),
        1,
        &Device::Cpu,
    )
    .unwrap();
    let model = PoseModel::new(nets, body.train().template()).unwrap();
    let dir = root.join("model");
    model.save(&dir).unwrap();
    dir
}

#[test]
fn transfers_a_pose_cache_to_a_target_with_obj_glb_and_png() {
    let root = tempfile::tempdir().unwrap();
    let model = model_dir(root.path());
    let out = root.path().join("out");
    let source = assets().join("test-source.poseset.gz");
    let target = assets().join("test-10.poseset.gz");
    let o = npr(&[
        "transfer",
        "--model",
        model.to_str().unwrap(),
        "--source",
        source.to_str().unwrap(),
        "--target",
        target.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--render",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let seq = out.join("test-10/test-source");
    let objs = std::fs::read_dir(&seq).unwrap().count();
    assert_eq!(objs, 16);
    assert!(out.join("test-10/test-source.glb").is_file());
    assert!(out.join("test-10/test-source.png").is_file());
    // The outputs are in the target's frame: same bounding-box scale as its template.
    let first = npr_io::obj::read_obj(seq.join("test-source_pose_0.obj")).unwrap();
    let template = npr_data::open_template(&target).unwrap();
    let (a, b) = (
        first.bounding_box().diagonal(),
        template.bounding_box().diagonal(),
    );
    assert!((a / b - 1.0).abs() < 0.5, "{a} vs {b}");
}

#[test]
fn bad_inputs_get_clear_messages() {
    let root = tempfile::tempdir().unwrap();
    let model = model_dir(root.path());
    let target = assets().join("test-10.poseset.gz");
    let not_model = npr(&[
        "transfer",
        "--model",
        root.path().join("nothing").to_str().unwrap(),
        "--source",
        "x.obj",
        "--target",
        target.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&not_model.stderr);
    assert!(!not_model.status.success());
    assert!(err.contains("not a model folder"), "{err}");

    let fox = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/gltf/Fox.glb");
    let wrong = npr(&[
        "transfer",
        "--model",
        model.to_str().unwrap(),
        "--source",
        fox.to_str().unwrap(),
        "--target",
        target.to_str().unwrap(),
        "--out",
        root.path().join("out").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&wrong.stderr);
    assert!(!wrong.status.success());
    assert!(
        err.contains("does not share the connectivity") && err.contains("Fox.glb"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    let unknown = npr(&[
        "transfer",
        "--model",
        model.to_str().unwrap(),
        "--source",
        target.to_str().unwrap(),
        "--target",
        "mesh.stl",
    ]);
    let err = String::from_utf8_lossy(&unknown.stderr);
    assert!(err.contains("mesh.stl") && err.contains(".obj"), "{err}");
}

/// `npr train-diffusion`'s choices are checked with messages that name the option and the fix:
/// unknown names, and per-anchor standardization on a model whose g samples posed (its latents
/// have no anchors).
#[test]
fn train_diffusion_options_get_clear_messages() {
    let root = tempfile::tempdir().unwrap();
    let model = model_dir(root.path());
    let poses = assets().join("test-source.poseset.gz");
    let run = |option: &str, value: &str| {
        let o = npr(&[
            "train-diffusion",
            "--model",
            model.to_str().unwrap(),
            "--poses",
            poses.to_str().unwrap(),
            "--steps",
            "1",
            option,
            value,
        ]);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(!err.contains("panicked"), "{err}");
        err
    };
    let err = run("--prediction", "x0");
    assert!(
        err.contains("--prediction x0") && err.contains("noise or velocity"),
        "{err}"
    );
    let err = run("--standardization", "per-pose");
    assert!(
        err.contains("--standardization per-pose") && err.contains("per-anchor or per-channel"),
        "{err}"
    );
    // NetsConfig::small samples posed: no anchors to standardize by.
    let err = run("--standardization", "per-anchor");
    assert!(
        err.contains("anchors") && err.contains("use per-channel"),
        "{err}"
    );
}
