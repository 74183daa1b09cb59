//! A target template ready to receive poses: its queries and, for Jacobians, its Poisson solver.

use npr_geom::{DVec3, TriMesh};
use npr_poisson::{NullSpace, PoissonSolver};

use crate::{PreparedMesh, Result, Variant};

/// A target (or the source itself) prepared for a variant's pose applier.
///
/// - `queries  #Q by 3`: the normalized template's face centroids (Jacobian variant, `#Q = #F`)
///   or vertices (vertex variant, `#Q = #V`);
/// - `solver`: the prefactorized Poisson solve of the normalized template (Jacobian variant).
///
/// Factorizing is the expensive part: build one per target and reuse it for every pose.
#[derive(Clone, Debug)]
pub struct TargetTemplate {
    prepared: PreparedMesh,
    variant: Variant,
    queries: Vec<DVec3>,
    solver: Option<PoissonSolver>,
}

impl TargetTemplate {
    /// Cleans and normalizes `template` and builds what `variant` needs.
    pub fn new(template: &TriMesh, variant: Variant) -> Result<Self> {
        Self::from_prepared(PreparedMesh::new(template)?, variant)
    }

    /// [`TargetTemplate::new`] for an already prepared template.
    pub fn from_prepared(prepared: PreparedMesh, variant: Variant) -> Result<Self> {
        let mesh = prepared.mesh();
        let queries = variant.queries(mesh);
        let solver = match variant {
            Variant::Jacobian => Some(PoissonSolver::new(mesh, NullSpace::default())?),
            Variant::Vertex => None,
        };
        Ok(Self {
            prepared,
            variant,
            queries,
            solver,
        })
    }

    /// The cleaned, normalized template and its way back.
    pub fn prepared(&self) -> &PreparedMesh {
        &self.prepared
    }

    /// The variant this target was built for.
    pub fn variant(&self) -> Variant {
        self.variant
    }

    /// The applier's query points `#Q by 3`.
    pub fn queries(&self) -> &[DVec3] {
        &self.queries
    }

    /// The Poisson solver (Jacobian variant only).
    pub fn solver(&self) -> Option<&PoissonSolver> {
        self.solver.as_ref()
    }

    /// The template's name.
    pub fn name(&self) -> &str {
        self.prepared.original().name()
    }
}
