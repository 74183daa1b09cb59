//! Which of the paper's two pose representations a model uses.

use std::str::FromStr;

use npr_nets::NetsConfig;
use serde::{Deserialize, Serialize};

use crate::PipelineError;

/// The representation trained and transferred.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// Face tokens in, per-face Jacobians out, vertices by the Poisson solve on the target
    /// (Sec. 3.3, Eq. 4): the main method.
    #[default]
    Jacobian,
    /// Vertex tokens in, vertex positions out (Sec. 3.2, Eq. 2).
    Vertex,
}

impl Variant {
    /// Both variants, the main one first.
    pub const ALL: [Variant; 2] = [Variant::Jacobian, Variant::Vertex];

    /// `config` with the token kind and output of this variant.
    pub fn configure(self, config: NetsConfig) -> NetsConfig {
        let config = match self {
            Variant::Jacobian => NetsConfig {
                extractor: npr_nets::ExtractorConfig {
                    tokens: npr_nets::TokenKind::Faces,
                    ..config.extractor
                },
                applier: npr_nets::ApplierConfig {
                    output: npr_nets::ApplierOutput::Jacobians,
                    ..config.applier
                },
            },
            Variant::Vertex => config.vertex_variant(),
        };
        debug_assert_eq!(Variant::of(&config), Some(self));
        config
    }

    /// The points the pose applier queries on a (prepared) template `mesh`: its face centroids
    /// (Jacobian variant, `#F by 3`) or its vertices (vertex variant, `#V by 3`).
    pub fn queries(self, mesh: &npr_geom::TriMesh) -> Vec<npr_geom::DVec3> {
        match self {
            Variant::Jacobian => npr_geom::ops::face_centroids(mesh),
            Variant::Vertex => mesh.positions().to_vec(),
        }
    }

    /// The variant a network configuration implements, if it is one of the two.
    pub fn of(config: &NetsConfig) -> Option<Self> {
        use npr_nets::{ApplierOutput as O, TokenKind as T};
        match (config.extractor.tokens, config.applier.output) {
            (T::Faces, O::Jacobians) => Some(Variant::Jacobian),
            (T::Vertices, O::Vertices) => Some(Variant::Vertex),
            _ => None,
        }
    }

    /// The lowercase name (`jacobian`, `vertex`).
    pub fn name(self) -> &'static str {
        match self {
            Variant::Jacobian => "jacobian",
            Variant::Vertex => "vertex",
        }
    }
}

impl std::fmt::Display for Variant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Variant {
    type Err = PipelineError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "jacobian" | "jacobians" => Ok(Variant::Jacobian),
            "vertex" | "vertices" => Ok(Variant::Vertex),
            _ => Err(PipelineError::InvalidArgument {
                name: "variant",
                message: format!("{s:?}; use `jacobian` (the main method) or `vertex`"),
            }),
        }
    }
}
