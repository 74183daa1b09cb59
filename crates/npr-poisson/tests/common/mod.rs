//! Shared helpers of the tests, benches and examples of npr-poisson: generated meshes, the
//! shared data sets (skipped with a message when absent) and error measures.
//!
//! Included by path (`#[path = "../tests/common/mod.rs"] mod common;`) from benches and examples,
//! so not every user needs every function.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use npr_geom::{CleanOptions, DVec3, TriMesh, clean};
use npr_io::obj::read_obj;

/// `../shared/data` of the workspace, or `None` (with a message saying what is skipped).
pub fn data_dir(what: &str) -> Option<PathBuf> {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data"));
    if dir.is_dir() {
        Some(dir.to_path_buf())
    } else {
        eprintln!(
            "skipping {what}: shared data not found at {}",
            dir.display()
        );
        None
    }
}

/// A closed torus with `nu × nv` vertices (major radius 1, minor radius 0.35), `2 nu nv` faces.
pub fn torus(nu: usize, nv: usize) -> TriMesh {
    let (big, small) = (1.0, 0.35);
    let mut positions = Vec::with_capacity(nu * nv);
    for i in 0..nu {
        let u = std::f64::consts::TAU * i as f64 / nu as f64;
        for j in 0..nv {
            let v = std::f64::consts::TAU * j as f64 / nv as f64;
            let rho = big + small * v.cos();
            positions.push(DVec3::new(rho * u.cos(), rho * u.sin(), small * v.sin()));
        }
    }
    let id = |i: usize, j: usize| ((i % nu) * nv + (j % nv)) as u32;
    let mut faces = Vec::with_capacity(2 * nu * nv);
    for i in 0..nu {
        for j in 0..nv {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    TriMesh::new(format!("torus {nu}x{nv}"), positions, faces).expect("a valid torus")
}

/// A smooth non-rigid pose of `mesh`: a twist about z, a bend and an anisotropic stretch.
pub fn deform(mesh: &TriMesh, amount: f64) -> TriMesh {
    let positions = mesh
        .positions()
        .iter()
        .map(|&p| {
            let angle = amount * 1.2 * p.z + amount * 0.4 * p.x;
            let (s, c) = angle.sin_cos();
            let q = DVec3::new(c * p.x - s * p.y, s * p.x + c * p.y, p.z);
            DVec3::new(
                q.x * (1.0 + 0.3 * amount),
                q.y + amount * 0.25 * q.x * q.x,
                q.z * (1.0 - 0.2 * amount) + amount * 0.1 * (2.0 * q.y).sin(),
            )
        })
        .collect();
    mesh.with_positions(format!("{} deformed {amount}", mesh.name()), positions)
        .expect("a valid pose")
}

/// A Sumner pose set (`cat`, `lion`): the cleaned reference mesh and its nine cleaned poses.
pub fn sumner_set(name: &str) -> Option<(TriMesh, Vec<TriMesh>)> {
    let dir = data_dir(&format!("the {name} poses"))?.join(format!("sumner/{name}-poses"));
    let reference = read_obj(dir.join(format!("{name}-reference.obj"))).expect("reference OBJ");
    let cleaned = clean(
        &reference,
        &CleanOptions {
            keep_largest_component: true,
            ..CleanOptions::default()
        },
    )
    .expect("cleaning");
    let poses = (1..=9)
        .map(|i| {
            let pose = read_obj(dir.join(format!("{name}-{i:02}.obj"))).expect("pose OBJ");
            cleaned
                .map
                .apply(&pose)
                .expect("the pose shares the reference's connectivity")
        })
        .collect();
    Some((cleaned.mesh, poses))
}

/// The elephant rest mesh and poses, unpacked once into `target/shared-data/`.
pub fn elephant() -> Option<(TriMesh, Vec<TriMesh>)> {
    let data = data_dir("the elephant poses")?;
    let cache = Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../target/shared-data"
    ));
    let dir = cache.join("elephant-poses");
    if !dir.join("rest.obj").is_file() {
        std::fs::create_dir_all(cache).expect("create target/shared-data");
        let status = std::process::Command::new("tar")
            .arg("-xJf")
            .arg(data.join("sumner/elephant-poses.tar.xz"))
            .arg("-C")
            .arg(cache)
            .status()
            .expect("run tar");
        assert!(status.success(), "tar -xJf elephant-poses.tar.xz failed");
    }
    let rest = read_obj(dir.join("rest.obj")).expect("elephant rest OBJ");
    let cleaned = clean(
        &rest,
        &CleanOptions {
            keep_largest_component: true,
            ..CleanOptions::default()
        },
    )
    .expect("cleaning");
    let poses = (1..=10)
        .map(|i| {
            let pose = read_obj(dir.join(format!("{i}.obj"))).expect("elephant pose OBJ");
            cleaned.map.apply(&pose).expect("same connectivity")
        })
        .collect();
    Some((cleaned.mesh, poses))
}

/// Largest extent of the bounding box of `mesh`.
pub fn size(mesh: &TriMesh) -> f64 {
    mesh.bounding_box().extent().max_element()
}

/// Positions centred on their mean.
pub fn centred(points: &[DVec3]) -> Vec<DVec3> {
    let mean = points.iter().copied().sum::<DVec3>() / points.len() as f64;
    points.iter().map(|&p| p - mean).collect()
}

/// Largest distance between corresponding points after centring both sets on their means.
pub fn max_error_up_to_translation(a: &[DVec3], b: &[DVec3]) -> f64 {
    assert_eq!(a.len(), b.len());
    centred(a)
        .iter()
        .zip(centred(b))
        .map(|(p, q)| p.distance(q))
        .fold(0.0, f64::max)
}

/// A small deterministic generator of uniform numbers in [-1, 1) (SplitMix64).
pub struct Rng(u64);

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    /// The next number in [-1, 1).
    pub fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// `n` numbers in [-1, 1).
    pub fn vec(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.next()).collect()
    }
}
