# Sourced by check.sh and build.sh: assembles a minimal CUDA 13.0 toolkit (nvcc, cicc/NVVM, the C
# runtime headers, the CUDA runtime headers, CCCL) from NVIDIA's PyPI wheels under target/, and
# puts it on PATH with CUDA_HOME, CUDA_ROOT and CUDA_PATH set and CUDA_COMPUTE_CAP defaulted to 90
# (H100/H200; there is no nvidia-smi to detect it). candle-kernels' build script runs nvcc for
# every build with the `cuda` feature, `cargo check` included. Expects ROOT (the workspace);
# sets LOGS (where the scripts write their cargo logs) and NICE (their nice level, default 19).
LOGS="$ROOT/target/cuda-logs"
NICE="${NICE:-19}"
WHEELS="$ROOT/target/cuda-wheels"
TOOLKIT="$ROOT/target/cuda-toolkit"
export CUDA_COMPUTE_CAP="${CUDA_COMPUTE_CAP:-90}"

# CUDA 13.0: the CUDA 12 nvcc wheel (nvidia-cuda-nvcc-cu12, up to 12.9.86) ships only ptxas, NVVM
# and headers, not the nvcc driver, cicc or cudafe++; the CUDA 13 wheels ship all of them. 13.0 is
# within cudarc 0.19.10's supported versions (11.4 to 13.4; 13.5 would make its build script panic).
# "package==version sha256" per line.
PINNED="
nvidia-cuda-nvcc==13.0.88 56fe502eb77625a12f25172caa3cdddb4e4c8ba2c8c17dba44b164761b380f03
nvidia-cuda-crt==13.0.88 2c8043c7c9e02492716426e9919fc78d2c5b3b2a7a768a88e952676b08aa55a4
nvidia-nvvm==13.0.88 c5f41ffeb6466944a026dfa5317d7d85355c119bbec279205d22f1869d1054e0
nvidia-cuda-runtime==13.0.96 7f82250d7782aa23b6cfe765ecc7db554bd3c2870c43f3d1821f1d18aebf0548
nvidia-cuda-cccl==13.0.85 e0da7ad981f3a8aff08241b5bfc1af868742a63e2762f53a5171c492ef242649
"

echo "== downloading pinned CUDA wheels into $WHEELS"
mkdir -p "$WHEELS"
specs=()
while read -r spec _; do
    [ -n "$spec" ] && specs+=("$spec")
done <<<"$PINNED"
# --platform/--python-version pick the x86_64 Linux wheels whatever the local interpreter is.
python3 -m pip download --quiet --no-deps --only-binary=:all: \
    --platform manylinux2014_x86_64 --platform manylinux_2_17_x86_64 --python-version 3.11 \
    --dest "$WHEELS" "${specs[@]}"

echo "== verifying wheel checksums"
while read -r spec sha; do
    [ -n "$spec" ] || continue
    name="${spec%%==*}"
    version="${spec##*==}"
    wheel=("$WHEELS/${name//-/_}-${version}-"*.whl)
    [ -f "${wheel[0]}" ] || { echo "missing wheel for $spec" >&2; exit 1; }
    echo "$sha  ${wheel[0]}" | sha256sum --check --quiet
done <<<"$PINNED"

stamp="$(printf '%s' "$PINNED" | sha256sum | cut -d' ' -f1)"
if [ "$(cat "$TOOLKIT/.npr-stamp" 2>/dev/null)" != "$stamp" ]; then
    echo "== unpacking into $TOOLKIT"
    rm -rf "$TOOLKIT" "$TOOLKIT.unpack"
    mkdir -p "$TOOLKIT.unpack"
    for wheel in "$WHEELS"/*.whl; do
        case "$(basename "$wheel")" in nvidia_cuda_nvcc-13.0.88-*|nvidia_cuda_crt-13.0.88-*|\
            nvidia_nvvm-13.0.88-*|nvidia_cuda_runtime-13.0.96-*|nvidia_cuda_cccl-13.0.85-*)
            python3 -m zipfile -e "$wheel" "$TOOLKIT.unpack/" ;;
        esac
    done
    # The CUDA 13 wheels all install into nvidia/cu13, already laid out as a toolkit:
    # bin/ (nvcc, nvcc.profile, cudafe++, fatbinary, nvlink, ptxas), nvvm/bin/cicc, include/
    # (with include/cccl, which nvcc.profile adds), lib/.
    mv "$TOOLKIT.unpack/nvidia/cu13" "$TOOLKIT"
    rm -rf "$TOOLKIT.unpack"
    ln -s lib "$TOOLKIT/lib64"   # where cudaforge (candle-kernels) and cudarc look
    chmod +x "$TOOLKIT"/bin/* "$TOOLKIT"/nvvm/bin/*   # zipfile drops the mode bits
    echo "$stamp" >"$TOOLKIT/.npr-stamp"
fi

export PATH="$TOOLKIT/bin:$PATH"
export CUDA_HOME="$TOOLKIT" CUDA_ROOT="$TOOLKIT" CUDA_PATH="$TOOLKIT"
nvcc --version | tail -n 2

