#!/usr/bin/env bash
# The full synthetic recipe and its component ablation, measured against the learning targets.
# configs/synthetic.py at its own length (1200 steps, chosen on validation rooms: results/validation_study), seed 0,
# trained on the demo's data (30 rooms x 8 frames at 96x128, seed 0; 25 training rooms); beside it the same recipe
# with attention off (uniform weights) and with 3-D perception off (2-D window neighbours, image-offset edges).
# Each is evaluated ONCE on the demo's 5 held-out test rooms (the reported numbers) and on the validation rooms
# (seed 1's held-out rooms, where choices are made). The full run is the model the package ships
# (jaxdc/pretrained/rooms.npz, exported from WORK/runs/full by `jaxdc export`).
#   bash results/synthetic_recipe/run.sh [WORK] [STYLE]   (default WORK = runs/synthetic_recipe, STYLE = rooms)
# STYLE is `jaxdc synth --style`: results/furnished_recipe/run.sh runs this same recipe on furnished scenes.
# Run time on 2 idle cores: about 15 min per run (3 runs), a minute per evaluation.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
work="${1:-runs/synthetic_recipe}"
style="${2:-rooms}"
mkdir -p "$work" && cd "$work"
[ -d data ] || jaxdc synth --style "$style" --out data --scenes 30 --frames 8 --height 96 --width 128 --seed 0 --test-scenes 5
[ -d val ] || jaxdc synth --style "$style" --out val --scenes 10 --frames 8 --height 96 --width 128 --seed 1 --test-scenes 5
[ -f data/poses_train.npz ] || jaxdc poses --data data --split train --workers 2
run() {  # name, overrides...
  local name=$1; shift
  [ -d "runs/$name/checkpoints" ] || jaxdc train --config synthetic --set data.root=data \
      --set "train.workdir=runs/$name" "$@"
  [ -f "evals/val/$name/results.json" ] || jaxdc eval --checkpoint "runs/$name" --data val --out "evals/val/$name"
  [ -f "evals/test/$name/results.json" ] || jaxdc eval --checkpoint "runs/$name" --data data --out "evals/test/$name"
}
run full
run no_attention --set model.attention=False
run no_3d_perception --set model.perception_3d=False
python "$here/summarise.py" .
