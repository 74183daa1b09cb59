//! The default MPFB2 rig, its skinning weights, and a seeded pose sampler.

use std::collections::HashMap;
use std::path::Path;

use glam::{DAffine3, DMat3, EulerRot};
use npr_geom::{DVec3, TriMesh};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Deserialize;

use super::model::{AnnyModel, BODY_VERTICES, MacroParams};
use crate::skinning::{SkinWeights, linear_blend_skinning};
use crate::{DataError, PoseSet, Result};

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
                let h = &b.head;
                let head = match (
                    h.strategy.as_str(),
                    &h.cube_name,
                    h.vertex_index,
                    &h.vertex_indices,
                ) {
                    ("CUBE", Some(c), _, _) => Placement::Cube(c.clone()),
                    ("VERTEX", _, Some(v), _) => Placement::Vertex(v),
                    ("MEAN", _, _, Some(v)) if !v.is_empty() => Placement::Mean(v.clone()),
                    (s, ..) => {
                        return Err(DataError::parse(
                            path,
                            0,
                            format!("bone {name}: head strategy {s} without its vertex data"),
                        ));
                    }
                };
                index.insert(name.as_str(), bones.len());
                bones.push(Bone {
                    name: (*name).clone(),
                    parent,
                    head,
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
    /// `vertices` vertices.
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
        SkinWeights::from_rows(self.bones.len(), rows)
    }

    /// Head position of every bone for the full base-mesh positions `all` (`19158 by 3`).
    pub fn heads(&self, all: &[DVec3], model: &AnnyModel) -> Result<Vec<DVec3>> {
        let mean = |idx: &[u32]| -> Option<DVec3> {
            let sum: DVec3 = idx
                .iter()
                .map(|&v| all.get(v as usize).copied())
                .sum::<Option<DVec3>>()?;
            Some(sum / idx.len() as f64)
        };
        self.bones
            .iter()
            .map(|b| {
                let p = match &b.head {
                    Placement::Cube(c) => model.group(c).and_then(mean),
                    Placement::Vertex(v) => all.get(*v as usize).copied(),
                    Placement::Mean(v) => mean(v),
                };
                p.ok_or_else(|| DataError::Inconsistent {
                    set: "anny rig".into(),
                    message: format!("bone {}: its head vertices are not in the mesh", b.name),
                })
            })
            .collect()
    }
}

/// Anatomical range of one joint, in degrees, as XYZ Euler angles about the body axes of the
/// rest pose (x: the subject's left, y: up, z: forward), applied at the bone head.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimit {
    /// Bone name.
    pub bone: &'static str,
    /// `[min, max]` about x (flexion/extension), y (twist), z (abduction), degrees.
    pub range: [[f64; 2]; 3],
}

const fn limit(bone: &'static str, x: [f64; 2], y: [f64; 2], z: [f64; 2]) -> JointLimit {
    JointLimit {
        bone,
        range: [x, y, z],
    }
}

/// The joints the sampler moves, with their ranges (A-pose rest: arms down at about 45°).
pub const MAIN_JOINT_LIMITS: [JointLimit; 19] = [
    limit("spine05", [-15.0, 25.0], [-15.0, 15.0], [-10.0, 10.0]),
    limit("spine03", [-10.0, 20.0], [-15.0, 15.0], [-10.0, 10.0]),
    limit("spine01", [-10.0, 15.0], [-15.0, 15.0], [-10.0, 10.0]),
    limit("neck02", [-25.0, 30.0], [-40.0, 40.0], [-20.0, 20.0]),
    limit("head", [-20.0, 20.0], [-25.0, 25.0], [-15.0, 15.0]),
    limit("upperarm01.L", [-70.0, 30.0], [-20.0, 20.0], [-20.0, 60.0]),
    limit("upperarm01.R", [-70.0, 30.0], [-20.0, 20.0], [-60.0, 20.0]),
    limit("lowerarm01.L", [-10.0, 10.0], [-100.0, 0.0], [-5.0, 5.0]),
    limit("lowerarm01.R", [-10.0, 10.0], [0.0, 100.0], [-5.0, 5.0]),
    limit("wrist.L", [-30.0, 30.0], [-20.0, 20.0], [-30.0, 30.0]),
    limit("wrist.R", [-30.0, 30.0], [-20.0, 20.0], [-30.0, 30.0]),
    limit("upperleg01.L", [-80.0, 20.0], [-15.0, 15.0], [-10.0, 35.0]),
    limit("upperleg01.R", [-80.0, 20.0], [-15.0, 15.0], [-35.0, 10.0]),
    limit("lowerleg01.L", [0.0, 110.0], [-5.0, 5.0], [-3.0, 3.0]),
    limit("lowerleg01.R", [0.0, 110.0], [-5.0, 5.0], [-3.0, 3.0]),
    limit("foot.L", [-25.0, 30.0], [-10.0, 10.0], [-10.0, 10.0]),
    limit("foot.R", [-25.0, 30.0], [-10.0, 10.0], [-10.0, 10.0]),
    limit("clavicle.L", [-5.0, 5.0], [-10.0, 10.0], [-5.0, 15.0]),
    limit("clavicle.R", [-5.0, 5.0], [-10.0, 10.0], [-15.0, 5.0]),
];

/// Seeded sampler of joint rotations: each angle is normal around the middle of its range with
/// a standard deviation of a quarter of the range, clamped to the range.
#[derive(Debug)]
pub struct PoseSampler {
    rng: ChaCha8Rng,
    joints: Vec<(usize, [[f64; 2]; 3])>,
}

impl PoseSampler {
    /// A sampler over `limits` for `rig`, seeded; fails for a bone the rig lacks.
    pub fn new(rig: &Rig, limits: &[JointLimit], seed: u64) -> Result<Self> {
        let joints = limits
            .iter()
            .map(|l| {
                rig.index_of(l.bone).map(|i| (i, l.range)).ok_or_else(|| {
                    DataError::InvalidArgument {
                        name: "limits",
                        message: format!("bone {} is not in the rig", l.bone),
                    }
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            joints,
        })
    }

    /// The next pose: one local rotation per rig bone (identity for bones not sampled).
    pub fn sample(&mut self, bones: usize) -> Vec<DMat3> {
        let mut out = vec![DMat3::IDENTITY; bones];
        for &(b, range) in &self.joints {
            let mut angles = [0.0; 3];
            for (a, [lo, hi]) in angles.iter_mut().zip(range) {
                let mid = 0.5 * (lo + hi);
                let sd = 0.25 * (hi - lo);
                let x = if sd > 0.0 {
                    Normal::new(mid, sd)
                        .expect("positive sd")
                        .sample(&mut self.rng)
                } else {
                    mid
                };
                *a = x.clamp(lo, hi).to_radians();
            }
            out[b] = DMat3::from_euler(EulerRot::XYZ, angles[0], angles[1], angles[2]);
        }
        out
    }
}

impl AnnyModel {
    /// Bone transforms (rest → posed) of local rotations about the heads: forward kinematics
    /// `G_b = G_parent · (T(h_b) R_b T(−h_b))`.
    pub fn bone_transforms(&self, heads: &[DVec3], rotations: &[DMat3]) -> Vec<DAffine3> {
        let bones = self.rig().bones();
        let mut global = vec![DAffine3::IDENTITY; bones.len()];
        for (b, bone) in bones.iter().enumerate() {
            let local = DAffine3::from_translation(heads[b])
                * DAffine3::from_mat3(rotations[b])
                * DAffine3::from_translation(-heads[b]);
            global[b] = match bone.parent {
                Some(p) => global[p] * local,
                None => local,
            };
        }
        global
    }

    /// `count` poses of the identity `params`, drawn with `seed`, skinned on the body; the
    /// template is the identity at rest.
    pub fn pose_set(&self, params: &MacroParams, count: usize, seed: u64) -> Result<PoseSet> {
        let all = self.identity_positions(params)?;
        let rest = self.identity(params)?;
        let heads = self.rig().heads(&all, self)?;
        let mut sampler = PoseSampler::new(self.rig(), &MAIN_JOINT_LIMITS, seed)?;
        let body = &all[..BODY_VERTICES];
        let poses = (0..count)
            .map(|i| {
                let rot = sampler.sample(self.rig().bones().len());
                let t = self.bone_transforms(&heads, &rot);
                let p = linear_blend_skinning(body, self.weights(), &t)?;
                Ok(rest.with_positions(format!("anny seed {seed} pose {i}"), p)?)
            })
            .collect::<Result<Vec<TriMesh>>>()?;
        PoseSet::new("anny", rest, poses)
    }
}
