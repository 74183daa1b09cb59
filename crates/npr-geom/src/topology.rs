//! Shared combinatorial helpers for validation and cleaning: welding by position, connected
//! components, edge–face incidence.

use std::collections::HashMap;

use glam::DVec3;

/// Disjoint sets with path halving; the root of a set is its smallest element, so results do not
/// depend on the order of unions.
pub(crate) struct UnionFind {
    parent: Vec<u32>,
}

impl UnionFind {
    pub(crate) fn new(n: usize) -> Self {
        Self {
            parent: (0..n as u32).collect(),
        }
    }

    pub(crate) fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let grand = self.parent[self.parent[x as usize] as usize];
            self.parent[x as usize] = grand;
            x = grand;
        }
        x
    }

    pub(crate) fn union(&mut self, a: u32, b: u32) {
        let (ra, rb) = (self.find(a), self.find(b));
        let (lo, hi) = (ra.min(rb), ra.max(rb));
        self.parent[hi as usize] = lo;
    }
}

/// For every vertex, the smallest-index vertex it is welded to (itself when unique).
///
/// `tolerance` is absolute: 0 welds bit-identical positions only (with −0 = +0); a positive value
/// welds every pair closer than it, transitively.
pub(crate) fn weld_representatives(positions: &[DVec3], tolerance: f64) -> Vec<u32> {
    let mut sets = UnionFind::new(positions.len());
    if tolerance <= 0.0 {
        let mut first: HashMap<[u64; 3], u32> = HashMap::with_capacity(positions.len());
        for (i, p) in positions.iter().enumerate() {
            let key = (*p + DVec3::ZERO).to_array().map(f64::to_bits);
            let rep = *first.entry(key).or_insert(i as u32);
            sets.union(rep, i as u32);
        }
    } else {
        // Grid of cells of side `tolerance`: close pairs lie in the same or adjacent cells.
        let cell = |p: DVec3| (p / tolerance).floor().as_i64vec3().to_array();
        let mut grid: HashMap<[i64; 3], Vec<u32>> = HashMap::new();
        for (i, &p) in positions.iter().enumerate() {
            let c = cell(p);
            for dx in -1..=1 {
                for dy in -1..=1 {
                    for dz in -1..=1 {
                        if let Some(bucket) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                            for &j in bucket {
                                if positions[j as usize].distance(p) <= tolerance {
                                    sets.union(j, i as u32);
                                }
                            }
                        }
                    }
                }
            }
            grid.entry(c).or_default().push(i as u32);
        }
    }
    (0..positions.len() as u32).map(|i| sets.find(i)).collect()
}

/// Whether each of `vertex_count` vertices is used by some face.
pub(crate) fn referenced_vertices(faces: &[[u32; 3]], vertex_count: usize) -> Vec<bool> {
    let mut used = vec![false; vertex_count];
    faces
        .iter()
        .flatten()
        .for_each(|&v| used[v as usize] = true);
    used
}

/// Component label (the smallest vertex index in the component) of every face, where faces are
/// connected when they share a vertex.
pub(crate) fn face_components(faces: &[[u32; 3]], vertex_count: usize) -> Vec<u32> {
    let mut sets = UnionFind::new(vertex_count);
    for &[a, b, c] in faces {
        sets.union(a, b);
        sets.union(a, c);
    }
    faces.iter().map(|f| sets.find(f[0])).collect()
}

/// Face counts of the components, largest first, and the label of the largest.
pub(crate) fn component_sizes(labels: &[u32]) -> (Vec<usize>, Option<u32>) {
    let mut count: HashMap<u32, usize> = HashMap::new();
    for &l in labels {
        *count.entry(l).or_default() += 1;
    }
    // Ties go to the smaller label so the choice is deterministic.
    let largest = count
        .iter()
        .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
        .map(|(&l, _)| l);
    let mut sizes: Vec<usize> = count.into_values().collect();
    sizes.sort_unstable_by(|a, b| b.cmp(a));
    (sizes, largest)
}

/// For every undirected edge (smaller index first), the faces that contain it, as a sorted list
/// of `(edge, face)` pairs.
pub(crate) fn edge_faces(faces: &[[u32; 3]]) -> Vec<([u32; 2], u32)> {
    let mut pairs: Vec<([u32; 2], u32)> = faces
        .iter()
        .enumerate()
        .flat_map(|(f, &[a, b, c])| {
            [[a, b], [b, c], [c, a]].map(|[i, j]| ([i.min(j), i.max(j)], f as u32))
        })
        .collect();
    pairs.sort_unstable();
    pairs
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weld_exact_and_tolerant() {
        let p = vec![
            DVec3::ZERO,
            DVec3::X,
            DVec3::new(-0.0, 0.0, 0.0),
            DVec3::X * 1.0005,
        ];
        assert_eq!(weld_representatives(&p, 0.0), vec![0, 1, 0, 3]);
        assert_eq!(weld_representatives(&p, 1e-3), vec![0, 1, 0, 1]);
    }

    #[test]
    fn components_of_two_triangles() {
        let labels = face_components(&[[0, 1, 2], [3, 4, 5], [2, 6, 1]], 7);
        assert_eq!(labels, vec![0, 3, 0]);
        assert_eq!(component_sizes(&labels), (vec![2, 1], Some(0)));
    }
}
