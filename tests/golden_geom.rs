//! npr-geom's differential operators against libigl's, on the golden files in `assets/golden/`
//! (written by `scripts/golden/make_golden.py`; these tests only read the committed files).
//!
//! Every mesh with a golden file is checked; the tetrahedron and the torus must be there.
//! `cargo test -p npr-tests --test golden_geom -- --nocapture` prints the measured errors.

use std::path::PathBuf;
use std::sync::OnceLock;

use npr_geom::TriMesh;
use npr_geom::ops::{self, GradLayout, MassKind};
use npr_tests::{
    Comparison, Coo, Golden, REL_TOL, compare_dense, compare_sparse, golden_dir, golden_files,
};

/// Meshes whose golden files must exist (the others are exported from glTF characters).
const REQUIRED: [&str; 2] = ["tetrahedron", "torus"];

struct Case {
    name: String,
    mesh: TriMesh,
    golden: Golden,
}

fn cases() -> &'static [Case] {
    static CASES: OnceLock<Vec<Case>> = OnceLock::new();
    CASES.get_or_init(|| {
        let dir = golden_dir();
        let files = golden_files(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        for required in REQUIRED {
            assert!(
                files.iter().any(|(name, _)| name == required),
                "{}: no golden file for {required}; run scripts/golden/make_golden.py",
                dir.display()
            );
        }
        files
            .into_iter()
            .map(|(name, path)| {
                let golden = Golden::load(&path).unwrap_or_else(|e| panic!("{e}"));
                let obj: PathBuf = dir.join(format!("{name}.obj"));
                let mesh = npr_io::obj::read_obj(&obj)
                    .unwrap_or_else(|e| panic!("{}: {e}", obj.display()));
                Case { name, mesh, golden }
            })
            .collect()
    })
}

/// Runs `check` on every case, prints one line per mesh and fails with all the failures.
fn for_each_case(op: &str, check: impl Fn(&Case) -> Result<Comparison, String>) {
    let mut failures = Vec::new();
    for case in cases() {
        match check(case) {
            Ok(cmp) => {
                eprintln!("golden {:<12} {op:<24} {cmp}", case.name);
                if !cmp.within(REL_TOL) {
                    failures.push(format!("{}: {op}: {cmp} exceeds {REL_TOL:e}", case.name));
                }
            }
            Err(e) => {
                eprintln!("golden {:<12} {op:<24} ERROR {e}", case.name);
                failures.push(format!("{}: {op}: {e}", case.name));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn flatten(v: &[npr_geom::DVec3]) -> Vec<f64> {
    v.iter().flat_map(|p| p.to_array()).collect()
}

#[test]
fn golden_inputs_match_read_obj() {
    for case in cases() {
        let g = &case.golden;
        let meta = |k: &str| g.meta(k).unwrap_or_else(|e| panic!("{e}"));
        if case.name == REQUIRED[0] {
            eprintln!(
                "golden references: libigl {}, numpy {}, scipy {}, safetensors {}",
                meta("version.libigl"),
                meta("version.numpy"),
                meta("version.scipy"),
                meta("version.safetensors")
            );
        }
        let nv: usize = meta("num_vertices").parse().expect("num_vertices");
        let nf: usize = meta("num_faces").parse().expect("num_faces");
        assert_eq!(
            meta("mesh_file"),
            format!("assets/golden/{}.obj", case.name)
        );
        assert_eq!(
            (case.mesh.vertex_count(), case.mesh.face_count()),
            (nv, nf),
            "{}: read_obj's counts differ from the reference's",
            case.name
        );
        let v = g.f64("V").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(g.shape("V").unwrap(), [nv, 3]);
        let ours = flatten(case.mesh.positions());
        if let Some(k) = (0..v.len()).find(|&k| ours[k].to_bits() != v[k].to_bits()) {
            panic!(
                "{}: vertex {} axis {}: read_obj gives {:e}, the reference parsed {:e}",
                case.name,
                k / 3,
                k % 3,
                ours[k],
                v[k]
            );
        }
        let f = g.i64("F").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(g.shape("F").unwrap(), [nf, 3]);
        let ours: Vec<i64> = case
            .mesh
            .faces()
            .iter()
            .flatten()
            .map(|&i| i64::from(i))
            .collect();
        if let Some(k) = (0..f.len()).find(|&k| ours[k] != f[k]) {
            panic!(
                "{}: face {}: read_obj gives {:?}, the reference {:?}",
                case.name,
                k / 3,
                case.mesh.faces()[k / 3],
                &f[k / 3 * 3..k / 3 * 3 + 3]
            );
        }
        eprintln!(
            "golden {:<12} input: {nv} vertices, {nf} faces, bit-identical",
            case.name
        );
    }
}

#[test]
fn double_area_matches_libigl() {
    for_each_case("doublearea", |c| {
        compare_dense(&ops::double_area(&c.mesh), c.golden.f64("doublearea")?)
    });
}

#[test]
fn face_normals_match_libigl() {
    for_each_case("per_face_normals", |c| {
        let n = ops::face_normals(&c.mesh).map_err(|e| e.to_string())?;
        compare_dense(&flatten(&n), c.golden.f64("per_face_normals")?)
    });
}

#[test]
fn cotmatrix_matches_libigl() {
    for_each_case("cotmatrix", |c| {
        let l = ops::cotmatrix(&c.mesh).map_err(|e| e.to_string())?;
        compare_sparse(&Coo::from_csmat(&l), &c.golden.coo("cotmatrix")?)
    });
}

#[test]
fn grad_blocked_matches_libigl() {
    for_each_case("grad (blocked)", |c| {
        let g = ops::grad(&c.mesh, GradLayout::Blocked).map_err(|e| e.to_string())?;
        compare_sparse(&Coo::from_csmat(&g), &c.golden.coo("grad")?)
    });
}

#[test]
fn grad_interleaved_matches_libigl() {
    for_each_case("grad (interleaved)", |c| {
        let g = ops::grad(&c.mesh, GradLayout::Interleaved).map_err(|e| e.to_string())?;
        let nf = c.mesh.face_count();
        // libigl's row d*#F + f is row 3f + d of the interleaved layout.
        let reference = c
            .golden
            .coo("grad")?
            .permute_rows(|r| 3 * (r % nf) + r / nf);
        compare_sparse(&Coo::from_csmat(&g), &reference)
    });
}

#[test]
fn massmatrix_barycentric_matches_libigl() {
    for_each_case("massmatrix (barycentric)", |c| {
        let m = ops::massmatrix(&c.mesh, MassKind::Barycentric).map_err(|e| e.to_string())?;
        compare_dense(&m, c.golden.f64("massmatrix_barycentric")?)
    });
}

#[test]
fn massmatrix_voronoi_matches_libigl() {
    for_each_case("massmatrix (voronoi)", |c| {
        let m = ops::massmatrix(&c.mesh, MassKind::Voronoi).map_err(|e| e.to_string())?;
        compare_dense(&m, c.golden.f64("massmatrix_voronoi")?)
    });
}
