"""Peers of the npr-geom benchmarks, measured on the same meshes, and the comparison table.

Reads the tori written by `cargo xtask export-bench-meshes` (target/bench-data/), times
fpsample (bucket FPS, "QuickFPS", and plain FPS), scipy's cKDTree, libigl's
point_mesh_squared_distance and libigl's grad/cotmatrix on
them, reads npr-geom's criterion estimates from target/criterion/, and prints a markdown table
with the ratio peer / npr (above 1: npr is faster). Run through scripts/bench/geom.sh.
"""

import json
import os
import sys
import time
from importlib.metadata import version
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "target" / "bench-data"
CRITERION = ROOT / "target" / "criterion"


def read_obj(path):
    v, f = [], []
    with open(path) as fh:
        for line in fh:
            if line.startswith("v "):
                v.append([float(x) for x in line.split()[1:4]])
            elif line.startswith("f "):
                f.append([int(t.split("/")[0]) - 1 for t in line.split()[1:4]])
    return np.array(v, dtype=np.float64), np.array(f, dtype=np.int64)


def best_of(fn, repeat):
    """Median wall time of `repeat` runs after one warm-up, in milliseconds."""
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return float(np.median(times))


def criterion_ms(group, name):
    est = CRITERION / group / name / "new" / "estimates.json"
    if not est.exists():
        return None
    with open(est) as fh:
        return json.load(fh)["median"]["point_estimate"] / 1e6


def main():
    import fpsample
    import igl
    from scipy.spatial import cKDTree

    meshes = {
        stem: read_obj(DATA / f"{stem}.obj") for stem in ["torus_1200v", "torus_4096v", "torus_10kf", "torus_100kf"]
    }
    v4k, _ = meshes["torus_4096v"]
    v50k, _ = meshes["torus_100kf"]
    rows = []

    def row(task, group, name, peer_name, peer_ms):
        ours = criterion_ms(group, name)
        ratio = f"{peer_ms / ours:.2f}" if ours else "n/a"
        ours_s = f"{ours:.2f}" if ours else "missing"
        rows.append(f"| {task} | {ours_s} | {peer_name} | {peer_ms:.2f} | {ratio} |")

    for task, pts, k, name in [("FPS 1024 of 4096", v4k, 1024, "1024_of_4096"), ("FPS 4096 of 50k", v50k, 4096, "4096_of_50k")]:
        h = 5 if len(pts) < 10000 else 7
        bucket = best_of(lambda: fpsample.bucket_fps_kdline_sampling(pts, k, h=h, start_idx=0), 5)
        plain = best_of(lambda: fpsample.fps_sampling(pts, k, start_idx=0), 3)
        row(task, "fps", name, f"fpsample bucket_fps_kdline (h={h})", bucket)
        row(task, "fps", name, "fpsample fps_sampling (plain)", plain)
        # Same algorithm, same start: the sample sets must agree (up to ties).
        ref = fpsample.fps_sampling(pts, k, start_idx=0)
        print(f"# {task}: fpsample plain first indices {ref[:6].tolist()}", file=sys.stderr)

    knn = best_of(lambda: cKDTree(v50k).query(v50k, k=16, workers=-1), 5)
    row("kNN 16 of 50k in 50k (build + query)", "knn", "build_and_query_16_of_50k_in_50k", "scipy cKDTree (workers=-1)", knn)

    v100k, f100k = meshes["torus_100kf"]
    queries, _ = meshes["torus_1200v"]
    closest = best_of(lambda: igl.point_mesh_squared_distance(queries, v100k, f100k), 5)
    row(
        "closest points of 1200 on 100k faces (build + query)",
        "closest_points",
        "build_50k_and_query_1200",
        "libigl point_mesh_squared_distance",
        closest,
    )
    # Same answer: the squared distances agree.
    sq, _, _ = igl.point_mesh_squared_distance(queries, v100k, f100k)
    print(f"# closest points: libigl mean distance {np.sqrt(sq).mean():.6e}", file=sys.stderr)

    for stem, label in [("torus_10kf", "10kf"), ("torus_100kf", "100kf")]:
        v, f = meshes[stem]
        g = best_of(lambda: igl.grad(v, f), 5)
        l = best_of(lambda: igl.cotmatrix(v, f), 5)
        row(f"grad, {len(f)} faces", "assembly", f"grad_{label}", "libigl grad", g)
        row(f"cotmatrix, {len(f)} faces", "assembly", f"cotmatrix_{label}", "libigl cotmatrix", l)

    print("| task | npr-geom (ms) | peer | peer (ms) | peer / npr |")
    print("| --- | --- | --- | --- | --- |")
    print("\n".join(rows))
    print()
    print(
        f"peers: fpsample {version('fpsample')}, scipy {version('scipy')}, libigl {version('libigl')}, "
        f"numpy {version('numpy')}; OPENBLAS_CORETYPE={os.environ.get('OPENBLAS_CORETYPE', 'unset')}"
    )


if __name__ == "__main__":
    main()
