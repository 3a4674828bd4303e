#!/usr/bin/env bash
# Propagation and train-step benchmarks on one GPU, in about 5 minutes; results in $OUT (default
# benchmarks/results/gpu). Run from anywhere:  bash benchmarks/gpu.sh [OUT]
#
# Needs a Python with jax (CUDA build), flax, optax, numpy and a CUDA torch (the reference runs on the
# GPU too, so the side-by-side comparison is like for like); the repository is used in place via
# PYTHONPATH, nothing is installed. Each stage has its own time limit, so a slow stage cannot eat the
# next one's budget; a stage that hits its limit leaves its log (and no table) behind.
#   stage 1 (<= 160 s): propagation, sizes 120x160 / 228x304 / 480x640, JAX vs torch on cuda, fwd and
#                       fwd+bwd (no sweeps, no CPU part breakdown: run bench_propagation.py for those);
#   stage 2 (<= 40 s):  JAX propagation again with the whole image as one block (the default blocks of
#                       <= 4096 pixels were tuned on CPU caches; a GPU may want fewer, larger ones);
#   stage 3 (<= 100 s): train step, synthetic config and the NYU config at the paper's batch 12.
# Untested on a GPU so far: the propagation stages were checked on CPU (torch on cpu, smaller sizes).
set -uo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-${OUT:-benchmarks/results/gpu}}"
mkdir -p "$OUT"
PY="${PYTHON:-python3}"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
# JAX must not take 75 % of the GPU up front: torch shares the device within the same run.
export XLA_PYTHON_CLIENT_PREALLOCATE=false

{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv; "$PY" -c \
  "import jax, torch; print('jax', jax.__version__, jax.devices()); print('torch', torch.__version__, torch.cuda.is_available())"
} > "$OUT/device.txt" 2>&1

timeout 160 "$PY" benchmarks/bench_propagation.py --out "$OUT" --no-sweeps --no-breakdown --rounds 1 \
  --torch-device cuda --mem-budget-mb 60000 > "$OUT/propagation.log" 2>&1
echo "propagation: exit $?"

timeout 40 "$PY" benchmarks/bench_propagation.py --out "$OUT" --no-sweeps --no-breakdown --rounds 1 \
  --impls jax --block-pixels 1000000000 --mem-budget-mb 60000 --name propagation_one_block \
  > "$OUT/propagation_one_block.log" 2>&1
echo "propagation, one block: exit $?"

timeout 100 "$PY" benchmarks/bench_train_step.py --out "$OUT" --nyu-batch 12 --steps 5 \
  > "$OUT/train_step.log" 2>&1
echo "train step: exit $?"
ls -l "$OUT"
