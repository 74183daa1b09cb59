//! Plausibility statistics of posed bodies.
//!
//! - edge-length distortion (linear blend skinning's "candy wrapper" collapse): for every edge
//!   `e` of the face list, `|ℓ_posed(e) / ℓ_rest(e) − 1|`
//! - limbs through the body: the fraction of forearm and hand vertices that lie inside a body
//!   part ([`BodyPart`]: the torso, or all of the body but the arms), by the sign of
//!   `(p − q) · n_q` with `q` the nearest posed vertex of the part and `n_q` its area-weighted
//!   vertex normal (outward). Regions come from the dominant skinning bone of each vertex
//!   ([`Regions`]). The test needs a part whose surface is nearly closed around the limb: for an
//!   open patch such as the head and neck alone, the rim's normals point away from most of
//!   space, and a hand below the neck would count as inside it. A second, conservative proxy
//!   for the torso: the fraction inside a capsule around
//!   the torso axis (a polyline through the posed centroids of the spine bones' vertices),
//!   whose radius is the 10th percentile of the rest torso vertices' distances to that axis,
//!   so the capsule lies inside the torso.
//! - joint angles ([`joint_angle_statistics`]): how far the local rotations of a pose sampler
//!   turn each joint (the rotation angle), and how often their XYZ Euler angles leave reference
//!   ranges (e.g. how far the wide sampler leaves [`super::MAIN_JOINT_LIMITS`])
//!
//! Shapes: `rest`, `posed`: `#V by 3` over one face list `F  #F by 3`; a pose's rotations:
//! `#B` local rotations, one per bone of the rig.

use glam::{DMat3, EulerRot};
use npr_geom::ops::unique_edges;
use npr_geom::sampling::KnnIndex;
use npr_geom::{DVec3, TriMesh};

use super::limits::JointLimit;
use super::rig::Rig;
use crate::{DataError, Result};
use npr_io::skinning::SkinWeights;

/// Bones whose vertices form the torso.
pub const TORSO_BONES: [&str; 10] = [
    "root", "spine01", "spine02", "spine03", "spine04", "spine05", "pelvis.L", "pelvis.R",
    "breast.L", "breast.R",
];

/// Bone name prefixes whose vertices are forearm or hand.
pub const FOREARM_HAND_PREFIXES: [&str; 4] = ["lowerarm", "wrist", "metacarpal", "finger"];

/// Bones whose subtrees (the bone and its descendants) form the arms, shoulders to fingers.
pub const ARM_ROOTS: [&str; 2] = ["clavicle.L", "clavicle.R"];

/// A body part the forearms and hands are checked against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyPart {
    /// Dominant bone in [`TORSO_BONES`].
    Torso,
    /// Dominant bone outside the subtrees of [`ARM_ROOTS`]: torso, head and neck, legs (a
    /// surface closed but for the two shoulder openings).
    AllButArms,
}

/// Body-part and forearm/hand vertex subsets of a mesh.
#[derive(Clone, Debug)]
pub struct Regions {
    /// Vertices whose dominant bone is a torso bone.
    pub torso: Vec<u32>,
    /// Vertices of [`BodyPart::AllButArms`].
    pub all_but_arms: Vec<u32>,
    /// Vertices whose dominant bone is a forearm, wrist, metacarpal or finger bone.
    pub forearm_hand: Vec<u32>,
    /// Vertices of each spine bone ([`AXIS_BONES`], pelvis first) whose centroids make the
    /// torso axis.
    pub axis: Vec<Vec<u32>>,
}

/// Bones whose vertex centroids make the torso axis, bottom to top.
pub const AXIS_BONES: [&str; 5] = ["spine05", "spine04", "spine03", "spine02", "spine01"];

/// The torso capsule of one mesh.
#[derive(Clone, Debug, PartialEq)]
pub struct Capsule {
    /// Axis polyline, bottom to top.
    pub axis: Vec<DVec3>,
    /// Radius.
    pub radius: f64,
}

fn segment_distance(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(f64::MIN_POSITIVE)).clamp(0.0, 1.0);
    p.distance(a + t * ab)
}

impl Capsule {
    /// Distance of `p` to the axis.
    pub fn axis_distance(&self, p: DVec3) -> f64 {
        self.axis
            .windows(2)
            .map(|s| segment_distance(p, s[0], s[1]))
            .fold(f64::INFINITY, f64::min)
    }
}

impl Regions {
    /// The axis of `mesh` (posed or rest): centroids of [`Regions::axis`].
    pub fn axis_points(&self, mesh: &TriMesh) -> Vec<DVec3> {
        let p = mesh.positions();
        self.axis
            .iter()
            .map(|g| g.iter().map(|&v| p[v as usize]).sum::<DVec3>() / g.len().max(1) as f64)
            .collect()
    }

    /// The capsule of `rest`: its axis and the 10th percentile of the torso vertices'
    /// distances to it.
    pub fn rest_capsule(&self, rest: &TriMesh) -> Capsule {
        let mut c = Capsule {
            axis: self.axis_points(rest),
            radius: 0.0,
        };
        let mut d: Vec<f64> = self
            .torso
            .iter()
            .map(|&v| c.axis_distance(rest.positions()[v as usize]))
            .collect();
        d.sort_by(f64::total_cmp);
        c.radius = d.get(d.len() / 10).copied().unwrap_or(0.0);
        c
    }

    /// Fraction of the forearm/hand vertices of `posed` inside the capsule of radius `radius`
    /// around the posed axis.
    pub fn inside_capsule_fraction(&self, posed: &TriMesh, radius: f64) -> f64 {
        let c = Capsule {
            axis: self.axis_points(posed),
            radius,
        };
        let p = posed.positions();
        let inside = self
            .forearm_hand
            .iter()
            .filter(|&&v| c.axis_distance(p[v as usize]) < c.radius)
            .count();
        inside as f64 / self.forearm_hand.len().max(1) as f64
    }
}

/// For each bone of `rig`: whether it is one of `roots` or descends from one.
fn in_subtrees(rig: &Rig, roots: &[&str]) -> Vec<bool> {
    let mut inside: Vec<bool> = Vec::with_capacity(rig.bones().len());
    for bone in rig.bones() {
        // Parents come before children, so a parent's flag is already known.
        let below = bone.parent.is_some_and(|p| inside[p]);
        inside.push(below || roots.contains(&bone.name.as_str()));
    }
    inside
}

impl Regions {
    /// Regions from the dominant bone of each vertex of `weights` (`#V by #B`).
    pub fn new(rig: &Rig, weights: &SkinWeights) -> Self {
        let bones = rig.bones();
        let arm_bones = in_subtrees(rig, &ARM_ROOTS);
        let (mut torso, mut forearm_hand) = (Vec::new(), Vec::new());
        let mut all_but_arms = Vec::new();
        let mut axis = vec![Vec::new(); AXIS_BONES.len()];
        for v in 0..weights.vertex_count() {
            let Some(&(b, _)) = weights.row(v).iter().max_by(|a, b| a.1.total_cmp(&b.1)) else {
                continue;
            };
            let name = bones[b as usize].name.as_str();
            if let Some(k) = AXIS_BONES.iter().position(|&a| a == name) {
                axis[k].push(v as u32);
            }
            if TORSO_BONES.contains(&name) {
                torso.push(v as u32);
            } else if FOREARM_HAND_PREFIXES.iter().any(|p| name.starts_with(p)) {
                forearm_hand.push(v as u32);
            }
            if !arm_bones[b as usize] {
                all_but_arms.push(v as u32);
            }
        }
        Self {
            torso,
            all_but_arms,
            forearm_hand,
            axis,
        }
    }

    /// The vertices of `part`.
    pub fn part(&self, part: BodyPart) -> &[u32] {
        match part {
            BodyPart::Torso => &self.torso,
            BodyPart::AllButArms => &self.all_but_arms,
        }
    }
}

/// Area-weighted outward vertex normals of `mesh` (`#V by 3`, unit or zero).
pub fn vertex_normals(mesh: &TriMesh) -> Vec<DVec3> {
    let p = mesh.positions();
    let mut n = vec![DVec3::ZERO; p.len()];
    for t in mesh.faces() {
        let [a, b, c] = t.map(|i| p[i as usize]);
        let fn_ = (b - a).cross(c - a);
        for &i in t {
            n[i as usize] += fn_;
        }
    }
    n.into_iter().map(|x| x.normalize_or_zero()).collect()
}

/// Relative edge-length changes of one pose.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EdgeDistortion {
    /// Largest `|ℓ'/ℓ − 1|`.
    pub max: f64,
    /// Mean `|ℓ'/ℓ − 1|` over the edges.
    pub mean: f64,
    /// Fraction of edges with `|ℓ'/ℓ − 1| > 0.25`.
    pub above_quarter: f64,
    /// Fraction of edges with `|ℓ'/ℓ − 1| > 1` (stretched to more than twice their length).
    pub above_one: f64,
}

/// Edge-length distortion of `posed` relative to `rest`; fails when the vertex counts differ.
pub fn edge_distortion(rest: &TriMesh, posed: &TriMesh) -> Result<EdgeDistortion> {
    rest.check_same_connectivity(posed)?;
    let (r, p) = (rest.positions(), posed.positions());
    let edges = unique_edges(rest.faces());
    let mut out = EdgeDistortion::default();
    let (mut above, mut above_one) = (0usize, 0usize);
    for [a, b] in &edges {
        let (a, b) = (*a as usize, *b as usize);
        let l0 = r[a].distance(r[b]);
        if l0 <= 0.0 {
            continue;
        }
        let d = (p[a].distance(p[b]) / l0 - 1.0).abs();
        out.max = out.max.max(d);
        out.mean += d;
        above += usize::from(d > 0.25);
        above_one += usize::from(d > 1.0);
    }
    out.mean /= edges.len().max(1) as f64;
    out.above_quarter = above as f64 / edges.len().max(1) as f64;
    out.above_one = above_one as f64 / edges.len().max(1) as f64;
    Ok(out)
}

/// Fraction of `regions.forearm_hand` vertices of `posed` inside body part `part` (see the
/// module documentation); fails when either region is empty (weights of another rig).
pub fn inside_fraction(posed: &TriMesh, regions: &Regions, part: BodyPart) -> Result<f64> {
    let body = regions.part(part);
    if body.is_empty() || regions.forearm_hand.is_empty() {
        return Err(DataError::InvalidArgument {
            name: "regions",
            message: format!(
                "the {part:?} or the forearm/hand region is empty; build the regions from the \
                 weights of the default MPFB2 rig"
            ),
        });
    }
    let p = posed.positions();
    let normals = vertex_normals(posed);
    let part_points: Vec<DVec3> = body.iter().map(|&v| p[v as usize]).collect();
    let limb: Vec<DVec3> = regions
        .forearm_hand
        .iter()
        .map(|&v| p[v as usize])
        .collect();
    let nearest = KnnIndex::new(&part_points)?.query(&limb, 1)?;
    let inside = limb
        .iter()
        .enumerate()
        .filter(|&(i, &x)| {
            let q = nearest.of(i)[0] as usize;
            (x - part_points[q]).dot(normals[body[q] as usize]) < 0.0
        })
        .count();
    Ok(inside as f64 / limb.len() as f64)
}

/// Summary of [`edge_distortion`] and [`inside_fraction`] over many poses.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PoseStatistics {
    /// Poses measured.
    pub poses: usize,
    /// Largest relative edge change over all poses.
    pub edge_max: f64,
    /// Mean over poses of the mean relative edge change.
    pub edge_mean: f64,
    /// Mean over poses of the fraction of edges changed by more than 25 %.
    pub edge_above_quarter: f64,
    /// Mean over poses of the fraction of edges stretched to more than twice their length.
    pub edge_above_one: f64,
    /// Mean over poses of the fraction of forearm/hand vertices inside the torso.
    pub inside_mean: f64,
    /// Largest such fraction.
    pub inside_max: f64,
    /// Fraction of poses with more than 1 % of their forearm/hand vertices inside the torso.
    pub poses_penetrating: f64,
    /// Radius of the torso capsule (rest mesh units).
    pub capsule_radius: f64,
    /// Mean over poses of the fraction of forearm/hand vertices inside the torso capsule.
    pub capsule_mean: f64,
    /// Fraction of poses with any forearm/hand vertex inside the torso capsule.
    pub poses_in_capsule: f64,
    /// Largest fraction of forearm/hand vertices inside [`BodyPart::AllButArms`] (torso, head,
    /// legs).
    pub body_inside_max: f64,
    /// Fraction of poses with more than 1 % of their forearm/hand vertices inside
    /// [`BodyPart::AllButArms`].
    pub poses_penetrating_body: f64,
}

/// Statistics of `poses` (each over `rest`'s face list).
pub fn pose_statistics(
    rest: &TriMesh,
    poses: &[TriMesh],
    regions: &Regions,
) -> Result<PoseStatistics> {
    let mut s = PoseStatistics {
        poses: poses.len(),
        ..PoseStatistics::default()
    };
    let mut penetrating = 0usize;
    let mut in_capsule = 0usize;
    let mut penetrating_body = 0usize;
    s.capsule_radius = regions.rest_capsule(rest).radius;
    for pose in poses {
        let c = regions.inside_capsule_fraction(pose, s.capsule_radius);
        s.capsule_mean += c;
        in_capsule += usize::from(c > 0.0);
        let e = edge_distortion(rest, pose)?;
        s.edge_max = s.edge_max.max(e.max);
        s.edge_mean += e.mean;
        s.edge_above_quarter += e.above_quarter;
        s.edge_above_one += e.above_one;
        let f = inside_fraction(pose, regions, BodyPart::Torso)?;
        s.inside_mean += f;
        s.inside_max = s.inside_max.max(f);
        penetrating += usize::from(f > 0.01);
        let body = inside_fraction(pose, regions, BodyPart::AllButArms)?;
        s.body_inside_max = s.body_inside_max.max(body);
        penetrating_body += usize::from(body > 0.01);
    }
    let n = poses.len().max(1) as f64;
    s.edge_mean /= n;
    s.edge_above_quarter /= n;
    s.edge_above_one /= n;
    s.inside_mean /= n;
    s.poses_penetrating = penetrating as f64 / n;
    s.capsule_mean /= n;
    s.poses_in_capsule = in_capsule as f64 / n;
    s.poses_penetrating_body = penetrating_body as f64 / n;
    Ok(s)
}

/// Angles at or within this many degrees of a range's bound count as inside it (the XYZ
/// Euler angles recovered from a rotation matrix carry rounding errors of about 1e-13°).
pub const ANGLE_TOLERANCE_DEG: f64 = 1e-9;

/// Rotation angles of the joints of sampled poses, against reference ranges.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct JointAngleStatistics {
    /// Poses measured.
    pub poses: usize,
    /// Mean over poses and reference joints of the joint's rotation angle, degrees.
    pub mean: f64,
    /// Largest rotation angle of a reference joint, degrees.
    pub max: f64,
    /// Per reference joint, in the order given: bone name, mean and largest rotation angle,
    /// degrees.
    pub per_joint: Vec<(&'static str, f64, f64)>,
    /// Fraction of the joint rotations with an XYZ Euler angle outside the reference range.
    pub joints_outside: f64,
    /// Fraction of poses with at least one joint outside its reference range.
    pub poses_outside: f64,
}

/// The XYZ Euler angles of `rotation`, degrees (`y` in `[−90°, 90°]`; unique for the ranges of
/// [`super::MAIN_JOINT_LIMITS`] and [`super::WIDE_JOINT_LIMITS`], whose `y` stays within 60°).
pub fn euler_degrees(rotation: DMat3) -> [f64; 3] {
    let (x, y, z) = rotation.to_euler(EulerRot::XYZ);
    [x.to_degrees(), y.to_degrees(), z.to_degrees()]
}

/// Whether the XYZ Euler angles `angles` (degrees) lie in `range` (± [`ANGLE_TOLERANCE_DEG`]).
pub fn angles_within(angles: [f64; 3], range: &[[f64; 2]; 3]) -> bool {
    angles
        .iter()
        .zip(range)
        .all(|(a, [lo, hi])| lo - ANGLE_TOLERANCE_DEG <= *a && *a <= hi + ANGLE_TOLERANCE_DEG)
}

/// Statistics of the local rotations `poses` (each `#B`, one per bone of `rig`) over the joints
/// of `reference`; fails when a reference bone is not in the rig or a pose has the wrong
/// length.
pub fn joint_angle_statistics(
    rig: &Rig,
    reference: &[JointLimit],
    poses: &[Vec<DMat3>],
) -> Result<JointAngleStatistics> {
    let bones = reference
        .iter()
        .map(|l| {
            rig.index_of(l.bone)
                .ok_or_else(|| DataError::InvalidArgument {
                    name: "reference",
                    message: format!(
                        "bone {} is not in the rig; use a bone name of rig.default.json",
                        l.bone
                    ),
                })
        })
        .collect::<Result<Vec<usize>>>()?;
    let mut s = JointAngleStatistics {
        poses: poses.len(),
        per_joint: reference.iter().map(|l| (l.bone, 0.0, 0.0)).collect(),
        ..JointAngleStatistics::default()
    };
    let (mut joints_outside, mut poses_outside) = (0usize, 0usize);
    for (i, pose) in poses.iter().enumerate() {
        if pose.len() != rig.bones().len() {
            return Err(DataError::InvalidArgument {
                name: "poses",
                message: format!(
                    "pose {i} has {} rotations, the rig has {} bones; pass poses sampled for \
                     this rig",
                    pose.len(),
                    rig.bones().len()
                ),
            });
        }
        let mut outside = 0usize;
        for ((&b, limit), joint) in bones.iter().zip(reference).zip(&mut s.per_joint) {
            let r = pose[b];
            let angle = ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) / 2.0)
                .clamp(-1.0, 1.0)
                .acos()
                .to_degrees();
            joint.1 += angle;
            joint.2 = f64::max(joint.2, angle);
            outside += usize::from(!angles_within(euler_degrees(r), &limit.range));
        }
        joints_outside += outside;
        poses_outside += usize::from(outside > 0);
    }
    let n = poses.len().max(1) as f64;
    for joint in &mut s.per_joint {
        s.mean += joint.1;
        s.max = s.max.max(joint.2);
        joint.1 /= n;
    }
    s.mean /= n * reference.len().max(1) as f64;
    s.joints_outside = joints_outside as f64 / (n * reference.len().max(1) as f64);
    s.poses_outside = poses_outside as f64 / n;
    Ok(s)
}
