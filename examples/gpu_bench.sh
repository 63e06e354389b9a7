#!/usr/bin/env bash
# Throughput of dshaft on a GPU: the bonded FCC block at 256k, 1M and 4M particles,
# generic and stencil paths, float32 and float64 (``dshaft bench`` section 1).
#
# Usage: bash examples/gpu_bench.sh [OUTPUT_DIR]
# Installs a CUDA build of jax when an NVIDIA driver is present, then runs the
# benchmark with a hard limit of 8 minutes. Results: OUTPUT_DIR/gpu_bench.json
# (and the human-readable table on stdout). Without a GPU it says so and runs the
# same sizes on the CPU only if DSHAFT_BENCH_ALLOW_CPU=1.
set -euo pipefail

out_dir="${1:-gpu_bench_out}"
mkdir -p "$out_dir"
repo_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"

if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1; then
    nvidia-smi -L
    # CUDA 12 wheels of jaxlib with their CUDA libraries from PyPI.
    python -m pip install --quiet "jax[cuda12]>=0.10,<0.11"  # the series pyproject pins
else
    echo "gpu_bench: no NVIDIA GPU found (nvidia-smi missing or failing)" >&2
    if [[ "${DSHAFT_BENCH_ALLOW_CPU:-0}" != "1" ]]; then
        exit 1
    fi
fi
python -m pip install --quiet -e "$repo_root"

# One process holds the GPU: no preallocation, so XLA's memory figures are honest
# and large grids are not refused by the 75 % default pool.
export XLA_PYTHON_CLIENT_PREALLOCATE=false
python - <<'PY'
import jax
devices = jax.devices()
print("jax", jax.__version__, "devices:", devices)
if devices[0].platform != "gpu":
    print("gpu_bench: warning: jax sees no GPU; the numbers below are CPU numbers")
PY

# Section 1 only, 256k to 4M particles (cells 40^3, 63^3, 100^3 cubic cells);
# 8 minutes in all, compile included.
timeout 480 dshaft bench --sections 1 --sizes 256000,1000000,4000000 --json \
    > "$out_dir/gpu_bench.json" || status=$?
status="${status:-0}"
if [[ "$status" == "124" ]]; then
    echo "gpu_bench: stopped at the 8-minute limit; partial output in $out_dir" >&2
fi
python - "$out_dir/gpu_bench.json" <<'PY' || true
import json, sys
try:
    res = json.load(open(sys.argv[1]))
except Exception as exc:  # a run cut short leaves no complete JSON
    print("gpu_bench: no complete JSON:", exc)
    sys.exit(0)
for row in res["1"]["rows"]:
    print(f"{row['particles']:>9} {row['dtype']} {row['path']:>7} "
          f"{row['particle_steps_per_s'] / 1e6:9.1f} M particle-steps/s "
          f"{(row['memory_mb'] or 0):8.0f} MB")
PY
exit "$status"
