#!/usr/bin/env bash
# Trains the paper configuration (`--config paper`, the authors' sizes) on the body benchmark on
# an NVIDIA GPU for a fixed number of steps, and prints steps per second and the held-out PMD
# (on the source and on the embedded default's two other body identities).
#
# It runs from files alone, with no network and no cargo: the GPU machines this project is lent
# reach no package registry. What it needs, all built or generated on a machine that has them:
#   - an `npr` binary built with `--features cuda`: scripts/cuda/build.sh makes one on a machine
#     without CUDA (NPR, default target/cuda-build/release/npr). It loads the CUDA libraries when
#     the GPU is opened: the driver's libcuda.so.1, and cuBLAS, cuBLASLt, cuRAND and NVRTC of
#     CUDA 13 on LD_LIBRARY_PATH (a toolkit install, or the nvidia-* wheels' lib folders);
#   - the body benchmark's training poses (BENCH, default target/body-benchmark-reduced, from
#     `cargo xtask make-body-benchmark --reduced`; only train.poseset is read).
# It checks that the binary can open the GPU before training (`--device` refuses a build without
# CUDA with a message saying so).
#
# Usage: scripts/cuda/train-paper.sh
# Env:   NPR     the CUDA build of npr            (default target/cuda-build/release/npr)
#        BENCH   the benchmark folder             (default target/body-benchmark-reduced)
#        DEVICE  the GPU                          (default cuda:0)
#        STEPS   optimizer steps                  (default 1000)
#        BATCH   poses per step                   (default 1)
#        OUT     the training folder, overwritten (default target/cuda-train-paper)
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
NPR="${NPR:-$ROOT/target/cuda-build/release/npr}"
BENCH="${BENCH:-$ROOT/target/body-benchmark-reduced}"
DEVICE="${DEVICE:-cuda:0}"
STEPS="${STEPS:-1000}"
BATCH="${BATCH:-1}"
OUT="${OUT:-$ROOT/target/cuda-train-paper}"

[ -x "$NPR" ] || { echo "no npr binary at $NPR; build it with scripts/cuda/build.sh (docs/cuda.md) or set NPR" >&2; exit 1; }
[ -f "$BENCH/train.poseset" ] || { echo "no $BENCH/train.poseset; run cargo xtask make-body-benchmark --reduced, or set BENCH" >&2; exit 1; }

echo "== $("$NPR" --version), device $DEVICE, $STEPS steps of batch $BATCH, paper configuration"
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader
start=$(date +%s.%N)
"$NPR" train --train-poses "$BENCH/train.poseset" --config paper --steps "$STEPS" --batch "$BATCH" \
    --device "$DEVICE" --out "$OUT" --fresh --eval-every 0 --checkpoint-every 0 --quiet
end=$(date +%s.%N)

# The last line of the training log holds the final evaluation and the training's own seconds
# (without loading and the final evaluation).
last="$(tail -n 1 "$OUT/train-log.jsonl")"
python3 - "$last" "$STEPS" "$start" "$end" <<'PY'
import json, sys
line, steps, start, end = json.loads(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), float(sys.argv[4])
ev = line["eval"]
print(f"steps per second: {steps / line['train_seconds']:.3f} (training {line['train_seconds']:.1f} s; whole command {end - start:.1f} s)")
print(f"held-out PMD on the source: {ev['reconstruction']['pmd'] * 1e3:.4f} ×10⁻³ ({ev['reconstruction']['count']} poses)")
for t in ev["targets"]:
    print(f"held-out PMD on {t['name']}: {t['transfer']['pmd'] * 1e3:.4f} ×10⁻³ (no transfer {t['no_transfer']['pmd'] * 1e3:.4f})")
PY
