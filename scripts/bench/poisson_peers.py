#!/usr/bin/env python3
"""Peers of npr-poisson's sparse Cholesky: factor and solve the exact matrices Rust factors.

Runs the Rust example first (it exports the reduced Poisson matrix L[1.., 1..] of each
benchmark mesh as Matrix Market and times faer on it), then times, in the same run and on the
same matrices:

- scipy.sparse.linalg.splu (SuperLU), with its default COLAMD ordering and in symmetric mode
  (MMD on A^T + A, no pivoting), the usual setting for an SPD matrix;
- CHOLMOD through scikit-sparse (supernodal, its default AMD/METIS ordering choice), when
  importable.

Protocol (both sides): one warm-up run, then the MINIMUM over REPEATS runs, in milliseconds,
of the wall time and of the CPU time of the calling thread (single-threaded steps; other
processes on a shared machine inflate wall time but hardly CPU time); ROUNDS alternating rounds
of Rust and peers, keeping the minimum per figure, so both sides see the same machine load.
Solves use random right-hand sides with 3 and 24 columns (1 and 8 poses of x, y, z). The
peers run single-threaded (OPENBLAS_NUM_THREADS=1, OMP_NUM_THREADS=1), like faer's solve.

Setup (once):
    python3 -m venv scripts/bench/.venv
    apt-get update && apt-get install -y libsuitesparse-dev libopenblas0-pthread
    scripts/bench/.venv/bin/pip install numpy scipy scikit-sparse==0.4.16
    cargo build --release -p npr-poisson --example export_system

Usage:
    scripts/bench/.venv/bin/python scripts/bench/poisson_peers.py [--repeats N] [--out DIR]

Prints a Markdown table with the ratios peer time / faer time (above 1: faer is faster).
"""

import os

# Single-threaded peers by default (set before numpy, scipy and CHOLMOD load their BLAS), so the
# comparison with faer's single-threaded solve is like for like; --threads changes it.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse
import json
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import scipy
import scipy.io
import scipy.sparse
import scipy.sparse.linalg

ROOT = Path(__file__).resolve().parents[2]

try:
    import sksparse
    import sksparse.cholmod as cholmod
except ImportError as e:  # pragma: no cover - optional peer
    cholmod = None
    CHOLMOD_ERROR = str(e)


def best(repeats, f):
    """Minimum wall time in ms over `repeats` runs after a warm-up (CPU time: see best_cpu)."""
    return _best(repeats, f)[0]


def best_cpu(repeats, f):
    """Minimum CPU time of this thread in ms (not inflated by other processes; single-threaded f)."""
    return _best(repeats, f)[1]


def _best(repeats, f):
    f()
    wall, cpu = [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.thread_time()
        f()
        wall.append((time.perf_counter() - t) * 1e3)
        cpu.append((time.thread_time() - c) * 1e3)
    return min(wall), min(cpu)


def blas_libraries():
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return "unknown"
    libs = sorted({line.split()[-1].rsplit("/", 1)[-1] for line in maps.splitlines()
                   if "blas" in line.lower() or "lapack" in line.lower()})
    return ", ".join(libs)


def peers(name, path, repeats):
    a = scipy.io.mmread(path).tocsc()
    n = a.shape[0]
    rng = np.random.default_rng(0)
    rhs = {k: rng.uniform(-1.0, 1.0, size=(n, k)) for k in (3, 24)}
    out = {"n": n}

    def both(key, f):
        out[key], out[key.replace("_ms", "_cpu_ms")] = _best(repeats, f)

    both("splu_factor_ms", lambda: scipy.sparse.linalg.splu(a))
    lu = scipy.sparse.linalg.splu(a)
    for k, b in rhs.items():
        both(f"splu_solve{k}_ms", lambda b=b: lu.solve(b))
    sym = dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
    both("splu_sym_factor_ms", lambda: scipy.sparse.linalg.splu(a, **sym))
    lus = scipy.sparse.linalg.splu(a, **sym)
    for k, b in rhs.items():
        both(f"splu_sym_solve{k}_ms", lambda b=b: lus.solve(b))
    out["splu_sym_nnz"] = int(lus.L.nnz)
    x = lus.solve(rhs[3])
    out["splu_sym_residual"] = float(np.abs(rhs[3] - a @ x).max() / np.abs(rhs[3]).max())

    if cholmod is not None:
        both("cholmod_analyze_factor_ms", lambda: cholmod.cholesky(a))
        f = cholmod.cholesky(a)
        both("cholmod_factor_ms", lambda: f.cholesky_inplace(a))
        for k, b in rhs.items():
            both(f"cholmod_solve{k}_ms", lambda b=b: f.solve_A(b))
        x = f.solve_A(rhs[3])
        out["cholmod_residual"] = float(np.abs(rhs[3] - a @ x).max() / np.abs(rhs[3]).max())
        out["cholmod_factor_nnz"] = int(f.L().nnz)
    print(f"{name}: {json.dumps(out)}", file=sys.stderr)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--out", type=Path, default=ROOT / "target" / "poisson-peers")
    parser.add_argument("--skip-rust", action="store_true", help="reuse OUT/rust.json and the .mtx files")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rust, results = {}, {}

    def keep_min(into, new):
        for name, figures in new.items():
            if not isinstance(figures, dict):
                into[name] = figures
                continue
            into.setdefault(name, {})
            for key, value in figures.items():
                old = into[name].get(key)
                if isinstance(value, float) and key.endswith("_ms") and old is not None:
                    into[name][key] = min(old, value)
                else:
                    into[name][key] = value

    for _ in range(args.rounds):
        if not args.skip_rust:
            exe = ROOT / "target" / "release" / "examples" / "export_system"
            subprocess.run([str(exe), str(args.out), str(args.repeats)], check=True)
        keep_min(rust, json.loads((args.out / "rust.json").read_text()))
        meshes = [k for k in rust if isinstance(rust[k], dict)]
        keep_min(results, {name: peers(name, args.out / f"{name}.mtx", args.repeats) for name in meshes})
    meshes = [k for k in rust if isinstance(rust[k], dict)]

    print(f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
          f"scikit-sparse {getattr(sksparse, '__version__', 'n/a') if cholmod else 'unavailable: ' + CHOLMOD_ERROR}, "
          f"BLAS loaded: {blas_libraries()}, OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, "
          f"rayon threads {rust['threads']}, min over {args.repeats} runs")
    print()
    print("CPU time of the calling thread, ms (minimum):")
    print()
    print("| mesh (n) | step | faer | CHOLMOD | CHOLMOD / faer | splu (symmetric) | splu (COLAMD) |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: |")
    rows = [
        ("analyze + factor", "analyze_factor", "cholmod_analyze_factor", "splu_sym_factor", "splu_factor"),
        ("numeric factor", "factor", "cholmod_factor", None, None),
        ("solve, 3 rhs", "solve3", "cholmod_solve3", "splu_sym_solve3", "splu_solve3"),
        ("solve, 24 rhs", "solve24", "cholmod_solve24", "splu_sym_solve24", "splu_solve24"),
    ]

    def table(suffix):
        for name in meshes:
            r, p = rust[name], results[name]
            for label, rk, ck, s1, s2 in rows:
                faer = r[rk + suffix]
                cells = [f"{faer:.2f}"]
                chol = p.get(ck + suffix) if ck else None
                cells.append(f"{chol:.2f}" if chol is not None else "–")
                cells.append(f"{chol / faer:.2f}" if chol is not None else "–")
                for key in (s1, s2):
                    cells.append(f"{p[key + suffix]:.2f}" if key and key + suffix in p else "–")
                print(f"| {name} ({r['n']}) | {label} | " + " | ".join(cells) + " |")

    table("_cpu_ms")
    print()
    print("Wall time, ms (minimum):")
    print()
    print("| mesh (n) | step | faer | CHOLMOD | CHOLMOD / faer | splu (symmetric) | splu (COLAMD) |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: |")
    table("_ms")
    print()
    print("| mesh | factor nnz: faer | CHOLMOD | splu (symmetric, L) |")
    print("| --- | ---: | ---: | ---: |")
    for name in meshes:
        r, p = rust[name], results[name]
        print(f"| {name} | {r['factor_nnz']} ({'supernodal' if r['supernodal'] else 'simplicial'}) | "
              f"{p.get('cholmod_factor_nnz', '–')} | {p['splu_sym_nnz']} |")
    print()
    print("| mesh | faer pipeline J → V, 1 pose: 2 threads / 1 thread (wall) | 8 poses: 2 threads / 1 thread (wall) | faer residual | splu residual | CHOLMOD residual |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for name in meshes:
        r, p = rust[name], results[name]
        print(f"| {name} | {r['pipeline1_ms']:.2f} / {r['pipeline1_1thread_ms']:.2f} | "
              f"{r['pipeline8_ms']:.2f} / {r['pipeline8_1thread_ms']:.2f} | {r['residual']:.1e} | "
              f"{p['splu_sym_residual']:.1e} | {p.get('cholmod_residual', float('nan')):.1e} |")


if __name__ == "__main__":
    main()
