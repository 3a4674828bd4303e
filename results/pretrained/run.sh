#!/usr/bin/env bash
# The shipped model's evaluation, for its model card (docs/pretrained.md, "Expected accuracy"): the demo's
# data (seed 0: the model trained on its 25 training rooms), scored on its 5 held-out test rooms (40 images,
# 500 uniform points) against every baseline; with the training run's metrics.jsonl also its training curve.
#   bash results/pretrained/run.sh [WORK [METRICS.jsonl]]     (default WORK = runs/pretrained)
# Writes results.json and tables.md (and metrics.jsonl, training_curves.png) into $OUT, default this folder.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
work="${1:-runs/pretrained}"
out="${OUT:-$here}"
mkdir -p "$work" "$out"
[ -d "$work/data" ] || jaxdc synth --out "$work/data" --scenes 30 --frames 8 --height 96 --width 128 --seed 0 --test-scenes 5
jaxdc eval --data "$work/data" --split test --out "$out"  # no --checkpoint: the shipped model
if [ -n "${2:-}" ]; then
  cp "$2" "$out/metrics.jsonl"
  python -c "import sys; from jaxdc.eval.figures import training_curves; training_curves(sys.argv[1], sys.argv[2])" \
      "$out/metrics.jsonl" "$out/training_curves.png"
fi
