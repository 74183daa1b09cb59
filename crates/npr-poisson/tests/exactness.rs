//! Exactness of the solve: Jacobians of a pose taken with the template's gradients solve back to
//! the pose up to translation, on generated meshes and on the shared real meshes.

mod common;

use common::{Rng, deform, max_error_up_to_translation, size, sumner_set, torus};
use npr_geom::ops::{FaceGradients, FaceJacobians, GradLayout, double_area};
use npr_geom::{CleanOptions, TriMesh, clean};
use npr_poisson::{NullSpace, PoissonSolver};

/// Relative max error (to the largest bounding-box extent) of every pose solved back, in f64.
fn solve_back(template: &TriMesh, poses: &[TriMesh], null_space: NullSpace) -> f64 {
    let solver = PoissonSolver::new(template, null_space).unwrap();
    eprintln!(
        "{}: {null_space:?}: factor nnz {}",
        template.name(),
        solver.factor_nnz()
    );
    let grads = FaceGradients::new(template).unwrap();
    let jacobians = FaceJacobians::of_poses(&grads, poses).unwrap();
    let solved = solver.solve(&jacobians).unwrap();
    poses
        .iter()
        .zip(&solved)
        .map(|(pose, v)| max_error_up_to_translation(pose.positions(), v) / size(pose))
        .fold(0.0, f64::max)
}

#[test]
fn torus_poses_solve_back_with_both_null_space_treatments() {
    let template = torus(40, 24);
    let poses: Vec<_> = [0.0, 0.5, 1.0]
        .iter()
        .map(|&a| deform(&template, a))
        .collect();
    let pin = solve_back(&template, &poses, NullSpace::PinVertexZero);
    let soft = solve_back(&template, &poses, NullSpace::soft_pin());
    eprintln!("torus 960 V: relative max error pin {pin:.2e}, soft pin {soft:.2e}");
    assert!(pin < 1e-12, "pin: {pin:e}");
    assert!(soft < 1e-7, "soft pin: {soft:e}");
}

#[test]
fn sumner_cat_and_lion_poses_solve_back_to_1e9() {
    for name in ["cat", "lion"] {
        let Some((template, poses)) = sumner_set(name) else {
            return;
        };
        let pin = solve_back(&template, &poses, NullSpace::PinVertexZero);
        let soft = solve_back(&template, &poses, NullSpace::soft_pin());
        eprintln!(
            "{name} ({} V): relative max error over 9 poses: pin {pin:.2e}, soft pin {soft:.2e}",
            template.vertex_count()
        );
        assert!(pin < 1e-9, "{name} pin: {pin:e}");
        assert!(soft < 1e-5, "{name} soft pin: {soft:e}");
    }
}

#[test]
fn cesium_man_frames_solve_back_to_1e9() {
    let Some(dir) = common::data_dir("CesiumMan.glb") else {
        return;
    };
    let asset = npr_io::gltf::GltfAsset::open(dir.join("gltf/CesiumMan.glb")).unwrap();
    let rest = asset.rest_mesh().unwrap();
    let cleaned = clean(
        &rest,
        &CleanOptions {
            keep_largest_component: true,
            ..CleanOptions::default()
        },
    )
    .unwrap();
    let frames: Vec<_> = asset
        .sample_clip(0, 6)
        .unwrap()
        .iter()
        .map(|f| cleaned.map.apply(f).unwrap())
        .collect();
    let err = solve_back(&cleaned.mesh, &frames, NullSpace::PinVertexZero);
    eprintln!(
        "CesiumMan ({} V after cleaning: {}): relative max error over 6 frames {err:.2e}",
        cleaned.mesh.vertex_count(),
        cleaned.summary
    );
    assert!(err < 1e-9, "{err:e}");
}

#[test]
fn laplacian_equals_gt_m_g_from_npr_geom() {
    let mesh = deform(&torus(12, 8), 0.7);
    let solver = PoissonSolver::new(&mesh, NullSpace::PinVertexZero).unwrap();
    let g = npr_geom::ops::grad(&mesh, GradLayout::Blocked).unwrap();
    let area = double_area(&mesh);
    let n = mesh.vertex_count();
    let nf = mesh.face_count();
    // Dense Gᵀ M G on this tiny mesh (96 vertices), only as a reference.
    let mut expect = vec![0.0; n * n];
    for (row, vec) in g.outer_iterator().enumerate() {
        let w = area[row % nf];
        for (a, &ga) in vec.iter() {
            for (b, &gb) in vec.iter() {
                expect[a * n + b] += w * ga * gb;
            }
        }
    }
    let l = solver.laplacian();
    let mut got = vec![0.0; n * n];
    for j in 0..n {
        for (i, &x) in l.row_idx_of_col(j).zip(l.val_of_col(j)) {
            got[i * n + j] = x;
        }
    }
    let scale = expect.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for (e, g) in expect.iter().zip(&got) {
        assert!((e - g).abs() < 1e-13 * scale, "{e} vs {g}");
    }
    assert_eq!(solver.system_matrix().nrows(), n - 1);
}

#[test]
fn batch_solve_equals_single_solves_and_is_centred() {
    let template = torus(20, 12);
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    let mut rng = Rng::new(7);
    let nf = template.face_count();
    let nv = template.vertex_count();
    let batch = 5;
    let jac = rng.vec(batch * nf * 9);
    let all = solver.solve_flat_to_vec(&jac).unwrap();
    for b in 0..batch {
        let one = solver
            .solve_flat_to_vec(&jac[b * 9 * nf..(b + 1) * 9 * nf])
            .unwrap();
        let part = &all[b * 3 * nv..(b + 1) * 3 * nv];
        for (x, y) in one.iter().zip(part) {
            assert!((x - y).abs() < 1e-12, "pose {b}: {x} vs {y}");
        }
        for r in 0..3 {
            let mean: f64 = part.iter().skip(r).step_by(3).sum::<f64>() / nv as f64;
            assert!(mean.abs() < 1e-12);
        }
    }
    // The f32 path computes in f64 and rounds once.
    let jac32: Vec<f32> = jac.iter().map(|&x| x as f32).collect();
    let all32 = solver.solve_flat_to_vec(&jac32).unwrap();
    let scale = all.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    for (x, y) in all.iter().zip(&all32) {
        assert!((x - f64::from(*y)).abs() < 1e-5 * scale);
    }
}

#[test]
fn adjoint_is_the_transpose_of_the_solve() {
    let template = deform(&torus(16, 10), 0.3);
    for null_space in [NullSpace::PinVertexZero, NullSpace::soft_pin()] {
        let solver = PoissonSolver::new(&template, null_space).unwrap();
        let mut rng = Rng::new(11);
        let (nf, nv) = (template.face_count(), template.vertex_count());
        let j = rng.vec(2 * 9 * nf);
        let w = rng.vec(2 * 3 * nv);
        let sj = solver.solve_flat_to_vec(&j).unwrap();
        let stw = solver.adjoint_flat_to_vec(&w).unwrap();
        let lhs: f64 = sj.iter().zip(&w).map(|(a, b)| a * b).sum();
        let rhs: f64 = j.iter().zip(&stw).map(|(a, b)| a * b).sum();
        let rel = (lhs - rhs).abs() / lhs.abs().max(rhs.abs());
        eprintln!(
            "{null_space:?}: <S j, w> = {lhs:.12e}, <j, Sᵀ w> = {rhs:.12e}, relative {rel:.1e}"
        );
        let tol = if null_space == NullSpace::PinVertexZero {
            1e-11
        } else {
            1e-6
        };
        assert!(rel < tol);
    }
}

#[test]
fn supernodal_factor_solves_back_and_batches_agree() {
    // 21000 vertices: above SUPERNODAL_FROM_VERTICES, so faer's supernodal factor is used.
    let template = torus(150, 140);
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    assert!(solver.is_supernodal());
    let poses: Vec<_> = [0.3, 0.9, 0.6]
        .iter()
        .map(|&a| deform(&template, a))
        .collect();
    let grads = FaceGradients::new(&template).unwrap();
    let jacobians = FaceJacobians::of_poses(&grads, &poses).unwrap();
    let solved = solver.solve(&jacobians).unwrap();
    for (pose, v) in poses.iter().zip(&solved) {
        let err = max_error_up_to_translation(pose.positions(), v) / size(pose);
        assert!(err < 1e-11, "{err:e}");
    }
    let one = solver.solve(&jacobians[1..2]).unwrap();
    let worst = one[0]
        .iter()
        .zip(&solved[1])
        .map(|(a, b)| a.distance(*b))
        .fold(0.0, f64::max);
    assert!(worst < 1e-13, "{worst:e}");
}

#[test]
fn wide_blocks_on_one_thread_match_per_pose_solves() {
    // On one thread all poses form one group: 7 poses are 21 columns, solved as blocks of 12
    // and 9 by the simplicial kernel.
    let template = deform(&torus(18, 11), 0.2);
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    assert!(!solver.is_supernodal());
    let nf = template.face_count();
    let nv = template.vertex_count();
    let jac = Rng::new(5).vec(7 * 9 * nf);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let all = pool.install(|| solver.solve_flat_to_vec(&jac).unwrap());
    let grads_all = pool.install(|| solver.adjoint_flat_to_vec(&all).unwrap());
    for b in 0..7 {
        let one = solver
            .solve_flat_to_vec(&jac[b * 9 * nf..(b + 1) * 9 * nf])
            .unwrap();
        for (x, y) in one.iter().zip(&all[b * 3 * nv..(b + 1) * 3 * nv]) {
            assert!((x - y).abs() < 1e-12, "pose {b}: {x} vs {y}");
        }
        let g = solver.adjoint_flat_to_vec(&one).unwrap();
        for (x, y) in g.iter().zip(&grads_all[b * 9 * nf..(b + 1) * 9 * nf]) {
            assert!(
                (x - y).abs() < 1e-10 * (1.0 + x.abs()),
                "pose {b}: {x} vs {y}"
            );
        }
    }
}

#[test]
fn system_solve_has_a_small_residual() {
    let template = deform(&torus(30, 20), 0.5);
    let solver = PoissonSolver::new(&template, NullSpace::PinVertexZero).unwrap();
    let a = solver.system_matrix();
    let n = a.nrows();
    let k = 5;
    let b = Rng::new(9).vec(n * k);
    let mut x = b.clone();
    solver.solve_system_in_place(&mut x).unwrap();
    let mut worst = 0.0f64;
    for c in 0..k {
        for j in 0..n {
            let ax: f64 = a
                .row_idx_of_col(j)
                .zip(a.val_of_col(j))
                .map(|(i, &v)| v * x[i * k + c])
                .sum();
            worst = worst.max((ax - b[j * k + c]).abs());
        }
    }
    assert!(worst < 1e-10, "{worst:e}");
    assert!(solver.solve_system_in_place(&mut vec![0.0; n + 1]).is_err());
}
