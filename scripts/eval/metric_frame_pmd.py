#!/usr/bin/env python3
"""Body benchmark PMD in the bodies' metric frame (square metres), from `cargo xtask eval-body`'s
results.json and the benchmark's identity files.

PMD is a mean squared distance, so a figure in an identity's unit-cube frame times the square of
the template's largest bounding-box extent is the figure in the template's own frame; the
benchmark stores decimetres (anny's metres × 10). Prints, per row of the results (the Jacobian
transfers of unseen and of training poses, no transfer), the mean over identities, over the
close ones (spread < 0.1) and over the wide ones, ×10⁻³ m², and the extents' range. Needs numpy;
not run by CI:

    python scripts/eval/metric_frame_pmd.py target/body-benchmark-reduced target/eval-body/results.json

The identity files are npr's .poseset caches, read by pose_cache.py beside this script.
"""
import json
import sys

import numpy as np

from pose_cache import read_cache


def extent_metres(path):
    v, _ = read_cache(path, "; give the benchmark folder")
    return (v.max(0) - v.min(0)).max() / 10.0


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    benchmark, results = sys.argv[1], sys.argv[2]
    report = json.load(open(results))
    identities = report["identities"]
    extents = {i["name"]: extent_metres(f"{benchmark}/{i['name']}.poseset") for i in identities}
    for key in ["jacobian", "seen_jacobian", "vertex", "seen_vertex", "no_transfer", "seen_no_transfer"]:
        groups = {"close": [], "wide": []}
        for i in identities:
            entry = i.get(key)
            if entry is None:
                continue
            pmd = (entry[0] if isinstance(entry, list) else entry)["pmd"]
            groups["close" if i["spread"] < 0.1 else "wide"].append(pmd * extents[i["name"]] ** 2)
        every = groups["close"] + groups["wide"]
        if every:
            print(
                f"{key}: all {1e3 * np.mean(every):.4f}, close {1e3 * np.mean(groups['close']):.4f}, "
                f"wide {1e3 * np.mean(groups['wide']):.4f} ×10⁻³ m² ({len(every)} identities)"
            )
    e = list(extents.values())
    print(f"largest extents {min(e):.2f}–{max(e):.2f} m, mean {np.mean(e):.2f} m")


if __name__ == "__main__":
    main()
