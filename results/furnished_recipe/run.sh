#!/usr/bin/env bash
# The synthetic recipe (configs/synthetic.py, 1200 steps, seed 0) and its component ablation on the furnished
# style: the same commands as results/synthetic_recipe/run.sh with `jaxdc synth --style furnished` (30 scenes x
# 8 frames at 96x128, seed 0, 5 test scenes; validation: seed 1's 5 held-out scenes). Then each style's model
# on the other style's scenes (the rooms model is the shipped jaxdc/pretrained/rooms.npz): evals/cross/; and
# one validation-only variant, steps6.
# The full run is the shipped jaxdc/pretrained/furnished.npz (exported from WORK/runs/full by `jaxdc export`).
#   bash results/furnished_recipe/run.sh [WORK]     (default WORK = runs/furnished_recipe)
# Run time on 2 idle cores: about a minute to render, ~17 min per run (steps6: ~30 min), a minute per evaluation.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
work="${1:-runs/furnished_recipe}"
bash "$here/../synthetic_recipe/run.sh" "$work" furnished
cd "$work"
rooms="$(python -m jaxdc.pretrained rooms)"
[ -d rooms ] || jaxdc synth --out rooms --scenes 30 --frames 8 --height 96 --width 128 --seed 0 --test-scenes 5
cross() {  # name, checkpoint, data
  [ -f "evals/cross/$1/results.json" ] || jaxdc eval --checkpoint "$2" --data "$3" --out "evals/cross/$1"
}
cross rooms_model_on_furnished_val "$rooms" val
cross rooms_model_on_furnished_test "$rooms" data
cross furnished_model_on_rooms_test runs/full rooms
# A variant measured on the validation scenes only (a choice, so never on the test scenes): T = 6 propagation
# steps instead of 3, as in the nyu config, for twice the propagation's reach.
[ -d runs/steps6/checkpoints ] || jaxdc train --config synthetic --set data.root=data --set train.workdir=runs/steps6 \
    --set model.propagation_steps=6
[ -f evals/val/steps6/results.json ] || jaxdc eval --checkpoint runs/steps6 --data val --out evals/val/steps6
python "$here/../synthetic_recipe/summarise.py" .
