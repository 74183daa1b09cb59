//! Low-resolution bodies: anny's `topology/notoes*.obj` meshes, with the body data mapped onto
//! them by closest-point barycentric coordinates on the base body surface.
//!
//! - file coordinates: anny loads `base.obj` as `0.1 · R_x(90°) · p` (decimetres y-up → metres
//!   z-up) and the topology files as `R_x(90°) · p`, so a topology file is the base frame scaled
//!   by 0.1; here it is scaled by [`TOPOLOGY_SCALE`] = 10 into the base (decimetre, y-up)
//!   frame. [`Retopology::alignment`] measures the fit.
//! - mapping: each low-resolution vertex `u` gets its closest point on the rest body
//!   (`13380` vertices, `26756` faces of [`AnnyModel::body`]): face `f` and barycentric
//!   coordinates `β`, exact (npr-geom's [`ClosestPointIndex`], a BVH; of equally close faces the
//!   lowest-numbered). Every per-vertex quantity `q` of the body (the positions of any identity,
//!   hence every morph target, and every skinning weight) maps as `q(u) = Σ_k β_k q(f_k)`.
//! - output: `V  #U by 3` with the topology's face list (polygons fan-triangulated), shared by
//!   every identity and pose.

use std::path::Path;

use npr_geom::sampling::ClosestPointIndex;
use npr_geom::{DVec3, TriMesh};
use npr_io::obj::read_obj;

use super::model::AnnyModel;
use crate::{DataError, Result};
use npr_io::skinning::SkinWeights;

/// Scale from topology-file coordinates to base-mesh coordinates.
pub const TOPOLOGY_SCALE: f64 = 10.0;

/// The reduced topology with 1229 vertices (`notoes_collapse10pc.obj`).
pub const REDUCED_TOPOLOGY: &str = "notoes_collapse10pc";

/// Closest-point distances of a topology to the body surface, in base units (decimetres).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Alignment {
    /// Mean distance.
    pub mean: f64,
    /// Largest distance.
    pub max: f64,
    /// Height of the body (y extent), for scale.
    pub body_height: f64,
}

/// A topology mapped onto the body.
#[derive(Clone, Debug)]
pub struct Retopology {
    /// The topology at the default rest shape (its own face list).
    mesh: TriMesh,
    /// Per vertex: the body vertices of the face holding its closest point, and that point's
    /// barycentric coordinates.
    map: Vec<([u32; 3], [f64; 3])>,
    /// `#V` of the body the map indexes.
    body_vertices: usize,
    /// Skinning weights interpolated onto the topology (`#U by #B`).
    weights: SkinWeights,
    /// Distances measured while mapping.
    alignment: Alignment,
}

impl Retopology {
    /// Loads `topology/<name>.obj` from the unpacked wheel and maps the body onto it.
    pub fn load(model: &AnnyModel, name: &str) -> Result<Self> {
        let path = model.root().join("topology").join(format!("{name}.obj"));
        if !path.is_file() {
            return Err(DataError::Missing {
                path,
                hint: "run `cargo xtask fetch-data` (it unpacks topology/notoes*.obj)".into(),
            });
        }
        let file = read_obj(&path)?;
        let positions: Vec<DVec3> = file
            .positions()
            .iter()
            .map(|&p| p * TOPOLOGY_SCALE)
            .collect();
        Self::new(model, file.with_positions(name.to_owned(), positions)?)
    }

    /// Maps the body onto `mesh` (already in base coordinates).
    pub fn new(model: &AnnyModel, mesh: TriMesh) -> Result<Self> {
        let body = model.body();
        let closest = ClosestPointIndex::new(body).closest_all(mesh.positions());
        let mean = closest.iter().map(|c| c.distance).sum::<f64>() / closest.len().max(1) as f64;
        let max = closest.iter().map(|c| c.distance).fold(0.0, f64::max);
        let alignment = Alignment {
            mean,
            max,
            body_height: body.bounding_box().extent().y,
        };
        let map: Vec<([u32; 3], [f64; 3])> = closest
            .iter()
            .map(|c| (body.faces()[c.face as usize], c.barycentric))
            .collect();
        let w = model.weights();
        let rows = map
            .iter()
            .map(|&(tri, beta)| {
                let mut row: Vec<(u32, f64)> = Vec::new();
                for (&b, &vertex) in beta.iter().zip(&tri) {
                    for &(bone, x) in w.row(vertex as usize) {
                        match row.iter_mut().find(|(j, _)| *j == bone) {
                            Some(e) => e.1 += b * x,
                            None => row.push((bone, b * x)),
                        }
                    }
                }
                row
            })
            .collect();
        let weights = SkinWeights::from_rows(w.bone_count(), rows)?;
        let mut out = Self {
            mesh,
            map,
            body_vertices: body.vertex_count(),
            weights,
            alignment,
        };
        let rest = out.map_positions(body.positions())?;
        out.mesh = out.mesh.with_positions(out.mesh.name().to_owned(), rest)?;
        Ok(out)
    }

    /// The topology at the default rest shape.
    pub fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    /// Skinning weights on the topology.
    pub fn weights(&self) -> &SkinWeights {
        &self.weights
    }

    /// How far the topology file lay from the body surface.
    pub fn alignment(&self) -> Alignment {
        self.alignment
    }

    /// Body positions (`13380 by 3`, any identity or pose) mapped onto the topology (`#U by 3`).
    pub fn map_positions(&self, body: &[DVec3]) -> Result<Vec<DVec3>> {
        if body.len() != self.body_vertices {
            return Err(DataError::InvalidArgument {
                name: "body",
                message: format!(
                    "{} positions, the body has {}",
                    body.len(),
                    self.body_vertices
                ),
            });
        }
        Ok(self
            .map
            .iter()
            .map(|&(t, b)| {
                b[0] * body[t[0] as usize] + b[1] * body[t[1] as usize] + b[2] * body[t[2] as usize]
            })
            .collect())
    }
}

/// Mean closest-point distance of `points` to `mesh`.
pub fn mean_distance(mesh: &TriMesh, points: &[DVec3]) -> f64 {
    let closest = ClosestPointIndex::new(mesh).closest_all(points);
    closest.iter().map(|c| c.distance).sum::<f64>() / closest.len().max(1) as f64
}

/// Reads `topology/<name>.obj` in file coordinates.
pub fn read_topology_file(model: &AnnyModel, name: &str) -> Result<TriMesh> {
    let path = model.root().join("topology").join(format!("{name}.obj"));
    Ok(read_obj(Path::new(&path))?)
}
