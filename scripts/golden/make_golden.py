#!/usr/bin/env python3
"""Generate the golden reference files that check npr-geom's operators against libigl.

Run from anywhere (paths are relative to this file):

    python3 -m venv scripts/.venv
    scripts/.venv/bin/pip install -r scripts/golden/requirements.txt
    scripts/.venv/bin/python scripts/golden/make_golden.py

What it does, for each mesh in MESHES:

* ``tetrahedron`` and ``torus`` are generated here and written as OBJ (coordinates with
  ``repr(float)``, so they read back bit-exactly) into ``assets/golden/``;
* ``cesium_man`` and ``fox`` are read from OBJ files exported separately from the Khronos glTF
  sample models; a missing one is skipped (and reported), so the script can run before they exist.

For each mesh it computes with libigl ``cotmatrix``, ``grad``, ``doublearea``, ``massmatrix``
(barycentric and Voronoi diagonals) and ``per_face_normals``, checks them for self-consistency
(including ``G^T diag(A) G == -L``, which catches the zero-gradient failure some numpy/scipy
builds show), and writes ``assets/golden/<mesh>.golden.safetensors`` (gzipped, with a ``.gz``
suffix, when larger than ``GZIP_THRESHOLD``). The output is deterministic: re-running it on the
same inputs and package versions rewrites identical files.

Layout of a golden file (all little-endian, as safetensors stores them):

* ``V`` (#V, 3) float64 and ``F`` (#F, 3) int64: the mesh as parsed, file order, 0-based;
* ``<sparse>.rows`` / ``.cols`` int64 and ``.vals`` float64: COO triplets of ``cotmatrix``
  (#V x #V) and ``grad`` (3#F x #V, libigl's blocked rows ``d*#F + f``), duplicates summed,
  exact zeros dropped, sorted by (row, col); the shape is in metadata ``<sparse>.shape``;
* ``doublearea`` (#F,), ``massmatrix_barycentric`` (#V,), ``massmatrix_voronoi`` (#V,),
  ``per_face_normals`` (#F, 3): float64.

Metadata (strings): package versions, ``mesh_file``, ``mesh_sha256``, ``num_vertices``,
``num_faces``, shapes and the grad layout.
"""

from __future__ import annotations

import gzip
import hashlib
import importlib.metadata
import io
import json
import sys
from pathlib import Path

import igl
import numpy as np
import scipy.sparse as sp
from safetensors.numpy import save_file

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "assets" / "golden"
GZIP_THRESHOLD = 3 * 1024 * 1024  # bytes
TORUS_SEED = 20241210
GENERATED = ("tetrahedron", "torus")
MESHES = ("tetrahedron", "torus", "cesium_man", "fox")
CHECK_TOL = 1e-12


# --------------------------------------------------------------------------------------------
# OBJ I/O (own tiny parser: vertex order must be the file order, no merging or reordering)
# --------------------------------------------------------------------------------------------


def write_obj(path: Path, V: np.ndarray, F: np.ndarray, comment: str) -> None:
    lines = [f"# {line}" for line in comment.splitlines()]
    lines += [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in V]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    data = ("\n".join(lines) + "\n").encode("ascii")
    if not path.exists() or path.read_bytes() != data:
        path.write_bytes(data)


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """``v x y z`` and ``f a b c ...`` lines; ``a/b/c`` takes the first number; polygons are
    fan-triangulated; negative (relative) indices are resolved; everything else is ignored."""
    verts: list[tuple[float, float, float]] = []
    faces: list[tuple[int, int, int]] = []
    for lineno, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        tok = raw.split("#", 1)[0].split()
        if not tok:
            continue
        if tok[0] == "v":
            if len(tok) < 4:
                raise ValueError(f"{path}:{lineno}: vertex with fewer than 3 coordinates")
            verts.append((float(tok[1]), float(tok[2]), float(tok[3])))
        elif tok[0] == "f":
            idx = []
            for t in tok[1:]:
                i = int(t.split("/", 1)[0])
                i = i - 1 if i > 0 else len(verts) + i
                if not 0 <= i < len(verts):
                    raise ValueError(f"{path}:{lineno}: face index {t} out of range")
                idx.append(i)
            if len(idx) < 3:
                raise ValueError(f"{path}:{lineno}: face with fewer than 3 corners")
            for k in range(1, len(idx) - 1):
                faces.append((idx[0], idx[k], idx[k + 1]))
    V = np.array(verts, dtype=np.float64).reshape(-1, 3)
    F = np.array(faces, dtype=np.int64).reshape(-1, 3)
    if len(V) == 0 or len(F) == 0:
        raise ValueError(f"{path}: no vertices or no faces")
    return V, F


# --------------------------------------------------------------------------------------------
# Generated meshes
# --------------------------------------------------------------------------------------------


def signed_volume(V: np.ndarray, F: np.ndarray) -> float:
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def tetrahedron() -> tuple[np.ndarray, np.ndarray]:
    """Regular tetrahedron inscribed in the cube [-1, 1]^3 (exact coordinates), CCW outward."""
    V = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], dtype=np.float64)
    F = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]], dtype=np.int64)
    return V, F


def torus(n_major: int = 72, n_minor: int = 70, R: float = 1.0, r: float = 0.35):
    """A closed torus on an n_major x n_minor grid, jittered with a fixed seed so the cotangent
    weights differ from edge to edge. The jitter moves vertices in parameter space by at most a
    quarter step (so the grid cannot fold) and radially by at most 2% of the tube radius.
    Triangles (i,j), (i+1,j), (i+1,j+1) and (i,j), (i+1,j+1), (i,j+1) are CCW seen from outside
    because d/dtheta x d/dphi points outward."""
    rng = np.random.default_rng(TORUS_SEED)
    i, j = np.meshgrid(np.arange(n_major), np.arange(n_minor), indexing="ij")
    theta = (i + rng.uniform(-0.25, 0.25, i.shape)) * (2 * np.pi / n_major)
    phi = (j + rng.uniform(-0.25, 0.25, j.shape)) * (2 * np.pi / n_minor)
    rr = r * (1.0 + rng.uniform(-0.02, 0.02, i.shape))
    ring = R + rr * np.cos(phi)
    V = np.stack([ring * np.cos(theta), ring * np.sin(theta), rr * np.sin(phi)], axis=-1)
    V = V.reshape(-1, 3)

    def vid(a, b):
        return (a % n_major) * n_minor + (b % n_minor)

    faces = []
    for a in range(n_major):
        for b in range(n_minor):
            v00, v10, v11, v01 = vid(a, b), vid(a + 1, b), vid(a + 1, b + 1), vid(a, b + 1)
            faces.append((v00, v10, v11))
            faces.append((v00, v11, v01))
    return V, np.array(faces, dtype=np.int64)


def check_closed_manifold(name: str, V: np.ndarray, F: np.ndarray) -> None:
    """Every directed edge appears exactly once and its reverse exactly once."""
    directed = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    uniq, counts = np.unique(directed, axis=0, return_counts=True)
    assert counts.max() == 1, f"{name}: a directed edge is used twice (inconsistent orientation)"
    rev = {tuple(e) for e in uniq[:, ::-1]}
    assert rev == {tuple(e) for e in uniq}, f"{name}: the surface has a boundary"
    assert signed_volume(V, F) > 0, f"{name}: faces are not oriented outward"


# --------------------------------------------------------------------------------------------
# libigl reference values
# --------------------------------------------------------------------------------------------


def coo(M) -> dict[str, np.ndarray]:
    M = sp.csr_matrix(M, dtype=np.float64)
    M.sum_duplicates()
    M.eliminate_zeros()
    M.sort_indices()
    C = M.tocoo()
    order = np.lexsort((C.col, C.row))
    return {
        "rows": np.ascontiguousarray(C.row[order], dtype=np.int64),
        "cols": np.ascontiguousarray(C.col[order], dtype=np.int64),
        "vals": np.ascontiguousarray(C.data[order], dtype=np.float64),
    }


def rel(err: float, scale: float) -> float:
    return err / scale if scale > 0 else err


def compute(name: str, V: np.ndarray, F: np.ndarray) -> tuple[dict, dict]:
    nv, nf = len(V), len(F)
    L = sp.csr_matrix(igl.cotmatrix(V, F))
    G = sp.csr_matrix(igl.grad(V, F))
    dblA = np.asarray(igl.doublearea(V, F), dtype=np.float64).reshape(-1)
    Mb = sp.csr_matrix(igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_BARYCENTRIC))
    Mv = sp.csr_matrix(igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI))
    N = np.asarray(igl.per_face_normals(V, F, np.array([np.nan, np.nan, np.nan])), dtype=np.float64)

    # ---- shapes and finiteness
    assert L.shape == (nv, nv) and G.shape == (3 * nf, nv), (L.shape, G.shape)
    assert dblA.shape == (nf,) and N.shape == (nf, 3)
    assert Mb.shape == (nv, nv) and Mv.shape == (nv, nv)
    for what, arr in [("L", L.data), ("G", G.data), ("dblA", dblA), ("N", N),
                      ("Mb", Mb.data), ("Mv", Mv.data)]:
        assert np.all(np.isfinite(arr)), f"{name}: {what} has non-finite entries (degenerate faces?)"
    assert (Mb - sp.diags(Mb.diagonal())).count_nonzero() == 0, f"{name}: Mb not diagonal"
    assert (Mv - sp.diags(Mv.diagonal())).count_nonzero() == 0, f"{name}: Mv not diagonal"
    mb, mv = Mb.diagonal(), Mv.diagonal()

    # ---- the checks that catch broken numpy/scipy/libigl combinations
    assert G.count_nonzero() > 0 and abs(G).max() > 0, f"{name}: grad is all zeros"
    lmax = abs(L).max()
    assert lmax > 0, f"{name}: cotmatrix is all zeros"
    K = (G.T @ sp.diags(np.tile(dblA / 2.0, 3)) @ G + L).tocsr()
    k_err = rel(abs(K).max() if K.nnz else 0.0, lmax)
    assert k_err <= CHECK_TOL, f"{name}: G^T diag(tile(dblA/2,3)) G != -L (rel err {k_err:.3e})"

    # The surface gradient of the linear field x -> a.x + b on a face is the part of a in the
    # face's plane, a - (a.n) n, with n the face's unit normal (computed here without libigl).
    e1, e2 = V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]
    cr = np.cross(e1, e2)
    n_own = cr / np.linalg.norm(cr, axis=1)[:, None]
    # Round-off in G f grows like |f| / (height of the face), so each face's error is measured
    # against |a| * max(1, R_f / h_f), R_f the distance of its corners from the mesh centre and
    # h_f its smallest height; for well-shaped faces near the origin this is the plain error.
    rng = np.random.default_rng(7)
    a, b = rng.normal(size=3), rng.normal()
    Vc = V - V.mean(axis=0)
    g = (G @ (Vc @ a + b)).reshape(3, nf).T  # blocked layout: all x rows, then y, then z
    expected = a[None, :] - (n_own @ a)[:, None] * n_own
    longest = np.max([np.linalg.norm(V[F[:, k]] - V[F[:, (k + 1) % 3]], axis=1)
                      for k in range(3)], axis=0)
    cond = np.maximum(1.0, np.linalg.norm(Vc[F], axis=2).max(axis=1) / (dblA / longest))
    g_err = float((np.abs(g - expected).max(axis=1) / (np.abs(a).max() * cond)).max())
    assert g_err <= CHECK_TOL, f"{name}: grad of a linear field is not its gradient ({g_err:.3e})"

    row_sum = rel(np.abs(np.asarray(L.sum(axis=1))).max(), lmax)
    assert row_sum <= CHECK_TOL, f"{name}: cotmatrix rows do not sum to 0 ({row_sum:.3e})"
    sym = rel(abs(L - L.T).max() if (L - L.T).nnz else 0.0, lmax)
    assert sym <= CHECK_TOL, f"{name}: cotmatrix not symmetric ({sym:.3e})"
    area = dblA.sum() / 2.0
    for what, m in [("barycentric", mb), ("voronoi", mv)]:
        e = abs(m.sum() - area) / area
        assert e <= CHECK_TOL, f"{name}: {what} mass does not sum to the area ({e:.3e})"
    n_err = np.abs(np.linalg.norm(N, axis=1) - 1.0).max()
    assert n_err <= CHECK_TOL, f"{name}: normals are not unit ({n_err:.3e})"
    da_err = np.abs(np.linalg.norm(cr, axis=1) - dblA).max() / dblA.max()
    assert da_err <= CHECK_TOL, f"{name}: doublearea != |e1 x e2| ({da_err:.3e})"
    nd_err = np.abs(n_own - N).max()
    assert nd_err <= CHECK_TOL, f"{name}: normals are not (v1-v0)x(v2-v0) normalized ({nd_err:.3e})"

    checks = {"GtAG_plus_L": k_err, "grad_linear": g_err, "L_row_sum": row_sum,
              "normals_unit": n_err}

    tensors: dict[str, np.ndarray] = {
        "V": np.ascontiguousarray(V, dtype=np.float64),
        "F": np.ascontiguousarray(F, dtype=np.int64),
        "doublearea": np.ascontiguousarray(dblA),
        "massmatrix_barycentric": np.ascontiguousarray(mb, dtype=np.float64),
        "massmatrix_voronoi": np.ascontiguousarray(mv, dtype=np.float64),
        "per_face_normals": np.ascontiguousarray(N),
    }
    for key, M in [("cotmatrix", L), ("grad", G)]:
        for part, arr in coo(M).items():
            tensors[f"{key}.{part}"] = arr
    meta = {
        "cotmatrix.shape": f"{nv},{nv}",
        "grad.shape": f"{3 * nf},{nv}",
        "grad.layout": "blocked: row d*#F + f (d = 0,1,2 for x,y,z)",
        "num_vertices": str(nv),
        "num_faces": str(nf),
    }
    return tensors, {**meta, **{f"check.{k}": f"{v:.3e}" for k, v in checks.items()}}


def versions() -> dict[str, str]:
    return {f"version.{p}": importlib.metadata.version(p)
            for p in ("libigl", "numpy", "scipy", "safetensors")}


def canonical_header(data: bytes) -> bytes:
    """safetensors keeps the metadata in a hash map, so the JSON header's key order changes from
    run to run; rewrite it with sorted keys (offsets are relative to the data section, so they
    stay valid) to make the output byte-for-byte reproducible."""
    n = int.from_bytes(data[:8], "little")
    header = json.loads(data[8 : 8 + n])
    text = json.dumps(header, sort_keys=True, separators=(",", ":")).encode("utf-8")
    text += b" " * (-len(text) % 8)
    return len(text).to_bytes(8, "little") + text + data[8 + n :]


def write_golden(name: str, tensors: dict, meta: dict) -> Path:
    # safetensors.numpy.save_file writes to a path; go through a temporary file so the bytes
    # can be gzipped deterministically (mtime 0, no file name in the header).
    tmp = OUT / f".{name}.golden.safetensors.tmp"
    save_file(tensors, str(tmp), metadata=meta)
    data = canonical_header(tmp.read_bytes())
    tmp.unlink()
    plain = OUT / f"{name}.golden.safetensors"
    gz = OUT / f"{name}.golden.safetensors.gz"
    if len(data) > GZIP_THRESHOLD:
        buf = io.BytesIO()
        with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0, compresslevel=9) as f:
            f.write(data)
        target, stale, data = gz, plain, buf.getvalue()
    else:
        target, stale = plain, gz
    stale.unlink(missing_ok=True)
    if not target.exists() or target.read_bytes() != data:
        target.write_bytes(data)
    return target


def main() -> int:
    OUT.mkdir(parents=True, exist_ok=True)
    ver = versions()
    print("versions:", ", ".join(f"{k[8:]} {v}" for k, v in ver.items()))

    generated = {"tetrahedron": tetrahedron(), "torus": torus()}
    comments = {
        "tetrahedron": "regular tetrahedron, CCW outward; generated by scripts/golden/make_golden.py",
        "torus": f"jittered 72x70 torus (seed {TORUS_SEED}), CCW outward; "
                 "generated by scripts/golden/make_golden.py",
    }
    for name, (V, F) in generated.items():
        check_closed_manifold(name, V, F)
        write_obj(OUT / f"{name}.obj", V, F, comments[name])

    skipped = []
    for name in MESHES:
        path = OUT / f"{name}.obj"
        if not path.exists():
            skipped.append(name)
            continue
        raw = path.read_bytes()
        V, F = read_obj(path)
        if name in generated:
            gV, gF = generated[name]
            assert np.array_equal(V, gV) and np.array_equal(F, gF), f"{name}: OBJ round trip"
        tensors, meta = compute(name, V, F)
        meta.update(ver)
        meta["mesh_file"] = f"assets/golden/{path.name}"
        meta["mesh_sha256"] = hashlib.sha256(raw).hexdigest()
        target = write_golden(name, tensors, meta)
        checks = ", ".join(f"{k[6:]} {v}" for k, v in meta.items() if k.startswith("check."))
        print(f"{name}: V={len(V)} F={len(F)} -> {target.name} "
              f"({target.stat().st_size} bytes); checks: {checks}")
    if skipped:
        print("skipped (OBJ missing, export it into assets/golden/ and re-run):", ", ".join(skipped))
    return 0


if __name__ == "__main__":
    sys.exit(main())
