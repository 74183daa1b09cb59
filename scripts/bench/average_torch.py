"""Peer of npr-nets' `parameter_average` bench: one exponential-moving-average update of
tensors shaped like a checkpoint's parameters, in PyTorch, the way its own EMA helper does it
(`torch.optim.swa_utils.get_ema_multi_avg_fn`: one `torch._foreach_lerp_` over all tensors).

Usage: scripts/bench/.venv-torch/bin/python scripts/bench/average_torch.py NETS.safetensors
(for instance a model folder's `nets.safetensors` of the small configuration). Only the shapes
are read from the file's header; the values are random.
"""

import json
import struct
import sys
import time

import torch


def shapes(path):
    with open(path, "rb") as f:
        (n,) = struct.unpack("<Q", f.read(8))
        header = json.loads(f.read(n))
    return [v["shape"] for k, v in header.items() if k != "__metadata__"]


def median_update_seconds(params, shadow, decay, repeats=2000):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        torch._foreach_lerp_(shadow, params, 1.0 - decay)
        times.append(time.perf_counter() - t)
    times.sort()
    return times[len(times) // 2]


def main():
    dims = shapes(sys.argv[1])
    count = sum(int(torch.tensor(d).prod()) if d else 1 for d in dims)
    for threads in (1, 2):
        torch.set_num_threads(threads)
        params = [torch.randn(d) for d in dims]
        shadow = [p.clone() for p in params]
        median = median_update_seconds(params, shadow, 0.999)
        print(
            f"torch {torch.__version__}, {threads} thread(s): {len(dims)} tensors, "
            f"{count} parameters, median update {median * 1e6:.1f} µs"
        )


if __name__ == "__main__":
    main()
