#!/usr/bin/env bash
# The synthetic recipe (configs/synthetic.py, 1200 steps, seed 0) and its component ablation on the furnished
# style: the same commands as results/synthetic_recipe/run.sh with `jaxdc synth --style furnished` (30 scenes x
# 8 frames at 96x128, seed 0, 5 test scenes; validation: seed 1's 5 held-out scenes).
#   bash results/furnished_recipe/run.sh [WORK]     (default WORK = runs/furnished_recipe)
# Run time on 2 idle cores: about a minute to render, ~17 min per run (3 runs), a minute per evaluation.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
exec bash "$here/../synthetic_recipe/run.sh" "${1:-runs/furnished_recipe}" furnished
