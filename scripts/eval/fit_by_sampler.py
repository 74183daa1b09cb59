"""How well a model of the embedded body fits its own training poses, per pose sampler, next to
the unseen poses of the same samplers (docs/results.md, "The out-of-distribution ratio is a
fitting ratio").

    python3 scripts/eval/fit_by_sampler.py MODEL_DIR [--npr target/release/npr] [--main 128]

Runs `npr transfer` from the model's source onto the source itself for the embedded training
poses (assets/body/train.poseset.gz: the main sampler's `--main` poses first, then the wide
sampler's), the held-out poses (test-source, main sampler) and the out-of-distribution poses
(ood-source, wide sampler), and prints each set's PMD as the training log computes it
(npr-eval: both meshes centred on their bounding-box centres, the mean over vertices and
coordinates of the squared difference, in the unit-cube frame of the source template) with its
no-transfer PMD. Needs numpy.
"""

import argparse
import pathlib
import subprocess
import tempfile

import numpy as np

from pose_cache import read_cache

ASSETS = pathlib.Path("assets/body")


def read_obj(path):
    return np.array(
        [[float(x) for x in line.split()[1:4]] for line in open(path) if line.startswith("v ")]
    )


def pmd(predicted, reference, scale):
    """npr_eval::VertexErrors::pmd in a frame scaled by `scale`."""
    p = predicted - (predicted.min(0) + predicted.max(0)) / 2
    r = reference - (reference.min(0) + reference.max(0)) / 2
    return float(((p - r) ** 2).mean()) * scale * scale


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("model")
    parser.add_argument("--npr", default="target/release/npr")
    parser.add_argument("--main", type=int, default=128, help="main-sampler poses first in train")
    args = parser.parse_args()

    template, _ = read_cache(ASSETS / "train.poseset.gz")
    # The unit-cube frame: the template's largest bounding-box extent becomes 1.
    scale = 1.0 / float((template.max(0) - template.min(0)).max())
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in ["train", "test-source", "ood-source"]:
            subprocess.run(
                [args.npr, "transfer", "--model", args.model,
                 "--source", str(ASSETS / f"{name}.poseset.gz"),
                 "--target", str(ASSETS / "train.poseset.gz"), "--out", f"{tmp}/{name}"],
                check=True, stdout=subprocess.DEVNULL,
            )
            _, poses = read_cache(ASSETS / f"{name}.poseset.gz")
            out = pathlib.Path(tmp) / name / "train" / name
            errors = np.array(
                [pmd(read_obj(out / f"{name}_pose_{i}.obj"), poses[i], scale)
                 for i in range(len(poses))]
            )
            rest = np.array([pmd(template, p, scale) for p in poses])
            if name == "train":
                m = args.main
                rows.append(("training, main", errors[:m], rest[:m]))
                rows.append(("training, wide", errors[m:], rest[m:]))
            else:
                sampler = "main" if name == "test-source" else "wide"
                rows.append((f"unseen ({name}), {sampler}", errors, rest))
    print("PMD x1e-3, unit-cube frame")
    print(f"{'poses':<28} {'count':>5} {'PMD':>8} {'no transfer':>12} {'relative':>9}")
    for label, errors, rest in rows:
        print(f"{label:<28} {len(errors):>5} {1e3 * errors.mean():>8.4f} "
              f"{1e3 * rest.mean():>12.4f} {100 * errors.mean() / rest.mean():>8.3f}%")
    (_, tm, rm), (_, tw, rw), (_, um, _), (_, uw, _) = rows
    print(f"wide / main: training {tw.mean() / tm.mean():.2f}x (no transfer "
          f"{rw.mean() / rm.mean():.2f}x), unseen {uw.mean() / um.mean():.2f}x; generalization "
          f"gap main {100 * (um.mean() / tm.mean() - 1):+.0f}%, wide "
          f"{100 * (uw.mean() / tw.mean() - 1):+.0f}%")


if __name__ == "__main__":
    main()
