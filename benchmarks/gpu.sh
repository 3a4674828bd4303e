#!/usr/bin/env bash
# Propagation and train-step benchmarks on one GPU, in at most 5 minutes; results in $OUT (default
# benchmarks/results/gpu). Run from anywhere:  bash benchmarks/gpu.sh [OUT]
#
# Needs a Python with jax (CUDA build), flax, optax, numpy and a CUDA torch (the torch rows run on the GPU
# too, so that both sides of every ratio use the same device); the repository is used in place via
# PYTHONPATH, nothing is installed. Each stage has its own time limit, so a slow stage cannot eat the
# next one's budget; a stage that hits its limit leaves its log (and no table) behind.
#   stage 1 (<= 130 s): the nyu config's propagation (hidden 64, r 4, 3-layer MLPs) at 228x304 and 480x640:
#                       JAX factored, torch factored (same algorithm), torch per-edge, JAX per-edge, fwd and
#                       fwd+bwd (no sweeps, no breakdown: run bench_propagation.py for those);
#   stage 2 (<= 40 s):  the synthetic config's propagation at 96x128 and 228x304, the same rows;
#   stage 3 (<= 30 s):  JAX factored at the nyu config again with the whole image as one block (the config's
#                       blocks of <= 1024 pixels were chosen on CPU caches; a GPU may want fewer, larger ones);
#   stage 4 (<= 90 s):  train step, the synthetic config and the nyu config at the paper's batch 12.
# Not yet run on a GPU: no device has been available; its stages were run on CPU at small sizes.
set -uo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-${OUT:-benchmarks/results/gpu}}"
mkdir -p "$OUT"
PY="${PYTHON:-python3}"
export PYTHONPATH="$PWD${PYTHONPATH:+:$PYTHONPATH}" PYTHONUNBUFFERED=1
# JAX must not take 75 % of the GPU up front: torch shares the device within the same run.
export XLA_PYTHON_CLIENT_PREALLOCATE=false
COMMON=(--no-sweeps --no-breakdown --no-train-step --rounds 1 --torch-device cuda --mem-budget-mb 60000)

{ nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv; "$PY" -c \
  "import jax, torch; print('jax', jax.__version__, jax.devices()); print('torch', torch.__version__, torch.cuda.is_available())"
} > "$OUT/device.txt" 2>&1

timeout 130 "$PY" benchmarks/bench_propagation.py --out "$OUT" "${COMMON[@]}" --configs nyu \
  --sizes 228x304,480x640 --name propagation_nyu > "$OUT/propagation_nyu.log" 2>&1
echo "propagation, nyu config: exit $?"

timeout 40 "$PY" benchmarks/bench_propagation.py --out "$OUT" "${COMMON[@]}" --configs synthetic \
  --sizes 96x128,228x304 --name propagation_synthetic > "$OUT/propagation_synthetic.log" 2>&1
echo "propagation, synthetic config: exit $?"

timeout 30 "$PY" benchmarks/bench_propagation.py --out "$OUT" "${COMMON[@]}" --configs nyu \
  --sizes 228x304,480x640 --rows jax-factored --block-pixels 1000000000 --name propagation_nyu_one_block \
  > "$OUT/propagation_nyu_one_block.log" 2>&1
echo "propagation, nyu config, one block: exit $?"

timeout 90 "$PY" benchmarks/bench_train_step.py --out "$OUT" --nyu-batch 12 --steps 5 \
  > "$OUT/train_step.log" 2>&1
echo "train step: exit $?"
ls -l "$OUT"
