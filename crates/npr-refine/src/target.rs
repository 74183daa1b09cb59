//! The target template a refinement is fitted on, and g and h frozen for decoding on it.

use std::collections::HashMap;

use candle_core::{DType, Tensor};
use candle_nn::VarBuilder;
use npr_geom::{DVec3, TriMesh};
use npr_nets::{NetsConfig, PoseApplier, PoseExtractor, PoseLatent, PoseNets, Variant};
use npr_poisson::{NullSpace, PoissonSolver};
use sha2::{Digest, Sha256};

use crate::{RefineError, Result};

/// A target template as the frozen pose applier h sees it.
///
/// - `mesh  #V by 3`: the template in the networks' (normalized) frame, `M̄^T` of Eq. 5;
/// - `queries  #Q by 3`: h's query points on it, the face centroids (`#Q = #F`, Jacobian
///   variant) or the vertices (`#Q = #V`, vertex variant);
/// - `solver`: the prefactorized Poisson solve of `mesh` (Jacobian variant only).
///
/// A caller that already has these (npr-pipeline's `TargetTemplate`) passes them to
/// [`RefineTarget::new`]; [`RefineTarget::jacobian`] and [`RefineTarget::vertex`] build them.
#[derive(Clone, Debug)]
pub struct RefineTarget {
    mesh: TriMesh,
    queries: Vec<DVec3>,
    solver: Option<PoissonSolver>,
    fingerprint: String,
}

impl RefineTarget {
    /// From its parts; fails with [`RefineError::Target`] when they disagree (a solver of
    /// another mesh, the wrong number of queries).
    pub fn new(mesh: TriMesh, queries: Vec<DVec3>, solver: Option<PoissonSolver>) -> Result<Self> {
        let bad = |message: String| RefineError::Target {
            target: mesh.name().to_string(),
            message,
        };
        let (nv, nf) = (mesh.vertex_count(), mesh.face_count());
        match &solver {
            Some(s) if (s.vertex_count(), s.face_count()) != (nv, nf) => {
                return Err(bad(format!(
                    "the Poisson solver has {} vertices and {} faces but the mesh {nv} and {nf}; \
                     factorize the solver on this mesh",
                    s.vertex_count(),
                    s.face_count()
                )));
            }
            Some(_) if queries.len() != nf => {
                return Err(bad(format!(
                    "{} queries for {nf} faces; the Jacobian variant queries every face centroid",
                    queries.len()
                )));
            }
            None if queries.len() != nv => {
                return Err(bad(format!(
                    "{} queries for {nv} vertices; the vertex variant queries every vertex \
                     (pass a Poisson solver for the Jacobian variant)",
                    queries.len()
                )));
            }
            _ => {}
        }
        let fingerprint = fingerprint(&mesh);
        Ok(Self {
            mesh,
            queries,
            solver,
            fingerprint,
        })
    }

    /// For the Jacobian variant: face centroids and a freshly factorized solver of `mesh`.
    pub fn jacobian(mesh: TriMesh) -> Result<Self> {
        let solver = PoissonSolver::new(&mesh, NullSpace::default())?;
        let queries = npr_geom::ops::face_centroids(&mesh);
        Self::new(mesh, queries, Some(solver))
    }

    /// For the vertex variant: the vertices as queries.
    pub fn vertex(mesh: TriMesh) -> Result<Self> {
        let queries = mesh.positions().to_vec();
        Self::new(mesh, queries, None)
    }

    /// The template `#V by 3`.
    pub fn mesh(&self) -> &TriMesh {
        &self.mesh
    }

    /// The template's name.
    pub fn name(&self) -> &str {
        self.mesh.name()
    }

    /// h's query points `#Q by 3`.
    pub fn queries(&self) -> &[DVec3] {
        &self.queries
    }

    /// The Poisson solver (Jacobian variant).
    pub fn solver(&self) -> Option<&PoissonSolver> {
        self.solver.as_ref()
    }

    /// [`fingerprint`] of the template.
    pub fn fingerprint(&self) -> &str {
        &self.fingerprint
    }
}

/// SHA-256 (lowercase hex) of a mesh's vertex buffer (f64 little-endian, x y z per vertex) and
/// face buffer (u32 little-endian): equal for the same template bit for bit, different for any
/// other vertex position or connectivity.
pub fn fingerprint(mesh: &TriMesh) -> String {
    let mut h = Sha256::new();
    h.update((mesh.vertex_count() as u64).to_le_bytes());
    for p in mesh.positions() {
        for c in p.to_array() {
            h.update(c.to_le_bytes());
        }
    }
    h.update((mesh.face_count() as u64).to_le_bytes());
    for f in mesh.faces().iter() {
        for i in f {
            h.update(i.to_le_bytes());
        }
    }
    h.finalize().iter().map(|b| format!("{b:02x}")).collect()
}

/// The pose extractor g and applier h of trained [`PoseNets`] with their parameters as plain
/// tensors, not `Var`s: nothing computes gradients for them and no optimizer can update them,
/// while gradients still flow through them to their inputs. They share the storage of the
/// trained parameters (no copy).
#[derive(Clone, Debug)]
pub struct FrozenNets {
    config: NetsConfig,
    extractor: PoseExtractor,
    applier: PoseApplier,
}

impl FrozenNets {
    /// Freezes `nets`.
    pub fn new(nets: &PoseNets) -> Result<Self> {
        let config = *nets.config();
        let tensors: HashMap<String, Tensor> = nets
            .varmap()
            .data()
            .lock()
            .map_err(|_| RefineError::option("networks", "the parameter map lock is poisoned"))?
            .iter()
            .map(|(name, var)| (name.clone(), var.as_tensor().detach()))
            .collect();
        let device = nets.device();
        let vb = VarBuilder::from_tensors(tensors, DType::F32, &device);
        Ok(Self {
            config,
            extractor: PoseExtractor::new(config.variant, config.extractor, vb.pp("extractor"))?,
            applier: PoseApplier::new(config.variant, config.applier, vb.pp("applier"))?,
        })
    }

    /// The sizes.
    pub fn config(&self) -> &NetsConfig {
        &self.config
    }

    /// g (frozen), for the global code of refined latents.
    pub fn extractor(&self) -> &PoseExtractor {
        &self.extractor
    }

    /// h (frozen).
    pub fn applier(&self) -> &PoseApplier {
        &self.applier
    }

    /// Decodes `latent` on `target`: `V  #V by 3` (f32, the template's frame, differentiable
    /// with respect to the latent), `h(Z, M̄^T)` of Eq. 5. The Jacobian variant solves the
    /// predicted Jacobians and places the solution on the template's vertex mean (the solve
    /// fixes shape, not translation; the losses do not see translation); the vertex variant
    /// returns the predicted vertices. h redoes its keypoint nearest-neighbour query on the
    /// latent it is given, so a refined latent is looked up at its refined keypoints.
    pub fn decode(&self, latent: &PoseLatent, target: &RefineTarget) -> Result<Tensor> {
        self.vertices_of(&self.applier.forward(latent, target.queries())?, target)
    }

    /// The vertices `V  #V by 3` of h's output `out` on `target` (`J  #F by 3 by 3` solved and
    /// placed on the template's vertex mean, or the vertex variant's `V` itself), differentiable
    /// in `out`: the part of [`FrozenNets::decode`] after h.
    pub fn vertices_of(&self, out: &Tensor, target: &RefineTarget) -> Result<Tensor> {
        match (self.config.variant, target.solver()) {
            (Variant::Jacobian, Some(solver)) => {
                let v = solver.solve_tensor(out)?;
                let mean = mean_point(target.mesh().positions());
                let mean = Tensor::from_vec(
                    mean.to_array().map(|c| c as f32).to_vec(),
                    (1, 3),
                    v.device(),
                )?;
                Ok(v.broadcast_add(&mean)?)
            }
            (Variant::Vertex, None) => Ok(out.clone()),
            (variant, solver) => Err(RefineError::Target {
                target: target.name().to_string(),
                message: format!(
                    "the networks are of the {variant} variant but the target was built {} a \
                     Poisson solver; use RefineTarget::{variant} for these networks",
                    if solver.is_some() { "with" } else { "without" },
                ),
            }),
        }
    }
}

fn mean_point(points: &[DVec3]) -> DVec3 {
    points.iter().copied().sum::<DVec3>() / points.len().max(1) as f64
}
