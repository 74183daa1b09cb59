//! Seeded joint rotations within [`JointLimit`]s, forward kinematics and skinning of the body.
//!
//! - a pose: `#B` local rotations ([`DMat3`]), each in its bone's rest frame
//!   ([`Joints::frames`]), identity for the bones not sampled
//! - forward kinematics: `G_b = G_parent · T(h_b) · F_b R_b F_bᵀ · T(−h_b)` (rest → posed)
//! - skinning: `v' = Σ_b w_b G_b v` ([`linear_blend_skinning`])
//!
//! Two distributions ([`SamplerKind`]):
//!
//! - [`SamplerKind::Main`], the training and test poses: [`MAIN_JOINT_LIMITS`], each angle drawn
//!   "rest-centred" ([`AngleDraw::RestCentredNormal`]): `a = u · s / 2` with `u ~ N(0, 1)` and
//!   `s` the range's upper bound when `u > 0`, minus its lower bound otherwise, clamped to the
//!   range; so half the draws of a one-sided joint (elbow, knee) leave it straight, and about
//!   5 % reach a bound.
//! - [`SamplerKind::Wide`], the out-of-distribution poses: [`WIDE_JOINT_LIMITS`] (each range
//!   contains the main one), each angle uniform in its range ([`AngleDraw::Uniform`]), so most
//!   joints sit far from rest and many beyond the main ranges.
//! - [`SamplerKind::Broad`], for training sets with more coverage: the wide ranges drawn
//!   rest-centred like the main ones, so most joints stay near rest and the tails reach the wide
//!   bounds (a distribution between the other two, for measuring what pose coverage buys).
//!
//! A pose depends only on the distribution, the seed and the draw index, never on the identity:
//! the same pose is the same joint angles for every body.
//!
//! [`AnnyModel::plausible_poses`] adds rejection: a draw is dropped when more than
//! [`MAX_INSIDE_TORSO`] of the default identity's forearm/hand vertices fall inside its torso
//! ([`inside_fraction`]); about 3 % of the main draws are. The wide sampler's arms reach the
//! head and the legs, so its draws must also keep the forearms and hands out of the whole body
//! but the arms ([`SamplerKind::guarded_parts`]).

use glam::{DAffine3, DMat3, EulerRot};
use npr_geom::{DVec3, TriMesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::limits::{JointLimit, MAIN_JOINT_LIMITS, WIDE_JOINT_LIMITS};
use super::macros::MacroParams;
use super::model::{AnnyModel, BODY_VERTICES};
use super::pose_stats::{BodyPart, Regions, inside_fraction};
use super::rig::{Joints, Rig};
use crate::{DataError, PoseSet, Result};
use npr_io::skinning::{SkinWeights, linear_blend_skinning};

/// Largest fraction of forearm/hand vertices inside the torso (and, for
/// [`SamplerKind::Wide`], inside the body but the arms) a plausible pose may have.
pub const MAX_INSIDE_TORSO: f64 = 0.01;

/// How a sampler draws each Euler angle within its range `[lo, hi]` (degrees, `lo ≤ 0 ≤ hi`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AngleDraw {
    /// `u · s / 2`, `u ~ N(0, 1)`, `s = hi` when `u > 0` else `−lo`, clamped to `[lo, hi]`.
    RestCentredNormal,
    /// Uniform in `[lo, hi]`.
    Uniform,
}

/// The pose distributions of the body benchmark.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SamplerKind {
    /// Training and test poses: [`MAIN_JOINT_LIMITS`], [`AngleDraw::RestCentredNormal`].
    Main,
    /// Out-of-distribution poses: [`WIDE_JOINT_LIMITS`], [`AngleDraw::Uniform`].
    Wide,
    /// Broader training poses: [`WIDE_JOINT_LIMITS`], [`AngleDraw::RestCentredNormal`].
    Broad,
}

impl SamplerKind {
    /// Every distribution, in the order of the enum.
    pub const ALL: [Self; 3] = [Self::Main, Self::Wide, Self::Broad];

    /// The distribution's name, as on the command line ([`from_name`](Self::from_name)) and
    /// at the head of its [`description`](Self::description).
    pub fn name(self) -> &'static str {
        match self {
            Self::Main => "main",
            Self::Wide => "wide",
            Self::Broad => "broad",
        }
    }

    /// The joint ranges.
    pub fn limits(self) -> &'static [JointLimit] {
        match self {
            Self::Main => &MAIN_JOINT_LIMITS,
            Self::Wide | Self::Broad => &WIDE_JOINT_LIMITS,
        }
    }

    /// How each angle is drawn.
    pub fn draw(self) -> AngleDraw {
        match self {
            Self::Main | Self::Broad => AngleDraw::RestCentredNormal,
            Self::Wide => AngleDraw::Uniform,
        }
    }

    /// The body parts a plausible pose keeps the forearms and hands out of: the torso for
    /// [`Main`](Self::Main) (the check the benchmark's training and test poses were made with);
    /// the torso and all of the body but the arms (torso, head, legs) for [`Wide`](Self::Wide)
    /// and [`Broad`](Self::Broad), whose arms reach the head and the legs.
    pub fn guarded_parts(self) -> &'static [BodyPart] {
        match self {
            Self::Main => &[BodyPart::Torso],
            Self::Wide | Self::Broad => &[BodyPart::Torso, BodyPart::AllButArms],
        }
    }

    /// One line naming the ranges and the draw (recorded in the benchmark manifests).
    pub fn description(self) -> &'static str {
        match self {
            Self::Main => "main: MAIN_JOINT_LIMITS, rest-centred normal angles",
            Self::Wide => "wide: WIDE_JOINT_LIMITS, angles uniform in their ranges",
            Self::Broad => "broad: WIDE_JOINT_LIMITS, rest-centred normal angles",
        }
    }

    /// The kind named `name` ([`name`](Self::name): `main`, `wide` or `broad`).
    pub fn from_name(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|kind| kind.name() == name)
            .ok_or_else(|| DataError::InvalidArgument {
                name: "sampler",
                message: format!("unknown pose sampler {name:?}; use main, wide or broad"),
            })
    }
}

/// Seeded sampler of poses (local joint rotations).
#[derive(Debug)]
pub struct PoseSampler {
    rng: ChaCha8Rng,
    bones: usize,
    joints: Vec<(usize, [[f64; 2]; 3])>,
    draw: AngleDraw,
}

impl PoseSampler {
    /// A sampler over `limits` for `rig`, drawing each angle by `draw`, seeded; fails for a bone
    /// the rig lacks or a range that does not contain 0.
    pub fn new(rig: &Rig, limits: &[JointLimit], draw: AngleDraw, seed: u64) -> Result<Self> {
        let joints = limits
            .iter()
            .map(|l| {
                if l.range.iter().any(|&[lo, hi]| !(lo <= 0.0 && 0.0 <= hi)) {
                    return Err(DataError::InvalidArgument {
                        name: "limits",
                        message: format!(
                            "bone {}: range {:?} excludes 0; every range must contain the rest \
                             angle 0",
                            l.bone, l.range
                        ),
                    });
                }
                rig.index_of(l.bone).map(|i| (i, l.range)).ok_or_else(|| {
                    DataError::InvalidArgument {
                        name: "limits",
                        message: format!(
                            "bone {} is not in the rig; use a bone name of rig.default.json",
                            l.bone
                        ),
                    }
                })
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            bones: rig.bones().len(),
            joints,
            draw,
        })
    }

    /// The sampler of distribution `kind`.
    pub fn of(rig: &Rig, kind: SamplerKind, seed: u64) -> Result<Self> {
        Self::new(rig, kind.limits(), kind.draw(), seed)
    }

    /// The sampler of [`SamplerKind::Main`]: [`MAIN_JOINT_LIMITS`], rest-centred.
    pub fn main(rig: &Rig, seed: u64) -> Result<Self> {
        Self::of(rig, SamplerKind::Main, seed)
    }

    /// The sampler of [`SamplerKind::Wide`]: [`WIDE_JOINT_LIMITS`], uniform.
    pub fn wide(rig: &Rig, seed: u64) -> Result<Self> {
        Self::of(rig, SamplerKind::Wide, seed)
    }

    /// The next pose as Euler angles: `#limits` rows of XYZ degrees, in the order of the
    /// limits, each inside its range.
    pub fn sample_angles(&mut self) -> Vec<[f64; 3]> {
        let (rng, draw) = (&mut self.rng, self.draw);
        self.joints
            .iter()
            .map(|&(_, range)| {
                range.map(|[lo, hi]| match draw {
                    AngleDraw::RestCentredNormal => {
                        let u: f64 = StandardNormal.sample(rng);
                        let side = if u > 0.0 { hi } else { -lo };
                        (0.5 * u * side).clamp(lo, hi)
                    }
                    AngleDraw::Uniform => rng.random_range(lo..=hi),
                })
            })
            .collect()
    }

    /// The next pose: `#B` local rotations (identity for bones not sampled), the angles of
    /// [`sample_angles`](Self::sample_angles) as XYZ Euler rotations.
    pub fn sample(&mut self) -> Vec<DMat3> {
        let mut out = vec![DMat3::IDENTITY; self.bones];
        let angles = self.sample_angles();
        for (&(b, _), [x, y, z]) in self.joints.iter().zip(angles) {
            out[b] = DMat3::from_euler(
                EulerRot::XYZ,
                x.to_radians(),
                y.to_radians(),
                z.to_radians(),
            );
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
        Ok(linear_blend_skinning(
            rest,
            weights,
            &self.transforms(rig, rotations),
        )?)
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

    /// The first `count` draws of [`PoseSampler::of`] `kind` with `seed` that keep the default
    /// identity's forearms and hands out of its body parts [`SamplerKind::guarded_parts`] (at
    /// most [`MAX_INSIDE_TORSO`] of them inside each); also returns how many were rejected.
    pub fn plausible_poses(
        &self,
        kind: SamplerKind,
        seed: u64,
        count: usize,
    ) -> Result<(Vec<Vec<DMat3>>, usize)> {
        let all = self.identity_positions(&MacroParams::default())?;
        let joints = Joints::new(self, &all)?;
        let body = &all[..BODY_VERTICES];
        let rest = self
            .body()
            .with_positions("plausibility check", body.to_vec())?;
        let regions = Regions::new(self.rig(), self.weights());
        let mut sampler = PoseSampler::of(self.rig(), kind, seed)?;
        let (mut out, mut rejected) = (Vec::with_capacity(count), 0);
        while out.len() < count {
            let rot = sampler.sample();
            let posed = rest.with_positions(
                "candidate",
                joints.pose(self.rig(), body, self.weights(), &rot)?,
            )?;
            let mut plausible = true;
            for &part in kind.guarded_parts() {
                plausible =
                    plausible && inside_fraction(&posed, &regions, part)? <= MAX_INSIDE_TORSO;
            }
            if plausible {
                out.push(rot);
            } else {
                rejected += 1;
            }
        }
        Ok((out, rejected))
    }

    /// `count` plausible poses ([`plausible_poses`](Self::plausible_poses)) of
    /// [`SamplerKind::Main`] of the identity `params`, drawn with `seed`, at full resolution.
    pub fn pose_set(&self, params: &MacroParams, count: usize, seed: u64) -> Result<PoseSet> {
        let (poses, _) = self.plausible_poses(SamplerKind::Main, seed, count)?;
        self.posed_set(&format!("anny seed {seed}"), params, &poses)
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::anny::pose_stats::{angles_within, euler_degrees, joint_angle_statistics};

    /// A rig with a root and the 19 sampled bones as its children (placements unused here),
    /// read from a `rig.default.json` written to a temporary folder.
    fn test_rig() -> Rig {
        let vertex = serde_json::json!({"strategy": "VERTEX", "vertex_index": 0});
        let mut bones = serde_json::Map::new();
        bones.insert(
            "root".into(),
            serde_json::json!({"parent": "", "head": vertex, "tail": vertex}),
        );
        for l in &MAIN_JOINT_LIMITS {
            bones.insert(
                l.bone.into(),
                serde_json::json!({"parent": "root", "head": vertex, "tail": vertex}),
            );
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rig.default.json");
        std::fs::write(&path, serde_json::Value::Object(bones).to_string()).unwrap();
        Rig::read(&path).unwrap()
    }

    #[test]
    fn seeded_and_deterministic() {
        let rig = test_rig();
        for kind in SamplerKind::ALL {
            let a = PoseSampler::of(&rig, kind, 3).unwrap().take(5);
            let b = PoseSampler::of(&rig, kind, 3).unwrap().take(5);
            let c = PoseSampler::of(&rig, kind, 4).unwrap().take(5);
            assert_eq!(a, b);
            assert_ne!(a, c);
            assert_eq!(a[0].len(), rig.bones().len());
            assert_eq!(a[0][rig.index_of("root").unwrap()], DMat3::IDENTITY);
        }
        assert_eq!(
            PoseSampler::wide(&rig, 3).unwrap().take(2),
            PoseSampler::of(&rig, SamplerKind::Wide, 3).unwrap().take(2)
        );
    }

    #[test]
    fn wide_differs_from_main_and_leaves_its_ranges() {
        let rig = test_rig();
        let main = PoseSampler::main(&rig, 9).unwrap().take(200);
        let wide = PoseSampler::wide(&rig, 9).unwrap().take(200);
        assert_ne!(main, wide);
        let m = joint_angle_statistics(&rig, &MAIN_JOINT_LIMITS, &main).unwrap();
        let w = joint_angle_statistics(&rig, &MAIN_JOINT_LIMITS, &wide).unwrap();
        assert_eq!((m.joints_outside, m.poses_outside), (0.0, 0.0));
        assert!(w.mean > 2.0 * m.mean, "{} vs {}", w.mean, m.mean);
        assert!(w.joints_outside > 0.5 && w.poses_outside == 1.0, "{w:?}");
        let w_in_wide = joint_angle_statistics(&rig, &WIDE_JOINT_LIMITS, &wide).unwrap();
        assert_eq!(w_in_wide.joints_outside, 0.0);
        // Uniform draws spread over the range: about half of the elbow draws flex beyond 60°.
        let elbow = rig.index_of("lowerarm01.L").unwrap();
        let bent = wide
            .iter()
            .filter(|p| euler_degrees(p[elbow])[0] < -60.0)
            .count();
        assert!((70..130).contains(&bent), "{bent}");
    }

    #[test]
    fn broad_reaches_the_wide_ranges_but_stays_near_rest() {
        let rig = test_rig();
        let (main, broad, wide) = (
            PoseSampler::main(&rig, 9).unwrap().take(400),
            PoseSampler::of(&rig, SamplerKind::Broad, 9)
                .unwrap()
                .take(400),
            PoseSampler::wide(&rig, 9).unwrap().take(400),
        );
        let stats = |poses| joint_angle_statistics(&rig, &MAIN_JOINT_LIMITS, poses).unwrap();
        let (m, b, w) = (stats(&main), stats(&broad), stats(&wide));
        assert!(m.mean < b.mean && b.mean < w.mean, "{m:?} {b:?} {w:?}");
        assert!(b.joints_outside > 0.0, "{b:?}");
        let wide_stats = joint_angle_statistics(&rig, &WIDE_JOINT_LIMITS, &broad).unwrap();
        assert_eq!(wide_stats.joints_outside, 0.0);
        // Rest-centred: half the elbow draws stay straight; the tail still flexes beyond the
        // main range's 100°.
        let elbow = rig.index_of("lowerarm01.L").unwrap();
        let flexion = |p: &Vec<DMat3>| euler_degrees(p[elbow])[0];
        let straight = broad.iter().filter(|p| flexion(p).abs() < 1e-6).count();
        let beyond = broad.iter().filter(|p| flexion(p) < -100.0).count();
        assert!((160..240).contains(&straight), "{straight}");
        assert!(beyond > 0, "no elbow beyond the main range in 400 draws");
    }

    #[test]
    fn samplers_are_found_by_name() {
        for kind in SamplerKind::ALL {
            assert_eq!(SamplerKind::from_name(kind.name()).unwrap(), kind);
            assert!(
                kind.description()
                    .starts_with(&format!("{}: ", kind.name()))
            );
        }
        let err = SamplerKind::from_name("uniform").unwrap_err().to_string();
        assert!(err.contains("use main, wide or broad"), "{err}");
    }

    #[test]
    fn refuses_bad_limits() {
        let rig = test_rig();
        let mut limits = WIDE_JOINT_LIMITS;
        limits[0].range[1] = [5.0, 10.0];
        let err = PoseSampler::new(&rig, &limits, AngleDraw::Uniform, 0).unwrap_err();
        assert!(err.to_string().contains("spine05"), "{err}");
        limits[0] = JointLimit {
            bone: "tail01",
            range: [[0.0; 2]; 3],
        };
        let err = PoseSampler::new(&rig, &limits, AngleDraw::Uniform, 0).unwrap_err();
        assert!(
            err.to_string().contains("tail01 is not in the rig"),
            "{err}"
        );
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        /// Every angle lies in its range, for every sampler and any seed, both as drawn and as
        /// recovered from the rotation matrices.
        #[test]
        fn every_angle_inside_its_range(seed in any::<u64>(), which in 0..SamplerKind::ALL.len()) {
            let rig = test_rig();
            let kind = SamplerKind::ALL[which];
            let mut sampler = PoseSampler::of(&rig, kind, seed).unwrap();
            for _ in 0..4 {
                for (angles, limit) in sampler.sample_angles().into_iter().zip(kind.limits()) {
                    prop_assert!(angles_within(angles, &limit.range), "{}: {angles:?}", limit.bone);
                }
            }
            let poses = sampler.take(4);
            let s = joint_angle_statistics(&rig, kind.limits(), &poses).unwrap();
            prop_assert_eq!(s.joints_outside, 0.0);
        }
    }
}
