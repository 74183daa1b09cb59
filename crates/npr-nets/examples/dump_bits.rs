//! Temporary: bits of latents and applier outputs for bit-for-bit comparisons.
#[path = "../tests/common/mod.rs"]
mod common;
use candle_core::Device;
use npr_geom::ops::{FaceGradients, face_centroids};
use npr_nets::{NetsConfig, PoseNets, Tokens};
fn main() {
    let (template, pose) = common::fox_frame();
    let grads = FaceGradients::new(&template).unwrap();
    let mut out = String::new();
    for (name, config) in [
        ("small", NetsConfig::small()),
        ("default", NetsConfig::default()),
        ("vertex", NetsConfig::small().vertex_variant()),
        (
            "scaled",
            NetsConfig::small()
                .with_length_scales_of(&face_centroids(&template))
                .unwrap(),
        ),
    ] {
        let nets = PoseNets::new(config, 7, &Device::Cpu).unwrap();
        let (tokens, queries) = if name == "vertex" {
            (Tokens::vertices(&pose), template.positions().to_vec())
        } else {
            (
                Tokens::faces(&grads, &pose).unwrap(),
                face_centroids(&template),
            )
        };
        let plan = nets.extractor().plan(tokens.positions(), 0).unwrap();
        let z = nets.extractor().forward(&tokens, &plan).unwrap();
        let loss = z.features().sqr().unwrap().sum_all().unwrap();
        let g = loss.backward().unwrap();
        let vars = nets.varmap().data().lock().unwrap();
        let mut names: Vec<_> = vars.keys().cloned().collect();
        names.sort();
        let mut h: u64 = 0xcbf29ce484222325;
        let mut mix = |v: Vec<f32>| {
            for x in v {
                h = (h ^ x.to_bits() as u64).wrapping_mul(0x100000001b3);
            }
        };
        mix(z.features().flatten_all().unwrap().to_vec1().unwrap());
        mix(z.global().to_vec1().unwrap());
        let j = nets.applier().forward(&z, &queries).unwrap();
        mix(j.flatten_all().unwrap().to_vec1().unwrap());
        for n in &names {
            if let Some(t) = g.get(vars[n].as_tensor()) {
                mix(t.flatten_all().unwrap().to_vec1().unwrap());
            }
        }
        out += &format!("{name} {h:016x} {}\n", names.len());
    }
    print!("{out}");
}
