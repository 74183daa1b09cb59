//! Skins: joints, inverse bind matrices and per-vertex joint influences.

use glam::DMat4;
use gltf::Semantic;
use gltf::accessor::Dimensions;

use super::Ctx;
use super::accessor::{read_f64, read_u32};
use npr_geom::Result;

/// A skin: the joint nodes and their inverse bind matrices (identity when the file has none).
#[derive(Debug)]
pub(super) struct Skin {
    joints: Vec<usize>,
    inverse_bind: Vec<DMat4>,
}

impl Skin {
    /// Number of joints.
    pub(super) fn joint_count(&self) -> usize {
        self.joints.len()
    }

    /// `globalTransform(joint) · inverseBindMatrix` per joint, given the world matrix of every node.
    pub(super) fn joint_matrices(&self, world: &[DMat4]) -> Vec<DMat4> {
        self.joints
            .iter()
            .zip(&self.inverse_bind)
            .map(|(&node, ibm)| world[node] * *ibm)
            .collect()
    }
}

/// Reads every skin of the document.
pub(super) fn load_skins(
    ctx: Ctx<'_>,
    document: &gltf::Document,
    buffers: &[Vec<u8>],
) -> Result<Vec<Skin>> {
    document
        .skins()
        .map(|skin| {
            let joints: Vec<usize> = skin.joints().map(|node| node.index()).collect();
            let element = format!("skin {} inverseBindMatrices", skin.index());
            let inverse_bind = match skin.inverse_bind_matrices() {
                None => vec![DMat4::IDENTITY; joints.len()],
                Some(accessor) => {
                    let values = read_f64(ctx, buffers, &accessor, &element, Dimensions::Mat4)?;
                    if values.len() / 16 < joints.len() {
                        return Err(ctx.err(
                            element,
                            format!(
                                "{} matrices for {} joints; the skin needs one inverse bind matrix per joint",
                                values.len() / 16,
                                joints.len()
                            ),
                        ));
                    }
                    values
                        .chunks_exact(16)
                        .take(joints.len())
                        .map(DMat4::from_cols_slice)
                        .collect()
                }
            };
            Ok(Skin { joints, inverse_bind })
        })
        .collect()
}

/// The joint influences of one primitive: vertex `v` is moved by `(joint, weight)` pairs
/// `pairs[ranges[v].0 .. ranges[v].0 + ranges[v].1]`, where `joint` indexes the skin's joint list.
#[derive(Debug, Default)]
pub(super) struct Influences {
    pub(super) pairs: Vec<(u32, f64)>,
    pub(super) ranges: Vec<(usize, usize)>,
}

/// Reads `JOINTS_n`/`WEIGHTS_n` for n = 0, 1, … of a primitive, drops zero weights and
/// renormalizes the rest to sum 1 (quantized weights rarely sum to exactly 1).
pub(super) fn read_influences(
    ctx: Ctx<'_>,
    buffers: &[Vec<u8>],
    primitive: &gltf::Primitive<'_>,
    element: &str,
    vertex_count: usize,
    joint_count: usize,
) -> Result<Influences> {
    let mut sets = Vec::new();
    for set in 0u32.. {
        let joints_element = format!("{element} attribute JOINTS_{set}");
        let weights_element = format!("{element} attribute WEIGHTS_{set}");
        let (joints, weights) = match (
            primitive.get(&Semantic::Joints(set)),
            primitive.get(&Semantic::Weights(set)),
        ) {
            (None, None) if set > 0 => break,
            (Some(j), Some(w)) => (j, w),
            (None, _) => {
                return Err(ctx.err(
                    joints_element,
                    "the primitive belongs to a skinned node but has no JOINTS attribute for this weight set; \
                     export the mesh with its skin weights",
                ));
            }
            (Some(_), None) => {
                return Err(ctx.err(
                    weights_element,
                    "the primitive has joint indices but no matching weights; export the mesh with its skin weights",
                ));
            }
        };
        let joints = read_u32(ctx, buffers, &joints, &joints_element, Dimensions::Vec4)?;
        let weights = read_f64(ctx, buffers, &weights, &weights_element, Dimensions::Vec4)?;
        for (name, len) in [
            (&joints_element, joints.len()),
            (&weights_element, weights.len()),
        ] {
            if len != 4 * vertex_count {
                return Err(ctx.err(
                    name.as_str(),
                    format!(
                        "{} elements for {vertex_count} vertices; every attribute needs one element per vertex",
                        len / 4
                    ),
                ));
            }
        }
        sets.push((joints_element, joints, weights));
    }

    let mut influences = Influences::default();
    for v in 0..vertex_count {
        let start = influences.pairs.len();
        for (joints_element, joints, weights) in &sets {
            for k in 4 * v..4 * v + 4 {
                let (joint, weight) = (joints[k], weights[k]);
                if weight < 0.0 {
                    return Err(ctx.err(
                        joints_element.replace("JOINTS", "WEIGHTS"),
                        format!("vertex {v} has the negative weight {weight}; skin weights must be non-negative"),
                    ));
                }
                if weight == 0.0 {
                    // Exporters pad unused slots with joint 0 or garbage; a zero weight never counts.
                    continue;
                }
                if joint as usize >= joint_count {
                    return Err(ctx.err(
                        joints_element.as_str(),
                        format!(
                            "vertex {v} refers to joint {joint} but the skin has {joint_count} joints; the skin and mesh do not match"
                        ),
                    ));
                }
                influences.pairs.push((joint, weight));
            }
        }
        let pairs = &mut influences.pairs[start..];
        let sum: f64 = pairs.iter().map(|&(_, w)| w).sum();
        if sum <= 0.0 {
            return Err(ctx.err(
                format!("{element} attribute WEIGHTS_0"),
                format!("vertex {v} has no positive weight; every skinned vertex needs weights summing to 1"),
            ));
        }
        for (_, w) in pairs.iter_mut() {
            *w /= sum;
        }
        influences
            .ranges
            .push((start, influences.pairs.len() - start));
    }
    Ok(influences)
}
