#!/usr/bin/env bash
# npr-nets g and h in candle against the same architecture in PyTorch, in one run.
# Usage: bash scripts/bench/nets.sh            (creates scripts/bench/.venv-torch on first use)
#   RUNS="2:wall 1:cpu"  passes to make, THREADS:CLOCK each, both sides alike: THREADS is
#       candle's RAYON_NUM_THREADS and PyTorch's torch.set_num_threads; CLOCK is wall (wall
#       time) or cpu (CPU time of all the process's threads: criterion with NPR_NETS_CPU_TIME,
#       time.process_time in Python; not inflated when other jobs hold the cores). Default: 2
#       threads (this machine's core count) on wall time, then 1 thread on CPU time.
#   OUT=target/nets-bench  where the results go (emptied first).
#   Anything else in the environment reaches both sides, e.g. GLIBC_TUNABLES for malloc.
#   MIMALLOC_PURGE_DELAY defaults to -1 here: the candle bench links mimalloc, and -1 (freed
#       memory kept, not handed back to the OS) is what `npr` and `xtask` set for themselves
#       (crates/npr-cli/src/allocator.rs), so the bench times what the binaries run. PyTorch
#       does not use mimalloc. MIMALLOC_PURGE_DELAY=1000 gives mimalloc v3's own default.
# For every pass and every (configuration, mesh) pair it runs the candle criterion bench
# (`cargo bench -p npr-nets --bench nets`, built once, filtered to that pair, saved as criterion
# baseline t<threads>-<clock>) and then scripts/bench/nets_torch.py on the same pair, so both
# sides of a row are measured within minutes of each other; `uptime` is printed before every
# step. Before timing, nets_torch.py loads the bench's candle weights and checks that it computes
# the same outputs and gradients (`check`). Ends with one table per pass: PyTorch / candle
# medians, above 1 means candle is faster. Results: $OUT/criterion and $OUT/t<threads>-<clock>.
set -euo pipefail
cd "$(dirname "$0")/../.."
root=$PWD
export MIMALLOC_PURGE_DELAY="${MIMALLOC_PURGE_DELAY:--1}"
venv=scripts/bench/.venv-torch
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    # PyPI's Linux torch wheel is the CUDA build; it runs on the CPU but needs its nvidia-* wheels.
    "$venv/bin/pip" install -q torch==2.15.0 numpy==2.4.6 scipy==1.17.1
fi
py="$venv/bin/python"
out=${OUT:-target/nets-bench}
rm -rf "$out"
mkdir -p "$out"
load() { echo "[load $1] $(uptime)"; }

load start
# Build once and run that binary throughout (as `cargo bench` would: from the package folder,
# with --bench), so edits made elsewhere in the work tree during the run change nothing.
exe=$(cargo bench -p npr-nets --bench nets --no-run --message-format=json \
    | "$py" -c 'import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m["target"]["name"] == "nets" and m.get("executable"):
        print(m["executable"])')
cp "$exe" "$out/nets-bench"
bench() { (cd crates/npr-nets && CRITERION_HOME="$root/$out/criterion" "$root/$out/nets-bench" --bench "$@"); }
NPR_NETS_PEER_DIR="$root/$out/peer" bench --noplot '^$'
"$py" scripts/bench/nets_torch.py check --peer-dir "$out/peer"

runs=${RUNS:-2:wall 1:cpu}
for run in $runs; do
    t=${run%%:*} clock=${run#*:} name=t${run/:/-}
    for config in small default; do
        for faces in 2k 14k; do
            load "candle $name $config $faces"
            (
                export RAYON_NUM_THREADS="$t"
                if [ "$clock" = cpu ]; then export NPR_NETS_CPU_TIME=1; fi
                bench --noplot --save-baseline "$name" "^nets_$config/.*_$faces\$"
            )
            load "torch $name $config $faces"
            "$py" scripts/bench/nets_torch.py time --config "$config" --faces "$faces" \
                --threads "$t" --clock "$clock" --out "$out/$name/${config}_$faces.json"
        done
    done
done
load end

for run in $runs; do
    name=t${run/:/-}
    echo
    echo "threads: ${run%%:*}, clock: ${run#*:}"
    "$py" scripts/bench/nets_torch.py report --results "$out/$name" --criterion "$out/criterion" \
        --baseline "$name"
done
echo
lscpu | grep -E 'Model name|^CPU\(s\)'
"$py" -c 'import torch, numpy, scipy; print("torch", torch.__version__, "numpy", numpy.__version__, "scipy", scipy.__version__)'
grep -A1 -E '^name = "candle-(core|nn)"' Cargo.lock | grep version | head -2
