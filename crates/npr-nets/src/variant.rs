//! Which of the paper's two pose representations a pair of networks implements: one type, so a
//! configuration cannot ask for face tokens with vertex outputs or the other way round.

use std::str::FromStr;

use npr_geom::{DVec3, TriMesh};
use serde::{Deserialize, Serialize};

use crate::NetsError;

/// The representation g reads and h writes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Variant {
    /// Face tokens in (posed centroid and the 3×3 Jacobian relative to the template, 9 input
    /// channels), per-face Jacobians out, vertices by the Poisson solve on the target
    /// (Sec. 3.3, Eq. 4): the main method.
    #[default]
    Jacobian,
    /// Vertex tokens in (the posed position, 3 input channels), vertex positions out
    /// (Sec. 3.2, Eq. 2).
    Vertex,
}

impl Variant {
    /// Both variants, the main one first.
    pub const ALL: [Variant; 2] = [Variant::Jacobian, Variant::Vertex];

    /// Input channels per token of g: 9 (a face's Jacobian) or 3 (a vertex position).
    pub fn token_channels(self) -> usize {
        match self {
            Variant::Jacobian => 9,
            Variant::Vertex => 3,
        }
    }

    /// Values per query of h: 9 (a face's Jacobian) or 3 (a vertex position).
    pub fn output_channels(self) -> usize {
        match self {
            Variant::Jacobian => 9,
            Variant::Vertex => 3,
        }
    }

    /// The points h queries on a (prepared) template `mesh`: its face centroids (`#F by 3`) or
    /// its vertices (`#V by 3`).
    pub fn queries(self, mesh: &TriMesh) -> Vec<DVec3> {
        match self {
            Variant::Jacobian => npr_geom::ops::face_centroids(mesh),
            Variant::Vertex => mesh.positions().to_vec(),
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
    type Err = NetsError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "jacobian" | "jacobians" => Ok(Variant::Jacobian),
            "vertex" | "vertices" => Ok(Variant::Vertex),
            _ => Err(NetsError::InvalidConfig(format!(
                "variant {s:?}; use `jacobian` (the main method) or `vertex`"
            ))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_are_refused_with_the_choices() {
        for v in Variant::ALL {
            assert_eq!(v.name().parse::<Variant>().unwrap(), v);
            assert_eq!(v.to_string(), v.name());
        }
        assert_eq!("Vertices".parse::<Variant>().unwrap(), Variant::Vertex);
        let err = "faces".parse::<Variant>().unwrap_err().to_string();
        assert!(
            err.contains("`jacobian`") && err.contains("`vertex`"),
            "{err}"
        );
    }
}
