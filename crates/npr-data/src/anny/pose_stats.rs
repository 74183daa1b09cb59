//! Plausibility statistics of posed bodies.
//!
//! - edge-length distortion (linear blend skinning's "candy wrapper" collapse): for every edge
//!   `e` of the face list, `|ℓ_posed(e) / ℓ_rest(e) − 1|`
//! - limbs through the torso: the fraction of forearm and hand vertices that lie inside the
//!   torso, by the sign of `(p − q) · n_q` with `q` the nearest posed torso vertex and `n_q` its
//!   area-weighted vertex normal (outward). Regions come from the dominant skinning bone of each
//!   vertex ([`Regions`]). A second, conservative proxy: the fraction inside a capsule around
//!   the torso axis (a polyline through the posed centroids of the spine bones' vertices),
//!   whose radius is the 10th percentile of the rest torso vertices' distances to that axis,
//!   so the capsule lies inside the torso.
//!
//! Shapes: `rest`, `posed`: `#V by 3` over one face list `F  #F by 3`.

use npr_geom::ops::unique_edges;
use npr_geom::sampling::KnnIndex;
use npr_geom::{DVec3, TriMesh};

use super::rig::Rig;
use crate::skinning::SkinWeights;
use crate::{DataError, Result};

/// Bones whose vertices form the torso.
pub const TORSO_BONES: [&str; 10] = [
    "root", "spine01", "spine02", "spine03", "spine04", "spine05", "pelvis.L", "pelvis.R",
    "breast.L", "breast.R",
];

/// Bone name prefixes whose vertices are forearm or hand.
pub const FOREARM_HAND_PREFIXES: [&str; 4] = ["lowerarm", "wrist", "metacarpal", "finger"];

/// Torso and forearm/hand vertex subsets of a mesh.
#[derive(Clone, Debug)]
pub struct Regions {
    /// Vertices whose dominant bone is a torso bone.
    pub torso: Vec<u32>,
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

impl Regions {
    /// Regions from the dominant bone of each vertex of `weights` (`#V by #B`).
    pub fn new(rig: &Rig, weights: &SkinWeights) -> Self {
        let bones = rig.bones();
        let (mut torso, mut forearm_hand) = (Vec::new(), Vec::new());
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
        }
        Self {
            torso,
            forearm_hand,
            axis,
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

/// Fraction of `regions.forearm_hand` vertices of `posed` inside the torso (see the module
/// documentation).
pub fn inside_torso_fraction(posed: &TriMesh, regions: &Regions) -> Result<f64> {
    if regions.torso.is_empty() || regions.forearm_hand.is_empty() {
        return Err(DataError::InvalidArgument {
            name: "regions",
            message: "the torso or the forearm/hand region is empty".into(),
        });
    }
    let p = posed.positions();
    let normals = vertex_normals(posed);
    let torso: Vec<DVec3> = regions.torso.iter().map(|&v| p[v as usize]).collect();
    let limb: Vec<DVec3> = regions
        .forearm_hand
        .iter()
        .map(|&v| p[v as usize])
        .collect();
    let nearest = KnnIndex::new(&torso)?.query(&limb, 1)?;
    let inside = limb
        .iter()
        .enumerate()
        .filter(|&(i, &x)| {
            let q = nearest.of(i)[0] as usize;
            (x - torso[q]).dot(normals[regions.torso[q] as usize]) < 0.0
        })
        .count();
    Ok(inside as f64 / limb.len() as f64)
}

/// Summary of [`edge_distortion`] and [`inside_torso_fraction`] over many poses.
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
        let f = inside_torso_fraction(pose, regions)?;
        s.inside_mean += f;
        s.inside_max = s.inside_max.max(f);
        penetrating += usize::from(f > 0.01);
    }
    let n = poses.len().max(1) as f64;
    s.edge_mean /= n;
    s.edge_above_quarter /= n;
    s.edge_above_one /= n;
    s.inside_mean /= n;
    s.poses_penetrating = penetrating as f64 / n;
    s.capsule_mean /= n;
    s.poses_in_capsule = in_capsule as f64 / n;
    Ok(s)
}
