//! Hot paths of npr-io: the morph-target GLB export of a motion sequence and OBJ reading of a
//! 10k-vertex mesh.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use npr_geom::primitives::torus;
use npr_io::gltf::{MorphExportOptions, morph_animation_glb};
use npr_io::obj::{parse_obj, write_obj_to};

/// The 10k-vertex torus of npr-geom's bench (`torus(100, 100, 1, 0.35, 0.1, 1)`).
fn mesh() -> npr_geom::TriMesh {
    torus(100, 100, 1.0, 0.35, 0.1, 1).expect("valid torus")
}

fn export(c: &mut Criterion) {
    // 48 frames (two seconds at 24 fps) of a 10k-vertex torus bending about the x axis.
    let base = mesh();
    let frames: Vec<_> = (0..48)
        .map(|k| {
            let angle = 0.02 * k as f64;
            let positions = base
                .positions()
                .iter()
                .map(|p| {
                    let (sin, cos) = (angle * p.x).sin_cos();
                    npr_geom::DVec3::new(p.x, cos * p.y - sin * p.z, sin * p.y + cos * p.z)
                })
                .collect();
            base.with_positions(format!("frame {k}"), positions)
                .expect("same vertex count")
        })
        .collect();
    let options = MorphExportOptions {
        frame_rate: 24.0,
        ..MorphExportOptions::default()
    };
    let mut g = c.benchmark_group("export");
    g.sample_size(20);
    g.bench_function("glb_48_frames_of_10k", |b| {
        b.iter(|| morph_animation_glb(black_box(&base), black_box(&frames), &options).unwrap())
    });
    g.finish();
}

fn obj(c: &mut Criterion) {
    let mut text = Vec::new();
    write_obj_to(&mut text, &mesh()).expect("in-memory write");
    let mut g = c.benchmark_group("obj");
    g.bench_function("parse_10k", |b| {
        b.iter(|| parse_obj(black_box(&text), std::path::Path::new("torus.obj")).unwrap())
    });
    g.finish();
}

criterion_group!(benches, export, obj);
criterion_main!(benches);
