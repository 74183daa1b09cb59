//! Identity augmentation: stretched copies of the source template, each carrying every training
//! pose by deformation transfer, so that h learns to apply a pose to shapes other than the one
//! it was shown.
//!
//! Trained on one template only, h maps a query's place relative to the keypoints to a Jacobian
//! for exactly that template's proportions; a target whose parts sit elsewhere (an elephant for
//! a horse) reads the wrong keypoints (docs/results.md, "Horse → elephant"). The augmentation
//! gives h, at a seeded fraction of the steps, a *different* identity with the *same* pose and
//! a consistent answer:
//!
//! - a copy `T'` of the normalized source template `T` is integrated (one Poisson solve on `T`)
//!   from a smooth field of symmetric stretches `A_f`: the identity blended with
//!   [`STRETCH_CENTRES`] random stretches `S_m = R_m diag(exp(σ ε_m)) R_mᵀ` under Gaussian
//!   bumps of radius [`STRETCH_RADIUS`] around random face centroids, then a global
//!   axis-aligned stretch `diag(exp(σ ε))`; `σ` is [`super::TrainOptions::identity_stretch`].
//!   A convex combination of symmetric positive definite matrices, `A_f` never flips a face.
//!   `T'` is then cleaned and normalized like any target;
//! - each training pose `P` becomes `P'` on `T'`: the deformation gradients `D_f` of `T → P`
//!   ([`npr_geom::ops::deformation_gradients`]) solved on `T'`'s Poisson system — Sumner and
//!   Popović's deformation transfer with the identity correspondence, which is how the animal
//!   references this project measures against were made.
//!
//! The extractor g still sees the source pose `P`; only h's target changes.

use std::path::Path;

use candle_core::{Device, Tensor};
use glam::{DMat3, DQuat, DVec3};
use npr_geom::TriMesh;
use npr_geom::ops::{FaceJacobians, Jacobian, deformation_gradients, face_centroids};
use npr_io::obj::write_obj;
use npr_poisson::{NullSpace, PoissonSolver};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use super::TrainOptions;
use crate::model::{mean_point, points_tensor, tensor_points};
use crate::{PipelineError, PoseModel, Result, TargetTemplate, Variant};

/// Local stretches blended into each identity's field.
pub const STRETCH_CENTRES: usize = 8;

/// Radius of each local stretch's Gaussian bump, in the unit cube of the normalized template
/// (about a limb's length on the body and the animals).
pub const STRETCH_RADIUS: f64 = 0.2;

/// One stretched identity: the target h decodes on and every training pose's vertices on it.
pub(super) struct Identity {
    target: TargetTemplate,
    /// Per training example, `#V by 3` (centred for the Jacobian variant, as the solve's output).
    poses: Vec<Tensor>,
}

impl Identity {
    /// The stretched template, prepared for h.
    pub(super) fn target(&self) -> &TargetTemplate {
        &self.target
    }

    /// Training example `i`'s vertices on this identity.
    pub(super) fn pose(&self, i: usize) -> &Tensor {
        &self.poses[i]
    }
}

/// The seeded stretched identities of one training run (empty when the augmentation is off).
pub(super) struct IdentityBank {
    identities: Vec<Identity>,
    seed: u64,
}

impl IdentityBank {
    /// Builds [`TrainOptions::identities`] identities of `model`'s source template with the
    /// training `poses` (of the original template, in its own frame) transferred onto each;
    /// empty when [`TrainOptions::identity_stretch`] or the count is 0.
    pub(super) fn new(
        model: &PoseModel,
        poses: &[TriMesh],
        options: &TrainOptions,
        device: &Device,
    ) -> Result<Self> {
        let mut bank = Self {
            identities: Vec::new(),
            seed: options.seed,
        };
        if options.identity_stretch == 0.0 || options.identities == 0 {
            return Ok(bank);
        }
        let rest = model.source().prepared().mesh();
        let rest_solver = match model.source().solver() {
            Some(solver) => solver.clone(),
            None => PoissonSolver::new(rest, NullSpace::default())?,
        };
        let gradients = poses
            .iter()
            .map(|pose| {
                let prepared = model.source().prepared().prepare_pose(pose)?;
                let d = deformation_gradients(rest, &prepared)?;
                Ok((d, mean_point(prepared.positions())))
            })
            .collect::<Result<Vec<_>>>()?;
        let rest_mean = mean_point(rest.positions());
        for k in 0..options.identities {
            let mut rng = ChaCha8Rng::seed_from_u64(
                options.seed
                    ^ 0x1DE7_17E5_0000_0000
                    ^ (k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
            );
            let field = stretch_field(rest, options.identity_stretch, &mut rng);
            let positions = solve_one(&rest_solver, field)?;
            let name = format!("{} stretched {k}", rest.name());
            let stretched = rest.with_positions(name.as_str(), positions)?;
            let target = TargetTemplate::new(&stretched, model.variant())?;
            let normalized = target.prepared().mesh();
            if normalized.vertex_count() != rest.vertex_count()
                || normalized.face_count() != rest.face_count()
            {
                return Err(PipelineError::InvalidArgument {
                    name: "identity_stretch",
                    message: format!(
                        "{name}: cleaning changed the mesh ({} → {} vertices, {} → {} faces); \
                         use a smaller stretch such as 0.2",
                        rest.vertex_count(),
                        normalized.vertex_count(),
                        rest.face_count(),
                        normalized.face_count()
                    ),
                });
            }
            let own_solver;
            let solver = match target.solver() {
                Some(solver) => solver,
                None => {
                    own_solver = PoissonSolver::new(normalized, NullSpace::default())?;
                    &own_solver
                }
            };
            let offset = mean_point(normalized.positions()) - rest_mean;
            let poses = gradients
                .iter()
                .map(|(d, pose_mean)| {
                    let mut vertices = solve_one(solver, d.clone())?;
                    if model.variant() == Variant::Vertex {
                        // The vertex variant predicts placed vertices: keep the pose's
                        // displacement of the mean, on the stretched template's mean.
                        let shift = *pose_mean + offset;
                        vertices.iter_mut().for_each(|p| *p += shift);
                    }
                    points_tensor(&vertices, device)
                })
                .collect::<Result<Vec<_>>>()?;
            bank.identities.push(Identity { target, poses });
        }
        Ok(bank)
    }

    /// The identity of batch slot `slot` at step `step` (0-based): `None` (the source template)
    /// or one of the stretched ones, uniformly, seeded by the run's seed, the step and the slot so
    /// that a resumed run draws the same.
    pub(super) fn pick(&self, step: u64, slot: u64) -> Option<&Identity> {
        if self.identities.is_empty() {
            return None;
        }
        let mut rng = ChaCha8Rng::seed_from_u64(
            self.seed
                ^ 0x5EED_1DE7_0000_0001
                ^ step.wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ^ slot.wrapping_mul(0xC2B2_AE3D_27D4_EB4F),
        );
        match rng.random_range(0..=self.identities.len()) {
            0 => None,
            k => Some(&self.identities[k - 1]),
        }
    }

    /// Writes each stretched identity to `dir` as OBJ files in the normalized frame, so the
    /// augmentation can be looked at: `stretched-K.obj` (the template) and `stretched-K-pose-0.obj`
    /// (the first training pose transferred onto it, placed on the template's vertex mean).
    pub(super) fn write(&self, dir: &Path, variant: Variant) -> Result<()> {
        if self.identities.is_empty() {
            return Ok(());
        }
        std::fs::create_dir_all(dir).map_err(PipelineError::io(dir))?;
        for (k, identity) in self.identities.iter().enumerate() {
            let template = identity.target.prepared().mesh();
            write_obj(dir.join(format!("stretched-{k}.obj")), template)?;
            if let Some(pose) = identity.poses.first() {
                let mut positions = tensor_points(pose)?;
                if variant == Variant::Jacobian {
                    let mean = mean_point(template.positions());
                    positions.iter_mut().for_each(|p| *p += mean);
                }
                let posed = template.with_positions(format!("stretched {k}, pose 0"), positions)?;
                write_obj(dir.join(format!("stretched-{k}-pose-0.obj")), &posed)?;
            }
        }
        Ok(())
    }

    /// Stretched identities.
    pub(super) fn len(&self) -> usize {
        self.identities.len()
    }
}

/// One Poisson solve of per-face maps on `solver`'s template: vertices centred on their mean.
fn solve_one(solver: &PoissonSolver, per_face: Vec<Jacobian>) -> Result<Vec<DVec3>> {
    let mut solved = solver.solve(&[FaceJacobians::from_per_face(per_face)])?;
    Ok(solved.pop().expect("one pose in, one pose out"))
}

/// `A  #F by 3 by 3`: a smooth field of symmetric positive definite stretches over `mesh`'s
/// faces (see the module documentation), log-scale standard deviation `sigma`.
fn stretch_field(mesh: &TriMesh, sigma: f64, rng: &mut ChaCha8Rng) -> Vec<Jacobian> {
    let centroids = face_centroids(mesh);
    let centres: Vec<DVec3> = (0..STRETCH_CENTRES)
        .map(|_| centroids[rng.random_range(0..centroids.len())])
        .collect();
    let mut normal = || -> f64 { StandardNormal.sample(rng) };
    let global = DMat3::from_diagonal((DVec3::new(normal(), normal(), normal()) * sigma).exp());
    let bumps: Vec<(DVec3, DMat3)> = centres
        .into_iter()
        .map(|centre| {
            let scales = (DVec3::new(normal(), normal(), normal()) * sigma).exp();
            let axes = DMat3::from_quat(
                DQuat::from_xyzw(normal(), normal(), normal(), normal()).normalize(),
            );
            (
                centre,
                axes * DMat3::from_diagonal(scales) * axes.transpose(),
            )
        })
        .collect();
    let two_r2 = 2.0 * STRETCH_RADIUS * STRETCH_RADIUS;
    centroids
        .iter()
        .map(|&c| {
            let (mut weight, mut blend) = (1.0, DMat3::IDENTITY);
            for (centre, s) in &bumps {
                let w = (-(c - *centre).length_squared() / two_r2).exp();
                weight += w;
                blend += *s * w;
            }
            let a = global * (blend * (1.0 / weight));
            std::array::from_fn(|r| std::array::from_fn(|col| a.col(col)[r]))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere() -> TriMesh {
        npr_geom::primitives::torus(24, 12, 0.5, 0.2, 0.1, 3).unwrap()
    }

    #[test]
    fn the_field_is_symmetric_positive_definite_and_seeded() {
        let mesh = sphere();
        let field = stretch_field(&mesh, 0.3, &mut ChaCha8Rng::seed_from_u64(7));
        assert_eq!(field.len(), mesh.face_count());
        for a in &field {
            let m = DMat3::from_cols_array_2d(a).transpose();
            assert!(m.determinant() > 0.0);
        }
        let again = stretch_field(&mesh, 0.3, &mut ChaCha8Rng::seed_from_u64(7));
        assert_eq!(field, again);
        let other = stretch_field(&mesh, 0.3, &mut ChaCha8Rng::seed_from_u64(8));
        assert_ne!(field, other);
    }

    /// The stretched copy of the torus, prepared, and its solver.
    fn stretched(mesh: &TriMesh) -> (TriMesh, PoissonSolver) {
        let solver = PoissonSolver::new(mesh, NullSpace::default()).unwrap();
        let field = stretch_field(mesh, 0.3, &mut ChaCha8Rng::seed_from_u64(11));
        let positions = solve_one(&solver, field).unwrap();
        let copy = mesh.with_positions("stretched", positions).unwrap();
        let solver = PoissonSolver::new(&copy, NullSpace::default()).unwrap();
        (copy, solver)
    }

    #[test]
    fn deformation_transfer_of_a_rigid_motion_is_that_motion_on_the_copy() {
        let mesh = sphere();
        let (copy, copy_solver) = stretched(&mesh);
        let r = DMat3::from_axis_angle(DVec3::new(0.3, -1.0, 0.4).normalize(), 1.1);
        let moved = mesh
            .with_positions(
                "moved",
                mesh.positions().iter().map(|&p| r * p + DVec3::X).collect(),
            )
            .unwrap();
        let on_copy =
            solve_one(&copy_solver, deformation_gradients(&mesh, &moved).unwrap()).unwrap();
        let mean = mean_point(copy.positions());
        let diagonal = copy.bounding_box().diagonal();
        for (p, q) in on_copy.iter().zip(copy.positions()) {
            assert!((*p - r * (*q - mean)).length() < 1e-9 * diagonal, "{p} {q}");
        }
        // The rest pose transferred is the copy itself (centred).
        let rest = solve_one(&copy_solver, deformation_gradients(&mesh, &mesh).unwrap()).unwrap();
        for (p, q) in rest.iter().zip(copy.positions()) {
            assert!((*p - (*q - mean)).length() < 1e-9 * diagonal);
        }
        // The copy is not the torus: the field stretched it.
        let moved_most = mesh
            .positions()
            .iter()
            .zip(copy.positions())
            .map(|(a, b)| (*a - mean_point(mesh.positions()) - (*b - mean)).length())
            .fold(0.0, f64::max);
        assert!(moved_most > 0.05 * diagonal, "{moved_most}");
    }

    #[test]
    fn no_stretch_is_the_identity() {
        let mesh = sphere();
        for a in stretch_field(&mesh, 0.0, &mut ChaCha8Rng::seed_from_u64(1)) {
            for (r, row) in a.iter().enumerate() {
                for (c, &x) in row.iter().enumerate() {
                    assert!((x - f64::from(u8::from(r == c))).abs() < 1e-14, "{a:?}");
                }
            }
        }
    }
}
