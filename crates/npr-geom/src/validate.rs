//! Mesh validation: every defect that breaks the differential operators or the Poisson solve,
//! found in one pass and reported together.
//!
//! Inputs:
//! - a [`TriMesh`] (`V  #V by 3`, `F  #F by 3`; indices and finiteness are already guaranteed)
//! - [`ValidationOptions`]: which defects are fatal
//!
//! Output:
//! - a [`ValidationReport`] listing zero-area faces, unreferenced and duplicate vertices,
//!   non-manifold edges and vertices, connected components and boundary loops; its
//!   [`ValidationReport::check`] turns the first fatal defect into a [`GeomError`].

use std::collections::HashMap;
use std::fmt;

use crate::ops::{is_degenerate_triangle, triangle_double_area};
use crate::topology::{
    component_sizes, edge_faces, face_components, referenced_vertices, weld_representatives,
};
use crate::{Aabb, GeomError, Result, TriMesh};

/// Which defects [`ValidationReport::check`] treats as errors.
///
/// Zero-area faces, unreferenced and duplicate vertices and non-manifold elements are always
/// errors (they make the Poisson system singular or the operators meaningless).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ValidationOptions {
    /// Reject meshes with boundary loops (default: allowed, open surfaces solve fine).
    pub require_closed: bool,
    /// Reject meshes with several connected components (default: rejected).
    pub require_connected: bool,
    /// Distance below which two vertices count as duplicates, relative to the bounding-box
    /// diagonal (default 0: only bit-identical positions).
    pub duplicate_tolerance: f64,
}

impl Default for ValidationOptions {
    fn default() -> Self {
        Self {
            require_closed: false,
            require_connected: true,
            duplicate_tolerance: 0.0,
        }
    }
}

/// Everything [`validate`] found.
#[derive(Clone, Debug, PartialEq)]
pub struct ValidationReport {
    /// Mesh label.
    pub mesh: String,
    /// `#V`.
    pub vertex_count: usize,
    /// `#F`.
    pub face_count: usize,
    /// Number of unique edges.
    pub edge_count: usize,
    /// Bounding box of all vertices.
    pub bounding_box: Aabb,
    /// Faces with (numerically) zero area: `(face, its vertices, its double area)`.
    pub zero_area_faces: Vec<(u32, [u32; 3], f64)>,
    /// Vertices no face uses.
    pub unreferenced_vertices: Vec<u32>,
    /// `(vertex, first)`: `vertex` sits at the position of the earlier vertex `first`.
    pub duplicate_vertices: Vec<(u32, u32)>,
    /// `(edge, faces)`: edges shared by more than two faces.
    pub non_manifold_edges: Vec<([u32; 2], usize)>,
    /// `(vertex, fans)`: vertices whose faces form more than one fan.
    pub non_manifold_vertices: Vec<(u32, usize)>,
    /// Face count of each connected component, largest first.
    pub component_faces: Vec<usize>,
    /// Boundary loops, each as the vertices along it.
    pub boundary_loops: Vec<Vec<u32>>,
}

impl ValidationReport {
    /// Euler characteristic `V − E + F` counting referenced vertices only.
    pub fn euler_characteristic(&self) -> i64 {
        (self.vertex_count - self.unreferenced_vertices.len()) as i64 - self.edge_count as i64
            + self.face_count as i64
    }

    /// Genus of a connected, orientable, manifold surface: `(2 − χ − b) / 2` with `b` boundary loops.
    pub fn genus(&self) -> Option<i64> {
        let twice = 2 - self.euler_characteristic() - self.boundary_loops.len() as i64;
        (self.component_faces.len() == 1 && self.non_manifold_edges.is_empty() && twice >= 0)
            .then_some(twice / 2)
    }

    /// The first defect that `options` makes fatal, as an error.
    pub fn first_error(&self, options: &ValidationOptions) -> Option<GeomError> {
        let mesh = self.mesh.clone();
        if let Some(&(face, vertices, double_area)) = self.zero_area_faces.first() {
            return Some(GeomError::ZeroAreaFace {
                mesh,
                face: face as usize,
                vertices,
                double_area,
            });
        }
        if let Some(&vertex) = self.unreferenced_vertices.first() {
            return Some(GeomError::UnreferencedVertex {
                mesh,
                vertex,
                count: self.unreferenced_vertices.len(),
            });
        }
        if let Some(&(vertex, first)) = self.duplicate_vertices.first() {
            return Some(GeomError::DuplicateVertex {
                mesh,
                vertex,
                first,
                count: self.duplicate_vertices.len(),
            });
        }
        if let Some(&(edge, faces)) = self.non_manifold_edges.first() {
            return Some(GeomError::NonManifoldEdge {
                mesh,
                edge,
                faces,
                count: self.non_manifold_edges.len(),
            });
        }
        if let Some(&(vertex, fans)) = self.non_manifold_vertices.first() {
            return Some(GeomError::NonManifoldVertex {
                mesh,
                vertex,
                fans,
                count: self.non_manifold_vertices.len(),
            });
        }
        if options.require_connected && self.component_faces.len() > 1 {
            return Some(GeomError::Disconnected {
                mesh,
                components: self.component_faces.len(),
                largest_faces: self.component_faces[0],
                faces: self.face_count,
            });
        }
        if options.require_closed
            && let Some(first) = self.boundary_loops.first()
        {
            return Some(GeomError::Boundary {
                mesh,
                loops: self.boundary_loops.len(),
                first_vertex: first[0],
            });
        }
        None
    }

    /// `Ok` when no defect is fatal under `options`, otherwise the first one.
    pub fn check(&self, options: &ValidationOptions) -> Result<()> {
        self.first_error(options).map_or(Ok(()), Err)
    }
}

impl fmt::Display for ValidationReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let b = &self.bounding_box;
        writeln!(f, "mesh {}", self.mesh)?;
        writeln!(
            f,
            "  {} vertices, {} faces, {} edges, Euler characteristic {}{}",
            self.vertex_count,
            self.face_count,
            self.edge_count,
            self.euler_characteristic(),
            self.genus()
                .map(|g| format!(", genus {g}"))
                .unwrap_or_default()
        )?;
        writeln!(
            f,
            "  bounding box [{:.4}, {:.4}] x [{:.4}, {:.4}] x [{:.4}, {:.4}] (diagonal {:.4})",
            b.min.x,
            b.max.x,
            b.min.y,
            b.max.y,
            b.min.z,
            b.max.z,
            b.diagonal()
        )?;
        defect_line(
            f,
            "zero-area faces (face, vertices, double area)",
            &self.zero_area_faces,
        )?;
        defect_line(f, "unreferenced vertices", &self.unreferenced_vertices)?;
        defect_line(
            f,
            "duplicate vertices (vertex, first)",
            &self.duplicate_vertices,
        )?;
        defect_line(
            f,
            "non-manifold edges (edge, faces)",
            &self.non_manifold_edges,
        )?;
        defect_line(
            f,
            "non-manifold vertices (vertex, fans)",
            &self.non_manifold_vertices,
        )?;
        writeln!(
            f,
            "  connected components: {} (faces per component: {:?})",
            self.component_faces.len(),
            &self.component_faces[..self.component_faces.len().min(8)]
        )?;
        writeln!(
            f,
            "  boundary loops: {} (lengths: {:?})",
            self.boundary_loops.len(),
            self.boundary_loops
                .iter()
                .take(8)
                .map(Vec::len)
                .collect::<Vec<_>>()
        )
    }
}

/// One report line: the number of `items` and the first of them.
fn defect_line<T: fmt::Debug>(f: &mut fmt::Formatter<'_>, what: &str, items: &[T]) -> fmt::Result {
    match items.first() {
        None => writeln!(f, "  {what}: none"),
        Some(first) => writeln!(f, "  {what}: {} (first: {first:?})", items.len()),
    }
}

/// Finds every defect of `mesh`; see the module documentation.
pub fn validate(mesh: &TriMesh, options: &ValidationOptions) -> ValidationReport {
    let faces = mesh.faces();
    let n = mesh.vertex_count();
    let bounding_box = mesh.bounding_box();

    let zero_area_faces = (0..faces.len())
        .filter_map(|f| {
            let [a, b, c] = mesh.triangle(f);
            is_degenerate_triangle(a, b, c)
                .then(|| (f as u32, faces[f], triangle_double_area(a, b, c)))
        })
        .collect();

    let referenced = referenced_vertices(faces, n);
    let unreferenced_vertices = (0..n as u32).filter(|&v| !referenced[v as usize]).collect();

    let tolerance = options.duplicate_tolerance * bounding_box.diagonal();
    let duplicate_vertices = weld_representatives(mesh.positions(), tolerance)
        .into_iter()
        .enumerate()
        .filter(|&(v, rep)| rep as usize != v)
        .map(|(v, rep)| (v as u32, rep))
        .collect();

    let incidence = edge_faces(faces);
    let mut edge_count = 0;
    let mut non_manifold_edges = Vec::new();
    let mut boundary_edges = Vec::new();
    for run in incidence.chunk_by(|a, b| a.0 == b.0) {
        edge_count += 1;
        match run.len() {
            1 => boundary_edges.push(directed_boundary_edge(faces[run[0].1 as usize], run[0].0)),
            2 => {}
            k => non_manifold_edges.push((run[0].0, k)),
        }
    }

    let (component_faces, _) = component_sizes(&face_components(faces, n));
    ValidationReport {
        mesh: mesh.name().to_string(),
        vertex_count: n,
        face_count: faces.len(),
        edge_count,
        bounding_box,
        zero_area_faces,
        unreferenced_vertices,
        duplicate_vertices,
        non_manifold_edges,
        non_manifold_vertices: non_manifold_vertices(faces, n),
        component_faces,
        boundary_loops: boundary_loops(boundary_edges),
    }
}

/// The boundary edge as it runs in its face's orientation.
fn directed_boundary_edge(face: [u32; 3], edge: [u32; 2]) -> [u32; 2] {
    let [a, b, c] = face;
    if [[a, b], [b, c], [c, a]].contains(&edge) {
        edge
    } else {
        [edge[1], edge[0]]
    }
}

/// Vertices whose incident faces do not form one edge-connected fan.
fn non_manifold_vertices(faces: &[[u32; 3]], n: usize) -> Vec<(u32, usize)> {
    // Corners grouped by vertex, then per vertex a tiny union-find over its faces joined through
    // the other vertex of each shared edge.
    let mut corners: Vec<(u32, u32)> = faces
        .iter()
        .enumerate()
        .flat_map(|(f, tri)| tri.iter().map(move |&v| (v, f as u32)))
        .collect();
    corners.sort_unstable();
    let mut out = Vec::new();
    let mut by_other: HashMap<u32, usize> = HashMap::new();
    for run in corners.chunk_by(|a, b| a.0 == b.0) {
        let v = run[0].0;
        if v as usize >= n || run.len() < 2 {
            continue;
        }
        let mut parent: Vec<usize> = (0..run.len()).collect();
        fn root(p: &mut [usize], mut x: usize) -> usize {
            while p[x] != x {
                p[x] = p[p[x]];
                x = p[x];
            }
            x
        }
        by_other.clear();
        for (slot, &(_, f)) in run.iter().enumerate() {
            for &w in faces[f as usize].iter().filter(|&&w| w != v) {
                if let Some(&other) = by_other.get(&w) {
                    let (ra, rb) = (root(&mut parent, slot), root(&mut parent, other));
                    parent[ra.max(rb)] = ra.min(rb);
                } else {
                    by_other.insert(w, slot);
                }
            }
        }
        let fans = (0..run.len())
            .filter(|&s| root(&mut parent, s) == s)
            .count();
        if fans > 1 {
            out.push((v, fans));
        }
    }
    out
}

/// Chains directed boundary edges into loops.
fn boundary_loops(edges: Vec<[u32; 2]>) -> Vec<Vec<u32>> {
    let mut next: HashMap<u32, Vec<u32>> = HashMap::new();
    for &[a, b] in &edges {
        next.entry(a).or_default().push(b);
    }
    let mut loops = Vec::new();
    let mut starts: Vec<u32> = edges.iter().map(|e| e[0]).collect();
    starts.sort_unstable();
    for start in starts {
        let Some(first) = next.get_mut(&start).and_then(Vec::pop) else {
            continue;
        };
        let mut chain = vec![start];
        let mut at = first;
        while at != start {
            chain.push(at);
            match next.get_mut(&at).and_then(Vec::pop) {
                Some(b) => at = b,
                None => break,
            }
        }
        loops.push(chain);
    }
    loops
}
