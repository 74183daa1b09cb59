#!/usr/bin/env bash
# Builds the `npr` binary with the `cuda` feature on a machine that has neither a CUDA toolkit
# nor a GPU, for scripts/cuda/train-paper.sh to run on a GPU machine (see docs/cuda.md).
#
# The compiler comes from NVIDIA's PyPI wheels (toolkit.sh, as check.sh). Nothing CUDA is linked:
# candle-core's patch (patches/README.md) makes cudarc load libcuda, cuBLAS, cuBLASLt, cuRAND and
# NVRTC when a GPU is first opened, so the binary starts on any x86_64 Linux machine, runs on its
# CPU, and on a GPU machine needs the NVIDIA driver and those CUDA 13 libraries on
# LD_LIBRARY_PATH. Low priority, own target directory (the main build cache is left alone).
#
# Usage: scripts/cuda/build.sh      (from anywhere; needs python3 with pip, gcc/g++, cargo)
# Env:   CUDA_COMPUTE_CAP  GPU architecture the kernels are compiled for (default 90 = H100/H200)
#        NICE              nice level for the build (default 19)
# Out:   target/cuda-build/release/npr, the log in target/cuda-logs/build-npr.log
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
export CARGO_TARGET_DIR="$ROOT/target/cuda-build"
# shellcheck source=scripts/cuda/toolkit.sh
. "$ROOT/scripts/cuda/toolkit.sh"

# candle-kernels asks the linker for -lcudart (the host code of its MoE kernels). The runtime
# wheel has libcudart.so.13 and libcudart_static.a but no libcudart.so; a one-line linker script
# of that name points -lcudart at the static archive, so the binary needs no CUDA library to
# start (the static runtime itself loads the driver's libcuda when first called). gcc, the
# linker driver, searches LIBRARY_PATH for -l; cargo does not fingerprint it.
mkdir -p "$ROOT/target/cuda-link"
echo "INPUT($TOOLKIT/lib/libcudart_static.a)" >"$ROOT/target/cuda-link/libcudart.so"
export LIBRARY_PATH="$ROOT/target/cuda-link${LIBRARY_PATH:+:$LIBRARY_PATH}"

mkdir -p "$LOGS"
log="$LOGS/build-npr.log"
echo "== cargo build --release -p npr-cli --features cuda (CUDA_COMPUTE_CAP=$CUDA_COMPUTE_CAP, log $log)"
start=$SECONDS
if ! (cd "$ROOT" && nice -n "$NICE" cargo build --release --locked -p npr-cli --features cuda) >"$log" 2>&1; then
    echo "FAIL after $((SECONDS - start)) s; first error:" >&2
    grep -m1 -A12 '^error' "$log" >&2 || tail -n 20 "$log" >&2
    exit 1
fi
bin="$CARGO_TARGET_DIR/release/npr"
echo "built $bin in $((SECONDS - start)) s ($(du -h "$bin" | cut -f1))"
"$bin" --version
echo "== shared libraries it links (no CUDA library is among them; they load when a GPU is opened):"
ldd "$bin"
if ldd "$bin" | grep -E -q 'lib(cuda|cublas|curand|nvrtc|cudart)'; then
    echo "unexpected: the binary links a CUDA library" >&2
    exit 1
fi
