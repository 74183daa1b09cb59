//! Generated meshes for tests and benchmarks: closed tori, closed thin slabs and open grids of
//! any resolution.
//!
//! Outputs: `V  #V by 3`, `F  #F by 3`, counter-clockwise seen from outside.

use std::f64::consts::TAU;

use glam::DVec3;

use crate::{Result, TriMesh};

/// A torus around the z axis: `major × minor` vertices, `2 · major · minor` faces, genus 1.
///
/// `jitter` (relative to the tube radius) moves every vertex by a deterministic pseudo-random
/// offset derived from `seed`, so cotangent weights are not all alike; keep it below about 0.2 for
/// a mesh without folds.
pub fn torus(
    major: usize,
    minor: usize,
    major_radius: f64,
    minor_radius: f64,
    jitter: f64,
    seed: u64,
) -> Result<TriMesh> {
    let mut rng = SplitMix64(seed);
    let mut positions = Vec::with_capacity(major * minor);
    for i in 0..major {
        let u = TAU * i as f64 / major as f64;
        for j in 0..minor {
            let v = TAU * j as f64 / minor as f64;
            let ring = major_radius + minor_radius * v.cos();
            let p = DVec3::new(ring * u.cos(), ring * u.sin(), minor_radius * v.sin());
            let offset = DVec3::new(rng.signed(), rng.signed(), rng.signed())
                * (jitter * minor_radius * TAU / minor as f64);
            positions.push(p + offset);
        }
    }
    let index = |i: usize, j: usize| ((i % major) * minor + (j % minor)) as u32;
    let mut faces = Vec::with_capacity(2 * major * minor);
    for i in 0..major {
        for j in 0..minor {
            let (a, b, c, d) = (
                index(i, j),
                index(i + 1, j),
                index(i + 1, j + 1),
                index(i, j + 1),
            );
            faces.push([a, b, c]);
            faces.push([a, c, d]);
        }
    }
    TriMesh::new(format!("torus {major}x{minor}"), positions, faces)
}

/// A flat `nx × ny` grid of vertices in the unit square of the xy plane, with a boundary.
pub fn grid(nx: usize, ny: usize) -> Result<TriMesh> {
    let positions = (0..ny)
        .flat_map(|j| {
            (0..nx).map(move |i| {
                DVec3::new(
                    i as f64 / (nx - 1).max(1) as f64,
                    j as f64 / (ny - 1).max(1) as f64,
                    0.0,
                )
            })
        })
        .collect();
    let index = |i: usize, j: usize| (j * nx + i) as u32;
    let mut faces = Vec::with_capacity(2 * nx * ny);
    for j in 0..ny.saturating_sub(1) {
        for i in 0..nx.saturating_sub(1) {
            faces.push([index(i, j), index(i + 1, j), index(i + 1, j + 1)]);
            faces.push([index(i, j), index(i + 1, j + 1), index(i, j + 1)]);
        }
    }
    TriMesh::new(format!("grid {nx}x{ny}"), positions, faces)
}

/// A closed box `size × size × thickness` with a corner at the origin, its two large sides
/// (z = 0 and z = `thickness`) each `n × n` quads of two triangles, its four rim sides one quad
/// deep: `2 (n + 1)²` vertices, `4 n² + 8 n` faces. A thin part (an ear, a flap) when
/// `thickness` is small against `size`.
pub fn slab(n: usize, size: f64, thickness: f64) -> Result<TriMesh> {
    let mut positions = Vec::with_capacity(2 * (n + 1) * (n + 1));
    for z in [0.0, thickness] {
        for j in 0..=n {
            for i in 0..=n {
                let (x, y) = (i as f64 / n as f64, j as f64 / n as f64);
                positions.push(DVec3::new(size * x, size * y, z));
            }
        }
    }
    let at =
        |layer: usize, i: usize, j: usize| (layer * (n + 1) * (n + 1) + j * (n + 1) + i) as u32;
    let mut faces = Vec::with_capacity(4 * n * n + 8 * n);
    let mut quad = |a: u32, b: u32, c: u32, d: u32| {
        faces.push([a, b, c]);
        faces.push([a, c, d]);
    };
    for j in 0..n {
        for i in 0..n {
            // The bottom seen from below (normal −z), the top from above (+z).
            quad(
                at(0, i, j),
                at(0, i, j + 1),
                at(0, i + 1, j + 1),
                at(0, i + 1, j),
            );
            quad(
                at(1, i, j),
                at(1, i + 1, j),
                at(1, i + 1, j + 1),
                at(1, i, j + 1),
            );
        }
    }
    for k in 0..n {
        quad(at(0, k, 0), at(0, k + 1, 0), at(1, k + 1, 0), at(1, k, 0));
        quad(at(0, n, k), at(0, n, k + 1), at(1, n, k + 1), at(1, n, k));
        quad(at(0, k + 1, n), at(0, k, n), at(1, k, n), at(1, k + 1, n));
        quad(at(0, 0, k + 1), at(0, 0, k), at(1, 0, k), at(1, 0, k + 1));
    }
    TriMesh::new(format!("slab {n}x{n}"), positions, faces)
}

/// Tiny deterministic generator so primitives need no RNG dependency.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [−1, 1).
    fn signed(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ValidationOptions, validate};

    #[test]
    fn torus_is_a_closed_genus_one_surface() {
        let t = torus(24, 16, 1.0, 0.3, 0.1, 7).unwrap();
        let r = validate(
            &t,
            &ValidationOptions {
                require_closed: true,
                ..Default::default()
            },
        );
        r.check(&ValidationOptions {
            require_closed: true,
            ..Default::default()
        })
        .unwrap();
        assert_eq!(r.genus(), Some(1));
        assert_eq!(t.face_count(), 2 * 24 * 16);
    }

    #[test]
    fn grid_has_one_boundary_loop() {
        let g = grid(5, 4).unwrap();
        let r = validate(&g, &ValidationOptions::default());
        r.check(&ValidationOptions::default()).unwrap();
        assert_eq!(r.boundary_loops.len(), 1);
        assert_eq!(r.boundary_loops[0].len(), 2 * (5 - 1) + 2 * (4 - 1));
        assert_eq!(r.genus(), Some(0));
    }

    #[test]
    fn slab_is_a_closed_box_facing_out() {
        let (n, size, thickness) = (6, 2.0, 0.1);
        let s = slab(n, size, thickness).unwrap();
        let closed = ValidationOptions {
            require_closed: true,
            ..Default::default()
        };
        let r = validate(&s, &closed);
        r.check(&closed).unwrap();
        assert_eq!(r.genus(), Some(0));
        assert_eq!(s.vertex_count(), 2 * (n + 1) * (n + 1));
        assert_eq!(s.face_count(), 4 * n * n + 8 * n);
        // Counter-clockwise from outside: the divergence theorem gives the box's volume.
        let volume: f64 = (0..s.face_count())
            .map(|f| {
                let [a, b, c] = s.triangle(f);
                a.dot(b.cross(c)) / 6.0
            })
            .sum();
        assert!((volume - size * size * thickness).abs() < 1e-12, "{volume}");
    }
}
