//! Vertex–vertex adjacency (libigl `adjacency_list`, in compressed form).
//!
//! Inputs:
//! - `F  #F by 3` faces
//! - `n` number of vertices
//!
//! Output:
//! - offsets `#V+1` and neighbours `2#E`: the neighbours of vertex `i` are
//!   `neighbours[offsets[i]..offsets[i+1]]`, sorted ascending, without `i` itself

use super::unique_edges;

/// Sorted neighbour lists of every vertex, stored contiguously.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VertexAdjacency {
    offsets: Vec<usize>,
    neighbours: Vec<u32>,
}

impl VertexAdjacency {
    /// Adjacency of `n` vertices connected by the edges of `faces` (indices must be below `n`).
    pub fn new(faces: &[[u32; 3]], n: usize) -> Self {
        let edges = unique_edges(faces);
        let mut degree = vec![0usize; n + 1];
        for &[i, j] in &edges {
            degree[i as usize + 1] += 1;
            degree[j as usize + 1] += 1;
        }
        let mut offsets = degree;
        for i in 0..n {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut neighbours = vec![0u32; offsets[n]];
        // Edges are sorted by (i, j): pushing j into row i and i into row j in this order leaves
        // every row sorted without a second pass.
        for &[i, j] in &edges {
            neighbours[fill[j as usize]] = i;
            fill[j as usize] += 1;
        }
        for &[i, j] in &edges {
            neighbours[fill[i as usize]] = j;
            fill[i as usize] += 1;
        }
        Self {
            offsets,
            neighbours,
        }
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Sorted neighbours of vertex `i`.
    pub fn neighbours(&self, i: usize) -> &[u32] {
        &self.neighbours[self.offsets[i]..self.offsets[i + 1]]
    }

    /// Number of neighbours of vertex `i`.
    pub fn degree(&self, i: usize) -> usize {
        self.offsets[i + 1] - self.offsets[i]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_sorted_and_symmetric() {
        let f = [[0, 1, 2], [0, 3, 1], [1, 3, 2], [2, 3, 0], [4, 0, 1]];
        let a = VertexAdjacency::new(&f, 6);
        assert_eq!(a.neighbours(0), &[1, 2, 3, 4]);
        assert_eq!(a.neighbours(1), &[0, 2, 3, 4]);
        assert_eq!(a.neighbours(5), &[] as &[u32]);
        for i in 0..6 {
            for &j in a.neighbours(i) {
                assert!(a.neighbours(j as usize).contains(&(i as u32)));
            }
        }
    }
}
