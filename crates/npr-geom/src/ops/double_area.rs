//! Double area of every face (libigl `doublearea`).
//!
//! Inputs:
//! - `V  #V by 3` vertex positions
//! - `F  #F by 3` faces
//!
//! Output:
//! - `dblA  #F` twice the (unsigned) area of each face

use glam::DVec3;

use crate::TriMesh;

/// A face counts as degenerate when its double area is at most this fraction of its longest edge
/// squared, that is when its height is below `DEGENERATE_RATIO` times its longest edge.
///
/// The test is per face and scale free, so cleaning a mesh never changes which of its other
/// faces count as degenerate. At 1e-12 the cotangent weights stay below about 1e12: finite, and
/// far from the f64 round-off of the corner positions.
pub const DEGENERATE_RATIO: f64 = 1e-12;

/// Twice the area of triangle (a, b, c).
pub fn triangle_double_area(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    (b - a).cross(c - a).length()
}

/// Whether triangle (a, b, c) has (numerically) zero area; see [`DEGENERATE_RATIO`].
pub fn is_degenerate_triangle(a: DVec3, b: DVec3, c: DVec3) -> bool {
    let longest = (b - a)
        .length_squared()
        .max((c - b).length_squared())
        .max((a - c).length_squared());
    triangle_double_area(a, b, c) <= DEGENERATE_RATIO * longest
}

/// `dblA  #F`: twice the area of every face of `mesh`.
pub fn double_area(mesh: &TriMesh) -> Vec<f64> {
    (0..mesh.face_count())
        .map(|f| {
            let [a, b, c] = mesh.triangle(f);
            triangle_double_area(a, b, c)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_right_triangle() {
        let m = TriMesh::new("t", vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]]).unwrap();
        assert_eq!(double_area(&m), vec![1.0]);
    }

    #[test]
    fn collinear_is_degenerate_at_any_scale() {
        for s in [1e-9, 1.0, 1e9] {
            let (a, b, c) = (DVec3::ZERO, DVec3::X * s, DVec3::X * 2.0 * s);
            assert!(is_degenerate_triangle(a, b, c));
            assert!(!is_degenerate_triangle(a, b, DVec3::Y * s));
        }
    }
}
