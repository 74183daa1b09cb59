//! Seeded joint rotations within [`JointLimit`]s, forward kinematics and skinning of the body.
//!
//! - a pose: `#B` local rotations ([`DMat3`]), each in its bone's rest frame
//!   ([`Joints::frames`]), identity for the bones not sampled
//! - forward kinematics: `G_b = G_parent · T(h_b) · F_b R_b F_bᵀ · T(−h_b)` (rest → posed)
//! - skinning: `v' = Σ_b w_b G_b v` ([`linear_blend_skinning`])
//!
//! Each angle is drawn "rest-centred": `a = u · s / 2` with `u ~ N(0, 1)` and `s` the range's
//! upper bound when `u > 0`, minus its lower bound otherwise, clamped to the range; so half the
//! draws of a one-sided joint (elbow, knee) leave it straight, and about 5 % reach a bound.
//! A pose depends only on the seed and the draw index, never on the identity: the same pose is
//! the same joint angles for every body.
//!
//! [`AnnyModel::plausible_poses`] adds rejection: a draw is dropped when more than
//! [`MAX_INSIDE_TORSO`] of the default identity's forearm/hand vertices fall inside its torso
//! ([`inside_torso_fraction`]); about 3 % of the draws of [`MAIN_JOINT_LIMITS`] are.

use glam::{DAffine3, DMat3, EulerRot};
use npr_geom::{DVec3, TriMesh};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::limits::{JointLimit, MAIN_JOINT_LIMITS};
use super::macros::MacroParams;
use super::model::{AnnyModel, BODY_VERTICES};
use super::pose_stats::{Regions, inside_torso_fraction};
use super::rig::{Joints, Rig};
use crate::skinning::{SkinWeights, linear_blend_skinning};
use crate::{DataError, PoseSet, Result};

/// Largest fraction of forearm/hand vertices inside the torso a plausible pose may have.
pub const MAX_INSIDE_TORSO: f64 = 0.01;

/// Seeded sampler of poses (local joint rotations).
#[derive(Debug)]
pub struct PoseSampler {
    rng: ChaCha8Rng,
    bones: usize,
    joints: Vec<(usize, [[f64; 2]; 3])>,
}

impl PoseSampler {
    /// A sampler over `limits` for `rig`, seeded; fails for a bone the rig lacks or a range that
    /// does not contain 0.
    pub fn new(rig: &Rig, limits: &[JointLimit], seed: u64) -> Result<Self> {
        let joints = limits
            .iter()
            .map(|l| {
                if l.range.iter().any(|&[lo, hi]| !(lo <= 0.0 && 0.0 <= hi)) {
                    return Err(DataError::InvalidArgument {
                        name: "limits",
                        message: format!("bone {}: range {:?} excludes 0", l.bone, l.range),
                    });
                }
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
            bones: rig.bones().len(),
            joints,
        })
    }

    /// The sampler over [`MAIN_JOINT_LIMITS`].
    pub fn main(rig: &Rig, seed: u64) -> Result<Self> {
        Self::new(rig, &MAIN_JOINT_LIMITS, seed)
    }

    /// The next pose: `#B` local rotations (identity for bones not sampled).
    pub fn sample(&mut self) -> Vec<DMat3> {
        let mut out = vec![DMat3::IDENTITY; self.bones];
        for &(b, range) in &self.joints {
            let mut angles = [0.0; 3];
            for (a, [lo, hi]) in angles.iter_mut().zip(range) {
                let u: f64 = StandardNormal.sample(&mut self.rng);
                let side = if u > 0.0 { hi } else { -lo };
                *a = (0.5 * u * side).clamp(lo, hi).to_radians();
            }
            out[b] = DMat3::from_euler(EulerRot::XYZ, angles[0], angles[1], angles[2]);
        }
        out
    }

    /// The next `count` poses.
    pub fn take(&mut self, count: usize) -> Vec<Vec<DMat3>> {
        (0..count).map(|_| self.sample()).collect()
    }
}

impl Joints {
    /// Bone transforms (rest → posed) of the local rotations `rotations` (`#B`).
    pub fn transforms(&self, rig: &Rig, rotations: &[DMat3]) -> Vec<DAffine3> {
        let bones = rig.bones();
        let mut global = vec![DAffine3::IDENTITY; bones.len()];
        for (b, bone) in bones.iter().enumerate() {
            let f = self.frames[b];
            let r = f * rotations[b] * f.transpose();
            let h = self.heads[b];
            let local = DAffine3::from_translation(h)
                * DAffine3::from_mat3(r)
                * DAffine3::from_translation(-h);
            global[b] = match bone.parent {
                Some(p) => global[p] * local,
                None => local,
            };
        }
        global
    }

    /// `rest` (`#V by 3`, weighted by `weights`) posed by `rotations`.
    pub fn pose(
        &self,
        rig: &Rig,
        rest: &[DVec3],
        weights: &SkinWeights,
        rotations: &[DMat3],
    ) -> Result<Vec<DVec3>> {
        linear_blend_skinning(rest, weights, &self.transforms(rig, rotations))
    }
}

impl AnnyModel {
    /// The joints of identity `params` (heads and frames from its shaped base mesh).
    pub fn joints(&self, params: &MacroParams) -> Result<Joints> {
        Joints::new(self, &self.identity_positions(params)?)
    }

    /// The full-resolution body of `params` in each of `poses`; the template is the identity
    /// at rest. `V  13380 by 3` per mesh, the face list of [`body`](Self::body).
    pub fn posed_set(
        &self,
        name: &str,
        params: &MacroParams,
        poses: &[Vec<DMat3>],
    ) -> Result<PoseSet> {
        let all = self.identity_positions(params)?;
        let joints = Joints::new(self, &all)?;
        let body = &all[..BODY_VERTICES];
        let rest = self
            .body()
            .with_positions(format!("{name} rest"), body.to_vec())?;
        let meshes = poses
            .iter()
            .enumerate()
            .map(|(i, rot)| {
                let p = joints.pose(self.rig(), body, self.weights(), rot)?;
                Ok(rest.with_positions(format!("{name} pose {i}"), p)?)
            })
            .collect::<Result<Vec<TriMesh>>>()?;
        PoseSet::new(name, rest, meshes)
    }

    /// The first `count` draws of [`PoseSampler::main`] with `seed` that keep the default
    /// identity's forearms and hands out of its torso; also returns how many were rejected.
    pub fn plausible_poses(&self, seed: u64, count: usize) -> Result<(Vec<Vec<DMat3>>, usize)> {
        let all = self.identity_positions(&MacroParams::default())?;
        let joints = Joints::new(self, &all)?;
        let body = &all[..BODY_VERTICES];
        let rest = self
            .body()
            .with_positions("plausibility check", body.to_vec())?;
        let regions = Regions::new(self.rig(), self.weights());
        let mut sampler = PoseSampler::main(self.rig(), seed)?;
        let (mut out, mut rejected) = (Vec::with_capacity(count), 0);
        while out.len() < count {
            let rot = sampler.sample();
            let posed = rest.with_positions(
                "candidate",
                joints.pose(self.rig(), body, self.weights(), &rot)?,
            )?;
            if inside_torso_fraction(&posed, &regions)? > MAX_INSIDE_TORSO {
                rejected += 1;
            } else {
                out.push(rot);
            }
        }
        Ok((out, rejected))
    }

    /// `count` plausible poses ([`plausible_poses`](Self::plausible_poses)) of the identity
    /// `params`, drawn with `seed`, at full resolution.
    pub fn pose_set(&self, params: &MacroParams, count: usize, seed: u64) -> Result<PoseSet> {
        let (poses, _) = self.plausible_poses(seed, count)?;
        self.posed_set(&format!("anny seed {seed}"), params, &poses)
    }
}
