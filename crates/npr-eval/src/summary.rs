//! Aggregation of per-mesh errors.

use serde::{Deserialize, Serialize};

use crate::{FlipCounts, FlipReport, VertexErrors};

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

/// Flip counts over a set of poses: the summed [`FlipCounts`] (so fractions are over all faces of
/// all poses) and the pose with the largest inverted fraction.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FlipSummary {
    /// Poses aggregated.
    pub meshes: usize,
    /// Counts summed over the poses.
    pub total: FlipCounts,
    /// The pose with the largest `inverted / faces`, the first one among equals (compared exactly,
    /// in integers); `None` before any pose.
    pub worst: Option<FlipReport>,
}

impl FlipSummary {
    /// Adds one pose's report.
    pub fn push(&mut self, report: &FlipReport) {
        self.meshes += 1;
        self.total.add(&report.counts);
        if self
            .worst
            .as_ref()
            .is_none_or(|w| more_inverted(&report.counts, &w.counts))
        {
            self.worst = Some(report.clone());
        }
    }

    /// Merges another summary into this one: the same result, exactly, as pushing this summary's
    /// reports and then `other`'s in one pass.
    pub fn merge(&mut self, other: &FlipSummary) {
        self.meshes += other.meshes;
        self.total.add(&other.total);
        if let Some(theirs) = &other.worst
            && self
                .worst
                .as_ref()
                .is_none_or(|w| more_inverted(&theirs.counts, &w.counts))
        {
            self.worst = Some(theirs.clone());
        }
    }
}

/// Whether `a` has a strictly larger inverted fraction than `b` (exact: cross-multiplied).
fn more_inverted(a: &FlipCounts, b: &FlipCounts) -> bool {
    a.inverted as u128 * b.faces as u128 > b.inverted as u128 * a.faces as u128
}

impl FromIterator<FlipReport> for FlipSummary {
    fn from_iter<I: IntoIterator<Item = FlipReport>>(iter: I) -> Self {
        let mut s = Self::default();
        for r in iter {
            s.push(&r);
        }
        s
    }
}

impl std::fmt::Display for FlipSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let t = &self.total;
        write!(
            f,
            "inverted {:.3} % ({} of {} faces), against rigid {:.3} %, undetermined {} over {} \
             meshes",
            t.inverted_fraction() * 1e2,
            t.inverted,
            t.faces,
            t.against_rigid_fraction() * 1e2,
            t.undetermined,
            self.meshes
        )?;
        match &self.worst {
            Some(w) if w.counts.inverted > 0 => write!(
                f,
                "; most inverted: {} ({:.3} %)",
                w.mesh,
                w.counts.inverted_fraction() * 1e2
            ),
            _ => Ok(()),
        }
    }
}
