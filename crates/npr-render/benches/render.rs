//! Rendering the bundled CesiumMan (4672 faces) from four views, 512×512 each, 2×2 supersampled.

use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use npr_io::gltf::GltfAsset;
use npr_render::{GridOptions, SURFACE_COLOR, View, render_views};

fn cesium_man_four_views(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/gltf/CesiumMan.glb");
    let mesh = GltfAsset::open(&path)
        .and_then(|a| a.rest_mesh())
        .expect("the bundled CesiumMan.glb loads");
    let views = [View::Front, View::Left, View::Back, View::ThreeQuarter];
    let options = GridOptions::default();
    c.bench_function("cesium_man_4_views_512", |b| {
        b.iter(|| render_views(&mesh, SURFACE_COLOR, &views, &options).expect("renders"))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = cesium_man_four_views
}
criterion_main!(benches);
