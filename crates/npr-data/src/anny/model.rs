//! Base mesh, vertex groups, macro morph targets and identity blending.

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use npr_geom::io::obj::read_obj;
use npr_geom::{DVec3, TriMesh};

use super::rig::Rig;
use crate::skinning::SkinWeights;
use crate::{DataError, Result};

/// Vertices of the `body` group of hm08 (indices `0..13380`); the rest is helper geometry.
pub const BODY_VERTICES: usize = 13380;

/// A sparse morph target: `(vertex, offset)` pairs.
pub type Target = Vec<(u32, DVec3)>;

/// Reads a gzip text target (`index dx dy dz` lines; `#` comments).
pub fn read_target(path: &Path) -> Result<Target> {
    let file = std::fs::File::open(path).map_err(DataError::io(path))?;
    let mut text = String::new();
    flate2::read::GzDecoder::new(file)
        .read_to_string(&mut text)
        .map_err(DataError::io(path))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let t: Vec<&str> = line.split_ascii_whitespace().collect();
        let parsed = (t.len() == 4)
            .then(|| {
                Some((
                    t[0].parse::<u32>().ok()?,
                    DVec3::new(t[1].parse().ok()?, t[2].parse().ok()?, t[3].parse().ok()?),
                ))
            })
            .flatten();
        out.push(parsed.ok_or_else(|| {
            DataError::parse(path, i + 1, format!("`{line}` is not `index dx dy dz`"))
        })?);
    }
    Ok(out)
}

/// The macro parameters of MakeHuman, each in `[0, 1]`; 0.5 everywhere is the base mesh.
///
/// Blending (MakeHuman macro modifiers, `macro.json`): each parameter is split piecewise
/// linearly between named levels (gender female→male; age baby→child at 0.1875, child→young at
/// 0.5, young→old at 1; muscle and weight min→average at 0.5→max), and the target
/// `universal-<gender>-<age>-<muscle>-<weight>` gets the product of its levels' weights.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MacroParams {
    /// 0 = female, 1 = male.
    pub gender: f64,
    /// 0 = baby, 0.1875 = child, 0.5 = young adult (25 years), 1 = old.
    pub age: f64,
    /// 0 = minimum, 0.5 = average, 1 = maximum muscularity.
    pub muscle: f64,
    /// 0 = minimum, 0.5 = average, 1 = maximum weight.
    pub weight: f64,
}

impl Default for MacroParams {
    fn default() -> Self {
        Self {
            gender: 0.5,
            age: 0.5,
            muscle: 0.5,
            weight: 0.5,
        }
    }
}

/// `(level, weight)` of a piecewise-linear parameter with `knots` and `levels` (one per knot).
fn levels(x: f64, knots: &[f64], names: &[&'static str]) -> Vec<(&'static str, f64)> {
    let x = x.clamp(0.0, 1.0);
    for k in 0..knots.len() - 1 {
        if x <= knots[k + 1] || k + 2 == knots.len() {
            let t = (x - knots[k]) / (knots[k + 1] - knots[k]);
            return [(names[k], 1.0 - t), (names[k + 1], t)]
                .into_iter()
                .filter(|&(_, w)| w > 0.0)
                .collect();
        }
    }
    unreachable!("knots has at least two entries")
}

impl MacroParams {
    /// The `(file stem, weight)` of every `universal-*` macro target with non-zero weight.
    pub fn target_weights(&self) -> Vec<(String, f64)> {
        let g = levels(self.gender, &[0.0, 1.0], &["female", "male"]);
        let a = levels(
            self.age,
            &[0.0, 0.1875, 0.5, 1.0],
            &["baby", "child", "young", "old"],
        );
        let m = levels(
            self.muscle,
            &[0.0, 0.5, 1.0],
            &["minmuscle", "averagemuscle", "maxmuscle"],
        );
        let w = levels(
            self.weight,
            &[0.0, 0.5, 1.0],
            &["minweight", "averageweight", "maxweight"],
        );
        let mut out = Vec::new();
        for &(gn, gw) in &g {
            for &(an, aw) in &a {
                for &(mn, mw) in &m {
                    for &(wn, ww) in &w {
                        out.push((format!("universal-{gn}-{an}-{mn}-{wn}"), gw * aw * mw * ww));
                    }
                }
            }
        }
        out
    }
}

/// The anny/MakeHuman body model read from an unpacked wheel ([`super::fetch::fetch`]).
#[derive(Debug)]
pub struct AnnyModel {
    root: PathBuf,
    /// The full hm08 base mesh: 19158 vertices including helpers and joint cubes.
    base: TriMesh,
    /// The body surface: the first 13380 vertices and the faces of the `body` group (quads split
    /// into two triangles), its own face list.
    body: TriMesh,
    groups: HashMap<String, Vec<u32>>,
    rig: Rig,
    weights: SkinWeights,
}

impl AnnyModel {
    /// Loads the model from `root` = `<dir>/anny/data` of an unpacked wheel.
    pub fn load(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        let mpfb = root.join("mpfb2");
        let base = read_obj(mpfb.join("3dobjs/base.obj"))?;
        let faces: Vec<[u32; 3]> = base
            .faces()
            .iter()
            .copied()
            .filter(|f| f.iter().all(|&v| (v as usize) < BODY_VERTICES))
            .collect();
        let body = TriMesh::new(
            "anny-body",
            base.positions()[..BODY_VERTICES].to_vec(),
            faces,
        )?;
        let groups_path = mpfb.join("mesh_metadata/basemesh_vertex_groups.json");
        let groups = read_groups(&groups_path)?;
        let rig = Rig::read(&mpfb.join("rigs/standard/rig.default.json"))?;
        let weights = rig.read_weights(
            &mpfb.join("rigs/standard/weights.default.json"),
            BODY_VERTICES,
        )?;
        Ok(Self {
            root,
            base,
            body,
            groups,
            rig,
            weights,
        })
    }

    /// The body at rest with base parameters: `V  13380 by 3`, `F  26756 by 3`.
    pub fn body(&self) -> &TriMesh {
        &self.body
    }

    /// The full base mesh (19158 vertices, helpers included).
    pub fn base(&self) -> &TriMesh {
        &self.base
    }

    /// Vertex indices of a group of `basemesh_vertex_groups.json` (ranges expanded).
    pub fn group(&self, name: &str) -> Option<&[u32]> {
        self.groups.get(name).map(Vec::as_slice)
    }

    /// The default rig.
    pub fn rig(&self) -> &Rig {
        &self.rig
    }

    /// Skinning weights of the body vertices (`13380 by 163`).
    pub fn weights(&self) -> &SkinWeights {
        &self.weights
    }

    /// All 19158 base positions of an identity: base + Σ αᵢ · targetᵢ.
    pub fn identity_positions(&self, params: &MacroParams) -> Result<Vec<DVec3>> {
        let mut positions = self.base.positions().to_vec();
        for (stem, w) in params.target_weights() {
            let path = self
                .root
                .join(format!("mpfb2/targets/macrodetails/{stem}.target.gz"));
            for (v, d) in read_target(&path)? {
                if let Some(p) = positions.get_mut(v as usize) {
                    *p += w * d;
                }
            }
        }
        Ok(positions)
    }

    /// The body of an identity at rest, sharing [`body`](Self::body)'s face list.
    pub fn identity(&self, params: &MacroParams) -> Result<TriMesh> {
        let all = self.identity_positions(params)?;
        Ok(self.body.with_positions(
            format!("anny-body {params:?}"),
            all[..BODY_VERTICES].to_vec(),
        )?)
    }
}

fn read_groups(path: &Path) -> Result<HashMap<String, Vec<u32>>> {
    let text = std::fs::read_to_string(path).map_err(DataError::io(path))?;
    let raw: HashMap<String, Vec<[u32; 2]>> = serde_json::from_str(&text)
        .map_err(|e| DataError::parse(path, e.line(), format!("vertex groups: {e}")))?;
    Ok(raw
        .into_iter()
        .map(|(k, ranges)| {
            let v = ranges.iter().flat_map(|&[a, b]| a..=b).collect();
            (k, v)
        })
        .collect())
}
