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
//! triangle, every value with 17 significant digits), and `OUT_DIR/rust.json` with the medians
//! over REPEATS (default 10) of: symbolic analysis + numeric factorization, numeric factorization
//! alone, one sequential solve with 3 and with 24 right-hand sides, and the full
//! `solve_flat` pipeline (Jacobians to centred vertices) for 1 and 8 poses.

#[path = "../tests/common/mod.rs"]
mod common;

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::sparse::linalg::cholesky::{LltRef, SymmetricOrdering, factorize_symbolic_cholesky};
use faer::{Conj, Mat, Par, Side};
use npr_geom::TriMesh;
use npr_geom::ops::{FaceGradients, FaceJacobians};
use npr_poisson::{NullSpace, PoissonSolver};

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

/// Median wall time of `f` in milliseconds over `repeats` runs after one warm-up run.
fn time(repeats: usize, mut f: impl FnMut()) -> f64 {
    f();
    median(
        (0..repeats)
            .map(|_| {
                let t = Instant::now();
                f();
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

fn write_mtx(path: &Path, solver: &PoissonSolver) -> std::io::Result<()> {
    let a = solver.system_matrix();
    let n = a.nrows();
    let lower: usize = (0..n).map(|j| a.row_idx_of_col(j).filter(|&i| i >= j).count()).sum();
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

fn measure(name: &str, template: &TriMesh, poses: &[TriMesh], dir: &Path, repeats: usize) -> String {
    let t = Instant::now();
    let solver = PoissonSolver::new(template, NullSpace::PinVertexZero).expect("solver");
    let build_ms = t.elapsed().as_secs_f64() * 1e3;
    write_mtx(&dir.join(format!("{name}.mtx")), &solver).expect("write .mtx");
    let a = solver.system_matrix();
    let n = a.nrows();

    let mut symbolic = None;
    let analyze_factor_ms = time(repeats, || {
        let s = factorize_symbolic_cholesky(a.symbolic(), Side::Lower, SymmetricOrdering::Amd, Default::default()).unwrap();
        let mut values = vec![0.0; s.len_val()];
        let mut buf = MemBuffer::new(s.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()));
        s.factorize_numeric_llt(&mut values, a, Side::Lower, Default::default(), Par::Seq, MemStack::new(&mut buf), Default::default())
            .unwrap();
        symbolic = Some(s);
    });
    let s = symbolic.unwrap();
    let mut values = vec![0.0; s.len_val()];
    let mut buf = MemBuffer::new(s.factorize_numeric_llt_scratch::<f64>(Par::Seq, Default::default()));
    let factor_ms = time(repeats, || {
        s.factorize_numeric_llt(&mut values, a, Side::Lower, Default::default(), Par::Seq, MemStack::new(&mut buf), Default::default())
            .unwrap();
    });
    let mut solve_ms = Vec::new();
    let mut residual = 0.0f64;
    for k in [3, 24] {
        let mut rng = common::Rng::new(k as u64);
        let b = Mat::<f64>::from_fn(n, k, |_, _| rng.next());
        let mut x = b.clone();
        let mut sbuf = MemBuffer::new(s.solve_in_place_scratch::<f64>(k, Par::Seq));
        let llt = LltRef::new(&s, &values);
        solve_ms.push(time(repeats, || {
            x.copy_from(&b);
            llt.solve_in_place_with_conj(Conj::No, x.as_mut(), Par::Seq, MemStack::new(&mut sbuf));
        }));
        let r = &b - a * &x;
        residual = residual.max(r.norm_max() / b.norm_max());
    }

    let grads = FaceGradients::new(template).unwrap();
    let jac: Vec<f64> = FaceJacobians::of_poses(&grads, &poses[..8])
        .unwrap()
        .iter()
        .flat_map(|j| j.per_face().iter().flatten().flatten().copied().collect::<Vec<_>>())
        .collect();
    let per_pose = 9 * template.face_count();
    let mut out = vec![0.0; 8 * 3 * template.vertex_count()];
    let mut pipeline_ms = Vec::new();
    for b in [1, 8] {
        pipeline_ms.push(time(repeats, || {
            solver.solve_flat(&jac[..b * per_pose], &mut out[..b * 3 * template.vertex_count()]).unwrap();
        }));
    }
    eprintln!(
        "{name}: n = {n}, nnz(lower) = {}, factor nnz = {}, supernodal = {}, build {build_ms:.1} ms, analyze+factor {analyze_factor_ms:.2} ms, factor {factor_ms:.2} ms, solve 3/24 rhs {:.2}/{:.2} ms, pipeline 1/8 poses {:.2}/{:.2} ms, relative residual {residual:.1e}",
        (a.compute_nnz() + n) / 2,
        solver.factor_nnz(),
        solver.is_supernodal(),
        solve_ms[0],
        solve_ms[1],
        pipeline_ms[0],
        pipeline_ms[1]
    );
    format!(
        r#"  "{name}": {{"n": {n}, "factor_nnz": {}, "supernodal": {}, "build_ms": {build_ms:.3}, "analyze_factor_ms": {analyze_factor_ms:.3}, "factor_ms": {factor_ms:.3}, "solve3_ms": {:.3}, "solve24_ms": {:.3}, "pipeline1_ms": {:.3}, "pipeline8_ms": {:.3}, "residual": {residual:.3e}}}"#,
        solver.factor_nnz(),
        solver.is_supernodal(),
        solve_ms[0],
        solve_ms[1],
        pipeline_ms[0],
        pipeline_ms[1]
    )
}

fn main() {
    let mut args = std::env::args().skip(1);
    let dir = args.next().expect("usage: export_system OUT_DIR [REPEATS]");
    let repeats: usize = args.next().map_or(10, |r| r.parse().expect("REPEATS is a number"));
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
    let poses = (0..8).map(|i| common::deform(&torus, 0.1 * i as f64)).collect();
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
