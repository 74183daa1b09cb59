//! Aggregation of per-mesh errors.

use serde::{Deserialize, Serialize};

use crate::VertexErrors;

/// Errors over a set of meshes: means of each [`VertexErrors`] field, the largest vertex distance
/// seen, and the count.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ErrorSummary {
    /// Meshes aggregated.
    pub count: usize,
    /// Mean PMD.
    pub pmd: f64,
    /// Mean of the per-mesh mean vertex distances.
    pub mean_distance: f64,
    /// Largest vertex distance over all meshes.
    pub max_distance: f64,
}

impl ErrorSummary {
    /// Adds one mesh's errors (a running mean, so summaries of any size stay exact to rounding).
    pub fn push(&mut self, e: &VertexErrors) {
        self.count += 1;
        let w = 1.0 / self.count as f64;
        self.pmd += (e.pmd - self.pmd) * w;
        self.mean_distance += (e.mean_distance - self.mean_distance) * w;
        self.max_distance = self.max_distance.max(e.max_distance);
    }

    /// Merges another summary into this one (weighted by counts).
    pub fn merge(&mut self, other: &ErrorSummary) {
        let n = self.count + other.count;
        if n == 0 {
            return;
        }
        let (a, b) = (self.count as f64 / n as f64, other.count as f64 / n as f64);
        self.pmd = a * self.pmd + b * other.pmd;
        self.mean_distance = a * self.mean_distance + b * other.mean_distance;
        self.max_distance = self.max_distance.max(other.max_distance);
        self.count = n;
    }
}

impl FromIterator<VertexErrors> for ErrorSummary {
    fn from_iter<I: IntoIterator<Item = VertexErrors>>(iter: I) -> Self {
        let mut s = Self::default();
        for e in iter {
            s.push(&e);
        }
        s
    }
}

impl std::fmt::Display for ErrorSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "PMD {:.4} ×10⁻³, mean distance {:.4} ×10⁻², max distance {:.4} ×10⁻² over {} meshes",
            self.pmd * 1e3,
            self.mean_distance * 1e2,
            self.max_distance * 1e2,
            self.count
        )
    }
}
