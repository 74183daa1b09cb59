#!/usr/bin/env bash
# npr-geom benchmarks against their peers, in one run on this machine.
# Usage: bash scripts/bench/geom.sh   (creates scripts/bench/.venv-geom on first use)
set -euo pipefail
cd "$(dirname "$0")/../.."
venv=scripts/bench/.venv-geom
if [ ! -x "$venv/bin/python" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q -r scripts/bench/requirements-geom.txt
fi
cargo xtask export-bench-meshes
cargo bench -p npr-geom --bench geom -- --noplot
"$venv/bin/python" scripts/bench/geom_peers.py
lscpu | grep -E 'Model name|^CPU\(s\)'
