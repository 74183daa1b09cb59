#!/usr/bin/env bash
# Type-checks and lints npr-nets and npr-poisson with their `cuda` cargo feature on a machine that
# has neither a CUDA toolkit nor a GPU (see docs/cuda.md).
#
# It builds a minimal CUDA 13.0 toolkit from NVIDIA's PyPI wheels under target/ (toolkit.sh),
# because candle-kernels' build script runs nvcc even for `cargo check`: it compiles candle's
# kernels to PTX and a static library. Then it runs `cargo check` and `cargo clippy -D warnings`
# for both crates, at low priority, in a separate target directory so the main build cache is
# left alone. Nothing here needs or uses a GPU; build.sh links the `npr` binary.
#
# Usage: scripts/cuda/check.sh            (from anywhere; needs python3 with pip, gcc/g++, cargo)
# Env:   CUDA_COMPUTE_CAP  GPU architecture the kernels are compiled for (default 90 = H100/H200;
#                          set because there is no nvidia-smi to detect it)
#        NICE              nice level for the builds (default 19)
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
export CARGO_TARGET_DIR="$ROOT/target/cuda-check"
# shellcheck source=scripts/cuda/toolkit.sh
. "$ROOT/scripts/cuda/toolkit.sh"

# cudarc takes the CUDA version from `nvcc --version` (candle enables its
# cuda-version-from-build-system feature); candle-kernels finds nvcc on PATH and the architecture
# in CUDA_COMPUTE_CAP. The first run (empty target dir) took 17 min on 2 cores, ~8 of them nvcc.
mkdir -p "$LOGS"
status=0
run() {
    local log
    log="$LOGS/$(echo "$*" | tr -c 'a-z0-9-' '_' | cut -c1-80).log"
    local start=$SECONDS
    if nice -n "$NICE" cargo "$@" >"$log" 2>&1; then
        echo "PASS  cargo $*  ($((SECONDS - start)) s)"
    else
        echo "FAIL  cargo $*  ($((SECONDS - start)) s); first error, full log in $log:"
        grep -m1 -A12 '^error' "$log" || tail -n 20 "$log"
        status=1
    fi
}
echo "== checks (CUDA_COMPUTE_CAP=$CUDA_COMPUTE_CAP, CARGO_TARGET_DIR=$CARGO_TARGET_DIR)"
run check -p npr-poisson --features cuda
run check -p npr-nets --features cuda
run check -p npr-poisson --features cuda --all-targets
run check -p npr-nets --features cuda --all-targets
run clippy -p npr-poisson --features cuda --all-targets -- -D warnings
run clippy -p npr-nets --features cuda --all-targets -- -D warnings
exit "$status"
