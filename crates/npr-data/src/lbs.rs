//! Rigged meshes with exact skinning ground truth (Songrun Liu 2015, MIT licence): `wolf`
//! (5075 V, 21 bones), `cow` (11666 V, 15 bones), `cheburashka` (6669 V, 11 bones).
//!
//! Each archive `lbs/<name>.tar.xz` unpacks to `<name>-all/` with
//! - `<name>.obj`: rest mesh, `V  #V by 3`, `F  #F by 3`
//! - `<name>.tgf`: libigl TGF skeleton (joint lines `i x y z`, `#`, bone lines `a b`, `#`; 1-based)
//! - `<name>.DMAT`: weights, header `cols rows` (`#B #V`) then the values column-major
//! - `poses-k/<name>-j.obj` and `poses-k/<name>-j.Tmat`: a posed mesh and its `4·#B by 3` stacked
//!   per-bone blocks `T_b` (row-vector convention)
//!
//! Posed vertex = `Σ_b w_b · [v 1] · T_b`; [`RiggedMesh::max_skinning_residual`] checks it.

use std::path::{Path, PathBuf};

use glam::{DAffine3, DMat3};
use npr_geom::{DVec3, TriMesh};
use npr_io::obj::read_obj;

use crate::archive::unpack_tar_xz;
use crate::naming::natural_cmp;
use crate::{DataError, DataPaths, PoseSet, Result};
use npr_io::skinning::{SkinWeights, linear_blend_skinning};

/// The rigged characters of `lbs/`.
pub const CHARACTERS: [&str; 3] = ["wolf", "cow", "cheburashka"];

/// One posed mesh with the bone transforms that produced it.
#[derive(Clone, Debug)]
pub struct RiggedPose {
    /// The posed mesh as stored (`V  #V by 3`, the rest mesh's face list).
    pub mesh: TriMesh,
    /// `#B` bone transforms, rest → posed.
    pub transforms: Vec<DAffine3>,
}

/// Coordinate differences between two sets of positions.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Residuals {
    /// Largest absolute coordinate difference.
    pub max: f64,
    /// Root mean square over all coordinates.
    pub rms: f64,
}

/// A rest mesh, its skeleton and weights, and posed meshes with their bone transforms.
#[derive(Clone, Debug)]
pub struct RiggedMesh {
    /// Character name.
    pub name: String,
    /// Rest mesh.
    pub rest: TriMesh,
    /// `#J by 3` joint positions of the TGF skeleton.
    pub joints: Vec<DVec3>,
    /// `#B` bones as 0-based joint index pairs (parent, child).
    pub bones: Vec<[u32; 2]>,
    /// `#V by #B` skinning weights.
    pub weights: SkinWeights,
    /// Poses in `(poses-k, j)` natural order.
    pub poses: Vec<RiggedPose>,
}

impl RiggedMesh {
    /// Unpacks `lbs/<name>.tar.xz` into the cache and loads it; see [`RiggedMesh::from_dir`].
    pub fn load(paths: &DataPaths, name: &str) -> Result<Self> {
        let archive = paths.shared_file(format!("lbs/{name}.tar.xz"))?;
        let dir = unpack_tar_xz(&archive, &paths.cache.join("lbs"))?;
        Self::from_dir(name, dir.join(format!("{name}-all")))
    }

    /// Loads an unpacked `<name>-all/` folder.
    ///
    /// Fails when a file is malformed, the weight matrix does not have `#V` rows, a `.Tmat` has
    /// another bone count than the weights, or a posed OBJ does not share the rest connectivity.
    pub fn from_dir(name: &str, dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        let rest = read_obj(dir.join(format!("{name}.obj")))?;
        let (joints, bones) = read_tgf(&dir.join(format!("{name}.tgf")))?;
        let dmat = dir.join(format!("{name}.DMAT"));
        let (rows, cols, values) = read_dmat(&dmat)?;
        if rows != rest.vertex_count() {
            return Err(DataError::Inconsistent {
                set: dmat.display().to_string(),
                message: format!(
                    "{rows} weight rows for {} rest vertices",
                    rest.vertex_count()
                ),
            });
        }
        // Column-major #V by #B → row-major.
        let mut dense = vec![0.0; rows * cols];
        for b in 0..cols {
            for v in 0..rows {
                dense[v * cols + b] = values[b * rows + v];
            }
        }
        let weights = SkinWeights::from_dense(rows, cols, &dense)?;

        let mut pose_files = Vec::new();
        for entry in std::fs::read_dir(dir).map_err(DataError::io(dir))? {
            let sub = entry.map_err(DataError::io(dir))?.path();
            let is_pose_dir = sub
                .file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("poses-"));
            if sub.is_dir() && is_pose_dir {
                for obj in crate::pose_set::list_obj_files(&sub, |_| true)? {
                    pose_files.push(obj);
                }
            }
        }
        pose_files.sort_by(|a, b| natural_cmp(&relative(dir, a), &relative(dir, b)));
        let mut poses = Vec::with_capacity(pose_files.len());
        for obj in pose_files {
            let mesh = read_obj(&obj)?;
            rest.check_same_connectivity(&mesh)?;
            let mesh = rest.with_positions(mesh.name().to_owned(), mesh.into_positions())?;
            let tmat = obj.with_extension("Tmat");
            let transforms = read_tmat(&tmat)?;
            if transforms.len() != cols {
                return Err(DataError::Inconsistent {
                    set: tmat.display().to_string(),
                    message: format!(
                        "{} bone transforms for {cols} weight columns",
                        transforms.len()
                    ),
                });
            }
            poses.push(RiggedPose { mesh, transforms });
        }
        Ok(Self {
            name: name.to_owned(),
            rest,
            joints,
            bones,
            weights,
            poses,
        })
    }

    /// Posed positions of pose `i` recomputed by skinning the rest mesh.
    pub fn skin(&self, i: usize) -> Result<Vec<DVec3>> {
        Ok(linear_blend_skinning(
            self.rest.positions(),
            &self.weights,
            &self.poses[i].transforms,
        )?)
    }

    /// Largest absolute coordinate difference between the stored posed meshes and the rest mesh
    /// skinned with their transforms, over all poses: about 1e-6 to 1e-5 in the files' units
    /// (they print 6 digits); see [`skinning_residuals`](Self::skinning_residuals).
    pub fn max_skinning_residual(&self) -> Result<f64> {
        Ok(self.skinning_residuals()?.max)
    }

    /// Maximum and root-mean-square coordinate difference between the stored posed meshes and
    /// the skinned rest mesh, over all poses, vertices and axes.
    pub fn skinning_residuals(&self) -> Result<Residuals> {
        let (mut max, mut sum_sq, mut count) = (0.0f64, 0.0, 0usize);
        for i in 0..self.poses.len() {
            let skinned = self.skin(i)?;
            for (a, b) in skinned.iter().zip(self.poses[i].mesh.positions()) {
                let d = *a - *b;
                max = max.max(d.abs().max_element());
                sum_sq += d.length_squared();
                count += 3;
            }
        }
        Ok(Residuals {
            max,
            rms: (sum_sq / count.max(1) as f64).sqrt(),
        })
    }

    /// The rest mesh and the stored posed meshes as a pose set.
    pub fn pose_set(&self) -> Result<PoseSet> {
        PoseSet::new(
            self.name.clone(),
            self.rest.clone(),
            self.poses.iter().map(|p| p.mesh.clone()).collect(),
        )
    }
}

fn relative(dir: &Path, p: &Path) -> String {
    p.strip_prefix(dir)
        .unwrap_or(p)
        .to_string_lossy()
        .into_owned()
}

fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(DataError::io(path))
}

fn numbers(path: &Path, line_no: usize, line: &str) -> Result<Vec<f64>> {
    line.split_ascii_whitespace()
        .map(|t| {
            t.parse::<f64>()
                .map_err(|_| DataError::parse(path, line_no, format!("`{t}` is not a number")))
        })
        .collect()
}

/// libigl DMAT: header `cols rows`, then `cols · rows` values column-major. Returns
/// `(rows, cols, values)`.
pub fn read_dmat(path: &Path) -> Result<(usize, usize, Vec<f64>)> {
    let text = read_text(path)?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| DataError::parse(path, 0, "empty file; a DMAT starts with `cols rows`"))?;
    let dims: Vec<usize> = header
        .split_ascii_whitespace()
        .map(|t| t.parse().ok())
        .collect::<Option<_>>()
        .filter(|d: &Vec<usize>| d.len() == 2)
        .ok_or_else(|| {
            DataError::parse(
                path,
                1,
                format!("header `{header}` is not `cols rows` (ASCII DMAT)"),
            )
        })?;
    let (cols, rows) = (dims[0], dims[1]);
    // Every value takes at least two bytes of text (a digit and a separator), so a header
    // claiming more is refused before anything is allocated for it.
    let count = rows
        .checked_mul(cols)
        .filter(|&n| n <= text.len() / 2)
        .ok_or_else(|| {
            DataError::parse(
                path,
                1,
                format!(
                    "header `{header}` claims a {rows} by {cols} matrix, more values than the \
                     {}-byte file can hold; is the header or the file damaged?",
                    text.len()
                ),
            )
        })?;
    let mut values = Vec::with_capacity(count);
    for (i, line) in lines {
        values.extend(numbers(path, i + 1, line)?);
    }
    if values.len() != count {
        return Err(DataError::parse(
            path,
            0,
            format!(
                "{} values for a {rows} by {cols} matrix; is the file truncated?",
                values.len()
            ),
        ));
    }
    Ok((rows, cols, values))
}

/// Stacked `4 by 3` per-bone blocks (rows: the linear part, then the translation) for
/// row vectors `[v 1] · T`, returned as column-vector affine maps.
pub fn read_tmat(path: &Path) -> Result<Vec<DAffine3>> {
    let text = read_text(path)?;
    let mut rows: Vec<DVec3> = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let n = numbers(path, i + 1, line)?;
        if n.len() != 3 {
            return Err(DataError::parse(
                path,
                i + 1,
                format!("{} values; each Tmat row has 3", n.len()),
            ));
        }
        rows.push(DVec3::new(n[0], n[1], n[2]));
    }
    if rows.is_empty() || !rows.len().is_multiple_of(4) {
        return Err(DataError::parse(
            path,
            0,
            format!("{} rows; a Tmat holds 4 rows per bone", rows.len()),
        ));
    }
    // [v 1]·T: x_j = Σ_i v_i T[i][j] + T[3][j], so the column-vector matrix has rows
    // T[·][j], i.e. its columns are T's rows 0..3.
    Ok(rows
        .chunks_exact(4)
        .map(|t| DAffine3 {
            matrix3: DMat3::from_cols(t[0], t[1], t[2]),
            translation: t[3],
        })
        .collect())
}

/// libigl TGF: joint lines `index x y z [...]`, a `#` line, bone lines `a b [...]` (1-based),
/// an optional `#` line. Returns joints and 0-based bones.
pub fn read_tgf(path: &Path) -> Result<(Vec<DVec3>, Vec<[u32; 2]>)> {
    let text = read_text(path)?;
    let mut joints = Vec::new();
    let mut bones = Vec::new();
    let mut section = 0;
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        if line.starts_with('#') {
            section += 1;
            continue;
        }
        let n = numbers(path, i + 1, line)?;
        match section {
            0 if n.len() >= 4 => joints.push(DVec3::new(n[1], n[2], n[3])),
            1 if n.len() >= 2 => {
                let index = |x: f64| {
                    (x >= 1.0 && x.fract() == 0.0 && (x as usize) <= joints.len())
                        .then(|| x as u32 - 1)
                        .ok_or_else(|| {
                            DataError::parse(
                                path,
                                i + 1,
                                format!("bone end {x} is not a joint index 1..={}", joints.len()),
                            )
                        })
                };
                bones.push([index(n[0])?, index(n[1])?]);
            }
            0 | 1 => {
                return Err(DataError::parse(
                    path,
                    i + 1,
                    "too few values (joints: `i x y z`, bones: `a b`)",
                ));
            }
            _ => {}
        }
    }
    Ok((joints, bones))
}

/// Where [`RiggedMesh::load`] unpacks `name`.
pub fn unpacked_dir(paths: &DataPaths, name: &str) -> PathBuf {
    paths
        .cache
        .join("lbs")
        .join(name)
        .join(format!("{name}-all"))
}
