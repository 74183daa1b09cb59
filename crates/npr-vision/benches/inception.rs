//! Pool3 features of a batch of 16 renders (CesiumMan, four views at four sizes, 2×2
//! supersampled) with the FID Inception-v3: preprocessing included, one forward of
//! [`npr_vision::inception::DEFAULT_BATCH`] images.
//!
//! Needs the weights of `cargo xtask fetch-inception` (`NPR_INCEPTION`, else target/inception/)
//! and skips, saying so, without them. It writes the renders it times to
//! `<dir>/bench-renders/` so that `scripts/fid/inception_reference.py --time` times PyTorch on
//! the same images.

use std::path::{Path, PathBuf};

use criterion::{Criterion, criterion_group, criterion_main};
use npr_io::gltf::GltfAsset;
use npr_render::{GridOptions, Image, SURFACE_COLOR, View, render_views, write_png};
use npr_vision::InceptionV3;
use npr_vision::inception::weights;

fn renders() -> Vec<Image> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/gltf/CesiumMan.glb");
    let mesh = GltfAsset::open(&path)
        .and_then(|a| a.rest_mesh())
        .expect("the bundled CesiumMan.glb loads");
    let mut out = Vec::new();
    for size in [256, 320, 384, 512] {
        for view in [View::Front, View::Left, View::Back, View::ThreeQuarter] {
            let mut options = GridOptions::default();
            options.render.width = size;
            options.render.height = size;
            out.push(render_views(&mesh, SURFACE_COLOR, &[view], &options).expect("renders"));
        }
    }
    out
}

fn features_of_16_renders(c: &mut Criterion) {
    let dir = std::env::var_os("NPR_INCEPTION")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/inception"));
    let path = weights::safetensors_path(&dir);
    if !path.is_file() {
        println!(
            "skipped: no {} (run `cargo xtask fetch-inception`)",
            path.display()
        );
        return;
    }
    let net = InceptionV3::load(&path, &candle_core::Device::Cpu).expect("the weights load");
    let images = renders();
    let out = dir.join("bench-renders");
    std::fs::create_dir_all(&out).expect("the bench-renders folder");
    for (i, img) in images.iter().enumerate() {
        write_png(out.join(format!("render_{i:02}.png")), img).expect("writes the render");
    }
    c.bench_function("inception_features_16_renders", |b| {
        b.iter(|| net.features(&images).expect("features"))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = features_of_16_renders
}
criterion_main!(benches);
