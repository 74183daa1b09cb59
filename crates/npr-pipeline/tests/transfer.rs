//! Transfer with freshly initialized networks (the properties hold for any weights): outputs
//! come back in the target's own frame, bad inputs are refused with clear messages.

use candle_core::Device;
use npr_geom::{DVec3, TriMesh};
use npr_nets::{NetsConfig, PoseNets};
use npr_pipeline::{PipelineError, PoseModel, TargetTemplate, Variant};

fn model(variant: Variant) -> (PoseModel, npr_data::EvalPoses) {
    let body = npr_data::embedded::default_body().unwrap();
    let nets = PoseNets::new(NetsConfig::small().with_variant(variant), 3, &Device::Cpu).unwrap();
    let model = PoseModel::new(nets, body.train().template()).unwrap();
    (model, body.eval().unwrap().clone())
}

fn moved(mesh: &TriMesh, scale: f64, offset: DVec3) -> TriMesh {
    let p = mesh
        .positions()
        .iter()
        .map(|p| *p * scale + offset)
        .collect();
    mesh.with_positions("moved", p).unwrap()
}

#[test]
fn results_follow_the_target_into_its_own_frame() {
    for variant in Variant::ALL {
        let (model, test) = model(variant);
        let template = test.targets()[0].template();
        let offset = DVec3::new(3.0, -1.0, 0.5);
        let here = TargetTemplate::new(template, variant).unwrap();
        let there = TargetTemplate::new(&moved(template, 2.5, offset), variant).unwrap();
        // Normalization makes transfer equivariant: the moved target gets the moved result.
        let pose = &test.source().poses()[1];
        let a = model.transfer(pose, &here).unwrap();
        let b = model.transfer(pose, &there).unwrap();
        let worst = a
            .positions()
            .iter()
            .zip(b.positions())
            .map(|(p, q)| (*p * 2.5 + offset).distance(*q))
            .fold(0.0, f64::max);
        // f32 networks on coordinates of size ~3: relative 1e-6.
        assert!(worst < 1e-4, "{variant}: {worst}");
    }
}

#[test]
fn bad_inputs_are_refused_with_names() {
    let (model, test) = model(Variant::Jacobian);
    let target = TargetTemplate::new(test.targets()[0].template(), Variant::Vertex).unwrap();
    let latent = model.extract(&test.source().poses()[0]).unwrap();
    let err = model.decode(&latent, &target).unwrap_err();
    assert!(
        matches!(err, PipelineError::InvalidArgument { name: "target", .. }),
        "{err}"
    );
    assert!(err.to_string().contains("vertex variant"), "{err}");
    // A pose of another mesh (the Fox) is not a pose of the source.
    let fox = npr_io::gltf::GltfAsset::open(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/gltf/Fox.glb"),
    )
    .unwrap()
    .rest_mesh()
    .unwrap();
    let err = model.extract(&fox).unwrap_err().to_string();
    assert!(err.contains("vert"), "{err}");
}

/// Saving a model again (a finished training resumed) keeps what was made from it in its
/// folder; saving other networks there drops it, since it was fitted on the old ones.
#[test]
fn saving_keeps_products_of_the_same_networks_only() {
    let (model, _) = model(Variant::Jacobian);
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("model");
    model.save(&folder).unwrap();
    for product in [npr_pipeline::REFINED_DIR, npr_pipeline::DIFFUSION_DIR] {
        let inner = folder.join(product).join("inner");
        std::fs::create_dir_all(&inner).unwrap();
        std::fs::write(inner.join("weights.bin"), b"fitted").unwrap();
    }
    model.save(&folder).unwrap();
    for product in [npr_pipeline::REFINED_DIR, npr_pipeline::DIFFUSION_DIR] {
        let kept = folder.join(product).join("inner/weights.bin");
        assert_eq!(
            std::fs::read(&kept).unwrap(),
            b"fitted",
            "{}",
            kept.display()
        );
    }
    let other = PoseNets::new(
        NetsConfig::small().with_variant(Variant::Jacobian),
        4,
        &Device::Cpu,
    )
    .unwrap();
    let body = npr_data::embedded::default_body().unwrap();
    PoseModel::new(other, body.train().template())
        .unwrap()
        .save(&folder)
        .unwrap();
    for product in [npr_pipeline::REFINED_DIR, npr_pipeline::DIFFUSION_DIR] {
        assert!(
            !folder.join(product).exists(),
            "{product} kept for other networks"
        );
    }
    PoseModel::load(&folder, &Device::Cpu).unwrap();
}
