//! A set of image feature vectors (Inception pool3 features of renders, or any embedding): the
//! input of [`fid`](crate::fid) and [`kid`](crate::kid).

use faer::Mat;

use crate::{EvalError, Result};

/// `N by D` feature vectors, one row per image, held in f64 so the statistics of thousands of
/// 2048-d vectors keep their precision.
#[derive(Clone, Debug, PartialEq)]
pub struct Features {
    name: String,
    rows: Mat<f64>,
}

impl Features {
    /// Wraps `N` rows of `D` features each (f32, as networks output them).
    ///
    /// Fails when there are no rows, when rows differ in length or are empty, or when a value is
    /// NaN or infinite (the error names the set, the row and the column).
    pub fn from_rows<R: AsRef<[f32]>>(name: impl Into<String>, rows: &[R]) -> Result<Self> {
        let name = name.into();
        let Some(first) = rows.first() else {
            return Err(EvalError::Features {
                set: name,
                detail: "it has no feature vectors".into(),
            });
        };
        let dim = first.as_ref().len();
        if dim == 0 {
            return Err(EvalError::Features {
                set: name,
                detail: "its feature vectors are empty".into(),
            });
        }
        for (i, row) in rows.iter().enumerate() {
            let row = row.as_ref();
            if row.len() != dim {
                return Err(EvalError::Features {
                    set: name,
                    detail: format!(
                        "row {i} has {} features but row 0 has {dim}; every image must go \
                         through the same network",
                        row.len()
                    ),
                });
            }
            if let Some(j) = row.iter().position(|v| !v.is_finite()) {
                return Err(EvalError::Features {
                    set: name,
                    detail: format!(
                        "row {i}, feature {j} is {}; the network's input or weights are corrupt",
                        row[j]
                    ),
                });
            }
        }
        let rows = Mat::from_fn(rows.len(), dim, |i, j| f64::from(rows[i].as_ref()[j]));
        Ok(Self { name, rows })
    }

    /// Name of the set, used in error messages and reports.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of feature vectors `N`.
    pub fn len(&self) -> usize {
        self.rows.nrows()
    }

    /// Whether there are no feature vectors (never true for a constructed set).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Feature dimension `D`.
    pub fn dim(&self) -> usize {
        self.rows.ncols()
    }

    /// The `N by D` matrix of features.
    pub fn rows(&self) -> faer::MatRef<'_, f64> {
        self.rows.as_ref()
    }

    /// The rows `indices` (in that order) as a new set named `name`.
    ///
    /// Fails when an index is out of range or `indices` is empty.
    pub fn select(&self, name: impl Into<String>, indices: &[usize]) -> Result<Self> {
        let name = name.into();
        if indices.is_empty() {
            return Err(EvalError::Features {
                set: name,
                detail: "no rows were selected".into(),
            });
        }
        if let Some(&bad) = indices.iter().find(|&&i| i >= self.len()) {
            return Err(EvalError::Features {
                set: name,
                detail: format!(
                    "row {bad} selected from {}, which has {}",
                    self.name,
                    self.len()
                ),
            });
        }
        let rows = Mat::from_fn(indices.len(), self.dim(), |i, j| self.rows[(indices[i], j)]);
        Ok(Self { name, rows })
    }

    /// Fails unless `other` has the same feature dimension.
    pub(crate) fn check_same_dim(&self, other: &Features) -> Result<()> {
        if self.dim() == other.dim() {
            return Ok(());
        }
        Err(EvalError::Features {
            set: other.name.clone(),
            detail: format!(
                "its features have {} dimensions but those of {} have {}; compare features of \
                 one network",
                other.dim(),
                self.name,
                self.dim()
            ),
        })
    }

    /// Fails unless there are at least `needed` rows, saying what for.
    pub(crate) fn check_count(&self, needed: usize, what: &str) -> Result<()> {
        if self.len() >= needed {
            return Ok(());
        }
        Err(EvalError::Features {
            set: self.name.clone(),
            detail: format!(
                "{} feature vectors, but {what} needs at least {needed}",
                self.len()
            ),
        })
    }
}
