//! Exports the factorized Poisson matrix of the benchmark meshes as Matrix Market files and times
//! faer on exactly that matrix, so that `scripts/bench/poisson_peers.py` can factor the same
//! matrix with scipy and CHOLMOD and compare in the same run.
//!
//! ```text
//! cargo run --release -p npr-poisson --example export_system -- OUT_DIR [REPEATS]
//! ```
//!
//! Writes, for each mesh (`cat` and `elephant` when the shared data is present, and a generated
//! 100k-vertex torus): `OUT_DIR/<mesh>.mtx`, the reduced matrix `L[1.., 1..]` (symmetric, lower
//! triangle, every value with 17 significant digits), and `OUT_DIR/rust.json` with the minimum
//! over REPEATS (default 10) runs of: symbolic analysis + numeric factorization and numeric
//! factorization alone (faer, sequential, the settings of `PoissonSolver::new`), solves with 3
//! and with 24 right-hand sides on one thread (`PoissonSolver::solve_system_in_place`), and the full `solve_flat`
//! pipeline (Jacobians to centred vertices) for 1 and 8 poses on the pool and on one thread.
//! Single-threaded steps also report their thread CPU time (`*_cpu_ms`), which other processes
//! on a shared machine do not inflate.

#[path = "../tests/common/mod.rs"]
mod common;

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{SymmetricOrdering, factorize_symbolic_cholesky};
use faer::{MatRef, Par, Side};
use npr_geom::TriMesh;
use npr_geom::ops::{FaceGradients, FaceJacobians};
use npr_poisson::{NullSpace, PoissonSolver};

/// CPU time of the calling thread in milliseconds, which descheduling by other processes on a
/// shared machine does not inflate.
fn thread_cpu_ms() -> f64 {
    cpu_time::ThreadTime::now().as_duration().as_secs_f64() * 1e3
}

/// Minimum wall time and minimum calling-thread CPU time of `f` in milliseconds over `repeats`
/// runs after one warm-up run (the CPU time is meaningful for single-threaded `f` only).
fn time(repeats: usize, mut f: impl FnMut()) -> (f64, f64) {
    f();
    (0..repeats)
        .map(|_| {
            let (t, c) = (Instant::now(), thread_cpu_ms());
            f();
            (t.elapsed().as_secs_f64() * 1e3, thread_cpu_ms() - c)
        })
        .fold((f64::INFINITY, f64::INFINITY), |(w, c), (tw, tc)| {
            (w.min(tw), c.min(tc))
        })
}

fn write_mtx(path: &Path, solver: &PoissonSolver) -> std::io::Result<()> {
    let a = solver.system_matrix();
    let n = a.nrows();
    let lower: usize = (0..n)
        .map(|j| a.row_idx_of_col(j).filter(|&i| i >= j).count())
        .sum();
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(out, "%%MatrixMarket matrix coordinate real symmetric")?;
    writeln!(
        out,
        "% npr-poisson: L[1.., 1..] of {}, L = G^T M G",
        solver.mesh_name()
    )?;
    writeln!(out, "{n} {n} {lower}")?;
    for j in 0..n {
        for (i, &x) in a.row_idx_of_col(j).zip(a.val_of_col(j)) {
            if i >= j {
                writeln!(out, "{} {} {:.16e}", i + 1, j + 1, x)?;
            }
        }
    }
    out.flush()
}

fn measure(
    name: &str,
    template: &TriMesh,
    poses: &[TriMesh],
    dir: &Path,
    repeats: usize,
) -> String {
    let t = Instant::now();
    let solver = PoissonSolver::new(template, NullSpace::PinVertexZero).expect("solver");
    let build_ms = t.elapsed().as_secs_f64() * 1e3;
    write_mtx(&dir.join(format!("{name}.mtx")), &solver).expect("write .mtx");
    let a = solver.system_matrix();
    let n = a.nrows();
    let mut fields: Vec<(String, f64)> = vec![("build_ms".into(), build_ms)];

    // Factorization with the settings of `PoissonSolver::new`, sequential, on this thread.
    let analyze = || {
        factorize_symbolic_cholesky(
            a.symbolic(),
            Side::Lower,
            SymmetricOrdering::Amd,
            npr_poisson::symbolic_params(n),
        )
        .unwrap()
    };
    let numeric = |s: &faer::sparse::linalg::cholesky::SymbolicCholesky<usize>,
                   values: &mut [f64]| {
        let mut buf =
            MemBuffer::new(s.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()));
        s.factorize_numeric_llt(
            values,
            a,
            Side::Lower,
            Default::default(),
            Par::Seq,
            MemStack::new(&mut buf),
            Default::default(),
        )
        .unwrap();
    };
    let (w, c) = time(repeats, || {
        let s = analyze();
        let mut values = vec![0.0; s.len_val()];
        numeric(&s, &mut values);
    });
    fields.extend([
        ("analyze_factor_ms".into(), w),
        ("analyze_factor_cpu_ms".into(), c),
    ]);
    let s = analyze();
    let mut values = vec![0.0; s.len_val()];
    let (w, c) = time(repeats, || numeric(&s, &mut values));
    fields.extend([("factor_ms".into(), w), ("factor_cpu_ms".into(), c)]);
    drop(values);

    // Solves with the solver's own factor: on one thread (one faer call per block, like one
    // CHOLMOD call) and on the global rayon pool (poses split over threads).
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let mut residual = 0.0f64;
    for k in [3, 24] {
        let b: Vec<f64> = common::Rng::new(k as u64).vec(n * k);
        let mut x = b.clone();
        let mut run = || {
            x.copy_from_slice(&b);
            solver.solve_system_in_place(&mut x).unwrap();
        };
        let (w, c) = one.install(|| time(repeats, &mut run));
        fields.extend([(format!("solve{k}_ms"), w), (format!("solve{k}_cpu_ms"), c)]);
        let (b, x) = (
            MatRef::from_row_major_slice(&b, n, k),
            MatRef::from_row_major_slice(&x, n, k),
        );
        let r = b - a * x;
        residual = residual.max(r.norm_max() / b.norm_max());
    }

    // The whole pipeline, Jacobians (f64) to centred vertices, on the pool.
    let grads = FaceGradients::new(template).unwrap();
    let jac: Vec<f64> = FaceJacobians::of_poses(&grads, &poses[..8])
        .unwrap()
        .iter()
        .flat_map(|j| j.as_flat().iter().copied())
        .collect();
    let per_pose = 9 * template.face_count();
    let mut out = vec![0.0; 8 * 3 * template.vertex_count()];
    for b in [1, 8] {
        let (w, _) = time(repeats, || {
            solver
                .solve_flat(
                    &jac[..b * per_pose],
                    &mut out[..b * 3 * template.vertex_count()],
                )
                .unwrap();
        });
        fields.push((format!("pipeline{b}_ms"), w));
        let (w, c) = one.install(|| {
            time(repeats, || {
                solver
                    .solve_flat(
                        &jac[..b * per_pose],
                        &mut out[..b * 3 * template.vertex_count()],
                    )
                    .unwrap();
            })
        });
        fields.extend([
            (format!("pipeline{b}_1thread_ms"), w),
            (format!("pipeline{b}_cpu_ms"), c),
        ]);
    }
    let summary: Vec<String> = fields.iter().map(|(k, v)| format!("{k} {v:.2}")).collect();
    eprintln!(
        "{name}: n = {n}, factor nnz = {}, supernodal = {}, residual {residual:.1e}, {}",
        solver.factor_nnz(),
        solver.is_supernodal(),
        summary.join(", ")
    );
    let json: Vec<String> = fields
        .iter()
        .map(|(k, v)| format!("\"{k}\": {v:.4}"))
        .collect();
    format!(
        r#"  "{name}": {{"n": {n}, "factor_nnz": {}, "supernodal": {}, "residual": {residual:.3e}, {}}}"#,
        solver.factor_nnz(),
        solver.is_supernodal(),
        json.join(", ")
    )
}

fn main() {
    let mut args = std::env::args().skip(1);
    let dir = args.next().expect("usage: export_system OUT_DIR [REPEATS]");
    let repeats: usize = args
        .next()
        .map_or(10, |r| r.parse().expect("REPEATS is a number"));
    let dir = Path::new(&dir);
    std::fs::create_dir_all(dir).expect("create OUT_DIR");
    let mut sets: Vec<(String, TriMesh, Vec<TriMesh>)> = Vec::new();
    if let Some((t, p)) = common::sumner_set("cat") {
        sets.push(("cat".into(), t, p));
    }
    if let Some((t, p)) = common::elephant() {
        sets.push(("elephant".into(), t, p));
    }
    let torus = common::torus(400, 250);
    let poses = (0..8)
        .map(|i| common::deform(&torus, 0.1 * i as f64))
        .collect();
    sets.push(("torus100k".into(), torus, poses));
    let entries: Vec<String> = sets
        .iter()
        .map(|(name, t, p)| measure(name, t, p, dir, repeats))
        .collect();
    let json = format!(
        "{{\n  \"threads\": {},\n  \"repeats\": {repeats},\n{}\n}}\n",
        rayon::current_num_threads(),
        entries.join(",\n")
    );
    std::fs::write(dir.join("rust.json"), json).expect("write rust.json");
}
