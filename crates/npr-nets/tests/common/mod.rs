//! Shared fixtures: a Fox frame from the bundled glTF, unit-cube normalized.

#![allow(dead_code)]

use std::path::PathBuf;

use candle_core::{Device, Tensor};
use candle_nn::VarMap;
use npr_geom::{DVec3, TriMesh, UnitCubeTransform};
use npr_io::gltf::GltfAsset;
use npr_nets::SeededInit;

/// The Fox template and one posed frame (Walk clip), both normalized by the template's box.
pub fn fox_frame() -> (TriMesh, TriMesh) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/gltf/Fox.glb");
    // npr-geom's loader directly (npr-data's pose sets wrap the same calls).
    let asset = GltfAsset::open(&path).expect("bundled Fox.glb loads");
    let template = asset.rest_mesh().unwrap();
    let walk = asset
        .clips()
        .iter()
        .find(|c| c.name == "Walk")
        .unwrap()
        .index;
    let pose = asset.sample_clip(walk, 5).unwrap().swap_remove(2);
    let t = UnitCubeTransform::of_mesh(&template).unwrap();
    (
        t.apply_mesh(&template).unwrap(),
        t.apply_mesh(&pose).unwrap(),
    )
}

/// `V  #V by 3` as an f32 tensor.
pub fn vertices_tensor(v: &[DVec3]) -> Tensor {
    let flat: Vec<f32> = v
        .iter()
        .flat_map(|p| p.to_array().map(|c| c as f32))
        .collect();
    Tensor::from_vec(flat, (v.len(), 3), &candle_core::Device::Cpu).unwrap()
}

/// `v − mean(v)`.
pub fn centred(v: &[DVec3]) -> Vec<DVec3> {
    let mean = v.iter().copied().sum::<DVec3>() / v.len() as f64;
    v.iter().map(|p| *p - mean).collect()
}

/// Mean over vertices and coordinates of the squared difference (a PMD without centring).
pub fn mse(a: &Tensor, b: &Tensor) -> f32 {
    (a - b)
        .unwrap()
        .sqr()
        .unwrap()
        .mean_all()
        .unwrap()
        .to_scalar::<f32>()
        .unwrap()
}

/// max |t| over all elements, in f64 whatever the dtype.
pub fn max_abs(t: &Tensor) -> f64 {
    t.to_dtype(candle_core::DType::F64)
        .unwrap()
        .abs()
        .unwrap()
        .flatten_all()
        .unwrap()
        .max(0)
        .unwrap()
        .to_scalar()
        .unwrap()
}

/// `dims` values of a normal distribution drawn from `seed` by the networks' own seeded
/// initializer (candle's `Tensor::randn` draws from an unseeded generator, which made a test's
/// outcome change from run to run).
pub fn seeded_randn(std: f32, dims: &[usize], seed: u64) -> Tensor {
    SeededInit::var_builder(&VarMap::new(), seed, &Device::Cpu)
        .get_with_hints(
            dims,
            "randn",
            candle_nn::Init::Randn {
                mean: 0.0,
                stdev: std.into(),
            },
        )
        .unwrap()
}
