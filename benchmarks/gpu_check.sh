#!/usr/bin/env bash
# GPU check of the benchmark (python -m benchmarks.bench, unchanged) on a fresh machine with one
# NVIDIA GPU, from a checkout of this repository.
#
#   bash benchmarks/gpu_check.sh [extra bench flags]      # from anywhere; runs in the repo root
#
# 1. installs the repo (pip install -e '.[test,bench]') and the CUDA 12 build of the same jax
#    version (jax[cuda12]==$JAX_VERSION, default the version this repo was tested with);
# 2. fails early unless JAX sees a GPU;
# 3. runs the benchmark with GPU-sized batches (1, 1024, 8192, 65536; law 1; peers on the CPU
#    at small batches) in about 5 minutes, writing bench-gpu.json and bench-gpu.log to $OUT
#    if set, else to results/. Extra flags are passed on to the bench (later flags win).
#
# Environment:
#   OUT           output folder (default: results/)
#   PYTHON        interpreter (default: python3)
#   JAX_VERSION   jax version to pair with the CUDA extra (default 0.10.2)
#   JAX_CUDA      the jax extra (default cuda12; cuda13 for a CUDA 13 driver stack)
#   WHEELS        offline install: a folder of wheels (pip --no-index --find-links). A machine
#                 without internet needs them carried: jax, jaxlib, jax-cuda12-plugin,
#                 jax-cuda12-pjrt, the nvidia-*-cu12 wheels they require, ml_dtypes, opt_einsum,
#                 optax (+ chex, absl-py, toolz), numpy, scipy, numba, llvmlite, pytest
#                 (fetch them elsewhere with `pip download 'jax[cuda12]==0.10.2' -e '.[test,bench]'`)
#   SKIP_INSTALL  set to 1 when everything is installed already
set -euo pipefail
cd "$(dirname "$0")/.."

PY=${PYTHON:-python3}
OUTDIR=${OUT:-results}
JAX_VERSION=${JAX_VERSION:-0.10.2}
JAX_CUDA=${JAX_CUDA:-cuda12}
mkdir -p "$OUTDIR"

if [ "${SKIP_INSTALL:-0}" != "1" ]; then
    pip_args=(-q install)
    if [ -n "${WHEELS:-}" ]; then
        pip_args+=(--no-index --find-links "$WHEELS")
    fi
    "$PY" -m pip "${pip_args[@]}" -e '.[test,bench]' "jax[${JAX_CUDA}]==${JAX_VERSION}"
fi

"$PY" - <<'EOF'
import sys

import jax

print("jax", jax.__version__, "backend", jax.default_backend(), jax.devices())
if jax.default_backend() != "gpu":
    sys.exit("gpu_check: JAX sees no GPU (is jax[cuda12] installed and a driver present?)")
EOF

nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv || true

export PYTHONUNBUFFERED=1
"$PY" -m benchmarks.bench \
    --batches 1,1024,8192,65536 \
    --laws 1 \
    --numpy-batches 1,64 \
    --numba-batches 1,64,1024 \
    --grad-batches 1024,8192 \
    --out "$OUTDIR/bench-gpu.json" \
    "$@" 2>&1 | tee "$OUTDIR/bench-gpu.log"
