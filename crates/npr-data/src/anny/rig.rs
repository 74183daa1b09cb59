//! The default MPFB2 rig (bones placed from the shaped mesh), its skinning weights and the
//! per-identity joint frames the pose sampler rotates in.

use std::collections::HashMap;
use std::path::Path;

use glam::DMat3;
use npr_geom::DVec3;
use serde::Deserialize;

use super::model::AnnyModel;
use crate::{DataError, Result};
use npr_io::skinning::SkinWeights;

/// Where a bone head sits, as `rig.default.json` places it from the (shaped) mesh.
#[derive(Clone, Debug, PartialEq)]
pub enum Placement {
    /// Mean of the vertices of a joint-cube vertex group.
    Cube(String),
    /// One vertex.
    Vertex(u32),
    /// Mean of listed vertices.
    Mean(Vec<u32>),
}

/// One bone of the rig.
#[derive(Clone, Debug, PartialEq)]
pub struct Bone {
    /// Bone name, e.g. `upperarm01.L`.
    pub name: String,
    /// Parent bone index (`None` for the root); parents come before children.
    pub parent: Option<usize>,
    /// How its head (the joint it rotates about) is placed.
    pub head: Placement,
    /// How its tail (the other end; head → tail is the bone axis) is placed.
    pub tail: Placement,
}

/// A rig: bones in parent-before-child order.
#[derive(Clone, Debug)]
pub struct Rig {
    bones: Vec<Bone>,
}

#[derive(Deserialize)]
struct RawBone {
    parent: String,
    head: RawPlacement,
    tail: RawPlacement,
}

#[derive(Deserialize)]
struct RawPlacement {
    strategy: String,
    cube_name: Option<String>,
    vertex_index: Option<u32>,
    vertex_indices: Option<Vec<u32>>,
}

impl Rig {
    /// Reads `rig.<name>.json`.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(DataError::io(path))?;
        let raw: HashMap<String, RawBone> = serde_json::from_str(&text)
            .map_err(|e| DataError::parse(path, e.line(), format!("rig: {e}")))?;
        let mut names: Vec<&String> = raw.keys().collect();
        names.sort();
        // Parent-before-child order: repeatedly emit bones whose parent is emitted.
        let mut index: HashMap<&str, usize> = HashMap::new();
        let mut bones = Vec::with_capacity(names.len());
        while bones.len() < names.len() {
            let before = bones.len();
            for name in &names {
                if index.contains_key(name.as_str()) {
                    continue;
                }
                let b = &raw[*name];
                let parent = match b.parent.as_str() {
                    "" => None,
                    p => match index.get(p) {
                        Some(&i) => Some(i),
                        None if raw.contains_key(p) => continue,
                        None => {
                            return Err(DataError::parse(
                                path,
                                0,
                                format!("bone {name} has unknown parent {p}"),
                            ));
                        }
                    },
                };
                let head = placement(path, name, &b.head)?;
                let tail = placement(path, name, &b.tail)?;
                index.insert(name.as_str(), bones.len());
                bones.push(Bone {
                    name: (*name).clone(),
                    parent,
                    head,
                    tail,
                });
            }
            if bones.len() == before {
                return Err(DataError::parse(path, 0, "the bone hierarchy has a cycle"));
            }
        }
        Ok(Self { bones })
    }

    /// The bones, parents first.
    pub fn bones(&self) -> &[Bone] {
        &self.bones
    }

    /// Index of the bone named `name`.
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.bones.iter().position(|b| b.name == name)
    }

    /// Reads `weights.<name>.json` (`{"weights": {bone: [[vertex, weight], …]}}`) for the first
    /// `vertices` vertices; each vertex's entries in bone order.
    pub fn read_weights(&self, path: &Path, vertices: usize) -> Result<SkinWeights> {
        #[derive(Deserialize)]
        struct Raw {
            weights: HashMap<String, Vec<(u32, f64)>>,
        }
        let text = std::fs::read_to_string(path).map_err(DataError::io(path))?;
        let raw: Raw = serde_json::from_str(&text)
            .map_err(|e| DataError::parse(path, e.line(), format!("weights: {e}")))?;
        let mut rows = vec![Vec::new(); vertices];
        for (bone, list) in raw.weights {
            let b = self.index_of(&bone).ok_or_else(|| {
                DataError::parse(
                    path,
                    0,
                    format!("weights for bone {bone}, which the rig lacks"),
                )
            })?;
            for (v, w) in list {
                if let Some(row) = rows.get_mut(v as usize) {
                    row.push((b as u32, w));
                }
            }
        }
        // The JSON object is read into a hash map, visited in a different order in every
        // process: sort each row by bone so that skinning sums (and ties between equal weights)
        // come out the same in every run.
        for row in &mut rows {
            row.sort_by_key(|&(b, _)| b);
        }
        Ok(SkinWeights::from_rows(self.bones.len(), rows)?)
    }

    /// Head position of every bone for the full base-mesh positions `all` (`19158 by 3`).
    pub fn heads(&self, all: &[DVec3], model: &AnnyModel) -> Result<Vec<DVec3>> {
        self.bones
            .iter()
            .map(|b| locate(&b.head, &b.name, all, model))
            .collect()
    }

    /// Tail position of every bone for the full base-mesh positions `all` (`19158 by 3`).
    pub fn tails(&self, all: &[DVec3], model: &AnnyModel) -> Result<Vec<DVec3>> {
        self.bones
            .iter()
            .map(|b| locate(&b.tail, &b.name, all, model))
            .collect()
    }
}

fn placement(path: &Path, name: &str, h: &RawPlacement) -> Result<Placement> {
    match (
        h.strategy.as_str(),
        &h.cube_name,
        h.vertex_index,
        &h.vertex_indices,
    ) {
        ("CUBE", Some(c), _, _) => Ok(Placement::Cube(c.clone())),
        ("VERTEX", _, Some(v), _) => Ok(Placement::Vertex(v)),
        ("MEAN", _, _, Some(v)) if !v.is_empty() => Ok(Placement::Mean(v.clone())),
        (s, ..) => Err(DataError::parse(
            path,
            0,
            format!("bone {name}: placement strategy {s} without its vertex data"),
        )),
    }
}

fn locate(p: &Placement, bone: &str, all: &[DVec3], model: &AnnyModel) -> Result<DVec3> {
    let mean = |idx: &[u32]| -> Option<DVec3> {
        let sum: DVec3 = idx
            .iter()
            .map(|&v| all.get(v as usize).copied())
            .sum::<Option<DVec3>>()?;
        Some(sum / idx.len() as f64)
    };
    let found = match p {
        Placement::Cube(c) => model.group(c).and_then(mean),
        Placement::Vertex(v) => all.get(*v as usize).copied(),
        Placement::Mean(v) => mean(v),
    };
    found.ok_or_else(|| DataError::Inconsistent {
        set: "anny rig".into(),
        message: format!("bone {bone}: its placement vertices are not in the mesh"),
    })
}

/// The joints of one identity: bone heads and rest frames, from its shaped base mesh.
///
/// `frames[b]` has columns `x, y, z`: `y` along the bone (head → tail), `x` the subject's left
/// (world +x) made orthogonal to `y` (world +z instead for bones within 37° of the x axis, such
/// as the clavicles), `z = x × y`. For a bone hanging down `z` points backward, for one pointing
/// up it points forward.
#[derive(Clone, Debug)]
pub struct Joints {
    /// `#B` head positions.
    pub heads: Vec<DVec3>,
    /// `#B` orthonormal rest frames.
    pub frames: Vec<DMat3>,
}

impl Joints {
    /// The joints of the identity whose full base positions are `all` (`19158 by 3`).
    pub fn new(model: &AnnyModel, all: &[DVec3]) -> Result<Self> {
        let heads = model.rig().heads(all, model)?;
        let tails = model.rig().tails(all, model)?;
        let frames = heads
            .iter()
            .zip(&tails)
            .map(|(&h, &t)| {
                let y = (t - h).try_normalize().unwrap_or(DVec3::Y);
                let reference = if y.x.abs() > 0.8 { DVec3::Z } else { DVec3::X };
                let x = (reference - reference.dot(y) * y).normalize();
                DMat3::from_cols(x, y, x.cross(y))
            })
            .collect();
        Ok(Self { heads, frames })
    }
}
