#!/usr/bin/env bash
# The shipped models' evaluations, for their model card (docs/pretrained.md, "Expected accuracy"): each model
# on the held-out test scenes of the data it trained on (its style, seed 0, 30 scenes x 8 frames at 96x128:
# the last 5 scenes, 40 images, 500 uniform points), against every baseline; beside it its training curve,
# from the committed metrics of its training run.
#   bash results/pretrained/run.sh [WORK]     (default WORK = runs/pretrained)
# Writes (replaces) <name>/{results.json,tables.md,metrics.jsonl,training_curves.png} in $OUT, default this folder.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
work="${1:-runs/pretrained}"
out="${OUT:-$here}"
declare -A runs=([rooms]="$here/../synthetic_recipe/runs/full"
    [furnished]="$here/../furnished_recipe/runs/scenes100_long6000_photometric10_smoothness001")
for name in furnished rooms; do
  mkdir -p "$work/$name" "$out/$name"
  [ -d "$work/$name/data" ] || jaxdc synth --style "$name" --out "$work/$name/data" --scenes 30 --frames 8 \
      --height 96 --width 128 --seed 0 --test-scenes 5
  jaxdc eval --checkpoint "$(python -m jaxdc.pretrained "$name")" --data "$work/$name/data" --split test --overwrite \
      --out "$out/$name"
  cp "${runs[$name]}/metrics.jsonl" "$out/$name/metrics.jsonl"
  python -c "import sys; from jaxdc.eval.figures import training_curves; training_curves(sys.argv[1], sys.argv[2])" \
      "$out/$name/metrics.jsonl" "$out/$name/training_curves.png"
done
