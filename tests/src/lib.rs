//! Helpers for npr's cross-crate integration tests.
//!
//! The golden files in `assets/golden/` are written by `scripts/golden/make_golden.py` with
//! libigl (see that script for the layout); this crate reads them into plain vectors and compares
//! sparse matrices without ever building a dense `#V by #V` matrix. The tests only read committed
//! files: neither Python nor libigl is needed to run them.

pub mod fuzz;

use std::collections::HashMap;
use std::fmt;
use std::io::Read;
use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors};

/// Relative tolerance of the golden comparisons, with respect to the reference's max abs entry.
pub const REL_TOL: f64 = 1e-10;

/// `assets/golden/` of this workspace.
pub fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("assets")
        .join("golden")
}

/// The golden files in `dir`, as `(mesh name, path)` sorted by name.
///
/// A golden file is `<mesh>.golden.safetensors`, or `<mesh>.golden.safetensors.gz` when the
/// generator gzipped it.
pub fn golden_files(dir: &Path) -> std::io::Result<Vec<(String, PathBuf)>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let path = entry?.path();
        let Some(file) = path.file_name().and_then(|n| n.to_str()) else {
            continue;
        };
        let stem = file
            .strip_suffix(".golden.safetensors.gz")
            .or_else(|| file.strip_suffix(".golden.safetensors"));
        if let Some(stem) = stem {
            out.push((stem.to_owned(), path));
        }
    }
    out.sort();
    Ok(out)
}

/// The values of one tensor, converted from its little-endian bytes.
#[derive(Clone, Debug, PartialEq)]
pub enum TensorData {
    /// An `F64` tensor.
    F64(Vec<f64>),
    /// An `I64` tensor.
    I64(Vec<i64>),
}

/// One tensor of a golden file: its shape and its values in row-major order.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    /// The shape, outermost dimension first.
    pub shape: Vec<usize>,
    /// The values.
    pub data: TensorData,
}

/// A golden reference file loaded into memory.
#[derive(Clone, Debug)]
pub struct Golden {
    /// The file it was read from.
    pub path: PathBuf,
    /// The string metadata (`__metadata__` of the safetensors header).
    pub metadata: HashMap<String, String>,
    /// The tensors by name.
    pub tensors: HashMap<String, Tensor>,
}

impl Golden {
    /// Reads a golden file, gunzipping it first when its name ends in `.gz`.
    ///
    /// Only `F64` and `I64` tensors are accepted (the generator writes no other type).
    pub fn load(path: impl AsRef<Path>) -> Result<Self, String> {
        let path = path.as_ref();
        let raw = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let bytes = if path.extension().is_some_and(|e| e == "gz") {
            let mut out = Vec::new();
            flate2::read::GzDecoder::new(raw.as_slice())
                .read_to_end(&mut out)
                .map_err(|e| format!("{}: gunzip: {e}", path.display()))?;
            out
        } else {
            raw
        };
        let (_, header) = SafeTensors::read_metadata(&bytes)
            .map_err(|e| format!("{}: safetensors header: {e:?}", path.display()))?;
        let metadata = header.metadata().clone().unwrap_or_default();
        let st = SafeTensors::deserialize(&bytes)
            .map_err(|e| format!("{}: safetensors: {e:?}", path.display()))?;
        let mut tensors = HashMap::new();
        for (name, view) in st.tensors() {
            let bytes = view.data();
            let data = match view.dtype() {
                Dtype::F64 => TensorData::F64(
                    bytes
                        .chunks_exact(8)
                        .map(|c| f64::from_le_bytes(c.try_into().expect("8-byte chunk")))
                        .collect(),
                ),
                Dtype::I64 => TensorData::I64(
                    bytes
                        .chunks_exact(8)
                        .map(|c| i64::from_le_bytes(c.try_into().expect("8-byte chunk")))
                        .collect(),
                ),
                other => {
                    return Err(format!(
                        "{}: tensor {name} has dtype {other:?}; only F64 and I64 are expected",
                        path.display()
                    ));
                }
            };
            let tensor = Tensor {
                shape: view.shape().to_vec(),
                data,
            };
            tensors.insert(name, tensor);
        }
        Ok(Self {
            path: path.to_owned(),
            metadata,
            tensors,
        })
    }

    fn get(&self, name: &str) -> Result<&Tensor, String> {
        self.tensors
            .get(name)
            .ok_or_else(|| format!("{}: no tensor {name}", self.path.display()))
    }

    /// The shape of tensor `name`.
    pub fn shape(&self, name: &str) -> Result<&[usize], String> {
        Ok(&self.get(name)?.shape)
    }

    /// The values of `F64` tensor `name`, row-major.
    pub fn f64(&self, name: &str) -> Result<&[f64], String> {
        match &self.get(name)?.data {
            TensorData::F64(v) => Ok(v),
            TensorData::I64(_) => Err(format!(
                "{}: tensor {name} is I64, not F64",
                self.path.display()
            )),
        }
    }

    /// The values of `I64` tensor `name`, row-major.
    pub fn i64(&self, name: &str) -> Result<&[i64], String> {
        match &self.get(name)?.data {
            TensorData::I64(v) => Ok(v),
            TensorData::F64(_) => Err(format!(
                "{}: tensor {name} is F64, not I64",
                self.path.display()
            )),
        }
    }

    /// Metadata entry `key`.
    pub fn meta(&self, key: &str) -> Result<&str, String> {
        self.metadata
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| format!("{}: no metadata {key}", self.path.display()))
    }

    /// The sparse matrix stored as `<name>.rows`, `<name>.cols`, `<name>.vals` with its shape
    /// `"rows,cols"` in metadata `<name>.shape`.
    pub fn coo(&self, name: &str) -> Result<Coo, String> {
        let shape = self.meta(&format!("{name}.shape"))?;
        let bad = || format!("{}: bad {name}.shape {shape:?}", self.path.display());
        let (r, c) = shape.split_once(',').ok_or_else(bad)?;
        let shape = (
            r.trim().parse().map_err(|_| bad())?,
            c.trim().parse().map_err(|_| bad())?,
        );
        let rows = self.i64(&format!("{name}.rows"))?;
        let cols = self.i64(&format!("{name}.cols"))?;
        let vals = self.f64(&format!("{name}.vals"))?;
        if rows.len() != vals.len() || cols.len() != vals.len() {
            return Err(format!(
                "{}: {name}: {} rows, {} cols, {} vals",
                self.path.display(),
                rows.len(),
                cols.len(),
                vals.len()
            ));
        }
        let mut triplets = Vec::with_capacity(vals.len());
        for ((&r, &c), &v) in rows.iter().zip(cols).zip(vals) {
            let (Ok(r), Ok(c)) = (usize::try_from(r), usize::try_from(c)) else {
                return Err(format!(
                    "{}: {name}: negative index ({r}, {c})",
                    self.path.display()
                ));
            };
            if r >= shape.0 || c >= shape.1 {
                return Err(format!(
                    "{}: {name}: entry ({r}, {c}) outside shape {shape:?}",
                    self.path.display()
                ));
            }
            triplets.push((r, c, v));
        }
        Ok(Coo::from_triplets(shape, triplets))
    }
}

/// A sparse matrix in canonical coordinate form: entries sorted by (row, column), duplicates
/// summed, exact zeros dropped.
#[derive(Clone, Debug, PartialEq)]
pub struct Coo {
    /// `(rows, cols)`.
    pub shape: (usize, usize),
    /// `(row, col, value)` in canonical order.
    pub entries: Vec<(usize, usize, f64)>,
}

impl Coo {
    /// Canonicalizes arbitrary triplets (any order, duplicates allowed).
    pub fn from_triplets(shape: (usize, usize), mut triplets: Vec<(usize, usize, f64)>) -> Self {
        triplets.sort_by_key(|&(r, c, _)| (r, c));
        let mut entries: Vec<(usize, usize, f64)> = Vec::with_capacity(triplets.len());
        for (r, c, v) in triplets {
            match entries.last_mut() {
                Some(last) if last.0 == r && last.1 == c => last.2 += v,
                _ => entries.push((r, c, v)),
            }
        }
        entries.retain(|&(_, _, v)| v != 0.0);
        Self { shape, entries }
    }

    /// The entries of a `sprs` matrix (CSR or CSC).
    pub fn from_csmat(m: &sprs::CsMat<f64>) -> Self {
        let triplets = m.iter().map(|(&v, (r, c))| (r, c, v)).collect();
        Self::from_triplets((m.rows(), m.cols()), triplets)
    }

    /// The matrix whose row `map(r)` is this matrix's row `r` (`map` must be a permutation of
    /// `0..rows`).
    pub fn permute_rows(&self, map: impl Fn(usize) -> usize) -> Self {
        let triplets = self
            .entries
            .iter()
            .map(|&(r, c, v)| (map(r), c, v))
            .collect();
        Self::from_triplets(self.shape, triplets)
    }

    /// Largest absolute entry (0 for an empty matrix).
    pub fn max_abs(&self) -> f64 {
        self.entries
            .iter()
            .fold(0.0, |m, &(_, _, v)| m.max(v.abs()))
    }
}

/// The outcome of comparing computed values with reference values.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    /// `max |actual - expected| / scale`.
    pub max_rel: f64,
    /// The scale: the reference's max abs entry (1 if that is 0).
    pub scale: f64,
    /// Where the largest difference is: `(index or (row, col), actual, expected)`.
    pub worst: Option<(Vec<usize>, f64, f64)>,
    /// Entries stored only in the computed matrix (sparse comparisons; 0 for dense ones).
    pub only_actual: usize,
    /// Entries stored only in the reference matrix (sparse comparisons; 0 for dense ones).
    pub only_expected: usize,
}

impl Comparison {
    fn new(scale: f64) -> Self {
        Self {
            max_rel: 0.0,
            scale: if scale > 0.0 { scale } else { 1.0 },
            worst: None,
            only_actual: 0,
            only_expected: 0,
        }
    }

    fn record(&mut self, at: impl FnOnce() -> Vec<usize>, actual: f64, expected: f64) {
        let rel = (actual - expected).abs() / self.scale;
        if self.max_rel.is_nan() {
            return; // a NaN stays the worst
        }
        if self.worst.is_none() || rel.is_nan() || rel > self.max_rel {
            self.max_rel = rel;
            self.worst = Some((at(), actual, expected));
        }
    }

    /// Whether every difference is within `tol` relative (NaN never is).
    pub fn within(&self, tol: f64) -> bool {
        self.max_rel <= tol
    }
}

impl fmt::Display for Comparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "max rel err {:.3e} (scale {:.3e}",
            self.max_rel, self.scale
        )?;
        if let Some((at, a, e)) = &self.worst {
            write!(f, ", worst at {at:?}: {a:e} vs reference {e:e}")?;
        }
        if self.only_actual + self.only_expected > 0 {
            write!(
                f,
                ", pattern: {} entries only computed, {} only in reference",
                self.only_actual, self.only_expected
            )?;
        }
        write!(f, ")")
    }
}

/// Compares two sparse matrices entry by entry (an entry missing on one side counts as 0),
/// relative to the reference's max abs entry. Fails when the shapes differ.
pub fn compare_sparse(actual: &Coo, expected: &Coo) -> Result<Comparison, String> {
    if actual.shape != expected.shape {
        return Err(format!(
            "shape {:?} instead of the reference's {:?}",
            actual.shape, expected.shape
        ));
    }
    let mut cmp = Comparison::new(expected.max_abs());
    let (a, e) = (&actual.entries, &expected.entries);
    let (mut i, mut j) = (0, 0);
    while i < a.len() || j < e.len() {
        let ka = a.get(i).map(|&(r, c, _)| (r, c));
        let ke = e.get(j).map(|&(r, c, _)| (r, c));
        match (ka, ke) {
            (Some(x), Some(y)) if x == y => {
                cmp.record(|| vec![x.0, x.1], a[i].2, e[j].2);
                i += 1;
                j += 1;
            }
            (Some(x), y) if y.is_none_or(|y| x < y) => {
                cmp.only_actual += 1;
                cmp.record(|| vec![x.0, x.1], a[i].2, 0.0);
                i += 1;
            }
            (_, Some(y)) => {
                cmp.only_expected += 1;
                cmp.record(|| vec![y.0, y.1], 0.0, e[j].2);
                j += 1;
            }
            (_, None) => unreachable!("loop condition"),
        }
    }
    Ok(cmp)
}

/// Compares two dense arrays element by element, relative to the reference's max abs entry.
/// Fails when the lengths differ.
pub fn compare_dense(actual: &[f64], expected: &[f64]) -> Result<Comparison, String> {
    if actual.len() != expected.len() {
        return Err(format!(
            "{} values instead of the reference's {}",
            actual.len(),
            expected.len()
        ));
    }
    let scale = expected.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let mut cmp = Comparison::new(scale);
    for (k, (&a, &e)) in actual.iter().zip(expected).enumerate() {
        cmp.record(|| vec![k], a, e);
    }
    Ok(cmp)
}

/// The workspace's internal dependency graph as a Mermaid block, from `cargo metadata
/// --no-deps` JSON: one `a --> b` line per normal (not dev or build) dependency of a workspace
/// crate on another, sorted; the tests crate and xtask are left out (they depend on everything).
pub fn crate_graph(metadata: &serde_json::Value) -> String {
    let packages = metadata["packages"].as_array().cloned().unwrap_or_default();
    let names: std::collections::BTreeSet<String> = packages
        .iter()
        .filter_map(|p| p["name"].as_str().map(str::to_owned))
        .collect();
    let mut edges = std::collections::BTreeSet::new();
    for p in &packages {
        let Some(name) = p["name"].as_str() else {
            continue;
        };
        if name == "npr-tests" || name == "xtask" {
            continue;
        }
        for d in p["dependencies"].as_array().into_iter().flatten() {
            let dep = d["name"].as_str().unwrap_or_default();
            if d["kind"].is_null() && names.contains(dep) {
                edges.insert(format!("    {name} --> {dep}"));
            }
        }
    }
    let mut out = String::from("```mermaid\ngraph TD\n");
    for e in &edges {
        out.push_str(e);
        out.push('\n');
    }
    out.push_str("```\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coo_sums_duplicates_and_drops_zeros() {
        let m = Coo::from_triplets(
            (3, 3),
            vec![
                (2, 0, 1.0),
                (0, 1, 2.0),
                (2, 0, -1.0),
                (0, 1, 0.5),
                (1, 1, 0.0),
            ],
        );
        assert_eq!(m.entries, vec![(0, 1, 2.5)]);
    }

    #[test]
    fn sparse_comparison_counts_pattern_differences() {
        let a = Coo::from_triplets((2, 2), vec![(0, 0, 2.0), (1, 1, 1e-20)]);
        let e = Coo::from_triplets((2, 2), vec![(0, 0, 2.0), (0, 1, 1.0)]);
        let c = compare_sparse(&a, &e).unwrap();
        assert_eq!((c.only_actual, c.only_expected), (1, 1));
        assert_eq!(c.max_rel, 1.0 / 2.0);
        assert_eq!(c.worst.as_ref().unwrap().0, vec![0, 1]);
        assert!(compare_sparse(&a, &Coo::from_triplets((2, 3), vec![])).is_err());
    }

    #[test]
    fn dense_comparison_catches_nan() {
        let c = compare_dense(&[1.0, f64::NAN, 3.0], &[1.0, 2.0, 3.0]).unwrap();
        assert!(!c.within(REL_TOL));
        assert_eq!(c.worst.unwrap().0, vec![1]);
        let c = compare_dense(&[1.0, 2.0, 3.0 + 3e-12], &[1.0, 2.0, 3.0]).unwrap();
        assert!(c.within(REL_TOL), "{c}");
    }

    #[test]
    fn permute_rows_moves_entries() {
        let m = Coo::from_triplets((2, 1), vec![(0, 0, 1.0), (1, 0, 2.0)]);
        assert_eq!(
            m.permute_rows(|r| 1 - r).entries,
            vec![(0, 0, 2.0), (1, 0, 1.0)]
        );
    }
}
