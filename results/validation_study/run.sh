#!/usr/bin/env bash
# The validation study of the synthetic recipe: what limits the learned model at the demo's size.
# Trains variants of configs/synthetic.py on the demo's data (30 rooms x 8 frames at 96x128, seed 0) and
# evaluates each on VALIDATION rooms rendered with another seed (seed 1's held-out scenes: rooms that no
# variant trains on, and that are not the demo's test rooms). Writes WORK/summary.{md,json}.
#   bash results/validation_study/run.sh [WORK]     (default WORK = runs/validation_study)
# Run time on 2 idle cores: about 4-5 min per 300 steps of the base network (the wide one about 2x).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
work="${1:-runs/validation_study}"
mkdir -p "$work" && cd "$work"
[ -d data ] || jaxdc synth --out data --scenes 30 --frames 8 --height 96 --width 128 --seed 0 --test-scenes 5
[ -d val ] || jaxdc synth --out val --scenes 10 --frames 8 --height 96 --width 128 --seed 1 --test-scenes 5
[ -f data/poses_train.npz ] || jaxdc poses --data data --split train --workers 2
run() {  # name, overrides...
  local name=$1; shift
  [ -d "runs/$name/checkpoints" ] || jaxdc train --config synthetic --set data.root=data \
      --set "train.workdir=runs/$name" --set train.checkpoint_every=100 "$@"
  [ -f "evals/$name/results.json" ] || jaxdc eval --checkpoint "runs/$name" --data val --out "evals/$name"
}
run base300 --set train.num_steps=300
run base1200 --set train.num_steps=1200
run base2400 --set train.num_steps=2400
run ceiling300 --set train.num_steps=300 --set loss.supervision=gt_ceiling
run wide300 --set train.num_steps=300 --set model.guidance_channels=32 --set model.mlp_hidden=32 --set model.base_width=32
# Loss balance at 300 steps: weaker smoothness, the edge-aware smoothness option, a larger hold-out, no loss on D0.
run smooth001_300 --set train.num_steps=300 --set loss.gamma_smoothness=0.01
run edge10_300 --set train.num_steps=300 --set loss.smoothness_edge_aware=10
run holdout50_300 --set train.num_steps=300 --set loss.sparse_holdout=0.5
run d0w0_300 --set train.num_steps=300 --set loss.d0_weight=0
python "$here/summarise.py" .
