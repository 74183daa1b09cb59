//! Base mesh, vertex groups, skinning weights and identity blending (base + Σ αᵢ · targetᵢ with
//! the weights of [`MacroParams::target_weights`]).

use std::collections::HashMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use npr_geom::{DVec3, TriMesh};
use npr_io::obj::read_obj;

use super::macros::MacroParams;
use super::rig::Rig;
use crate::{DataError, Result};
use npr_io::skinning::SkinWeights;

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

/// The anny/MakeHuman body model read from an unpacked wheel ([`super::fetch::unpack_wheel`]).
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

    /// The unpacked wheel's `anny/data` folder the model was loaded from.
    pub fn root(&self) -> &Path {
        &self.root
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
    ///
    /// Fails with [`DataError::InvalidArgument`] for a parameter outside `[0, 1]`.
    pub fn identity_positions(&self, params: &MacroParams) -> Result<Vec<DVec3>> {
        params.validate()?;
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
