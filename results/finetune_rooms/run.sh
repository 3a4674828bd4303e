#!/usr/bin/env bash
# Does `jaxdc train --init` adapt the shipped model to a user's own kind of scene, without ground truth?
# The shipped furnished model is worse than linear interpolation on the plain `rooms` style
# (results/furnished_recipe/evals/cross/shipped_furnished_model_on_rooms_test). Here that style plays the user's
# unlabelled sequences, written in the TUM RGB-D format: 30 sequences of 8 frames at 96x128 (seed 0; 5 held out
# as the test split), and 10 more rendered with seed 1, whose 5 held-out ones are the validation scenes.
# The README's fine-tuning command (configs/synthetic.py, adjacent frames -1 and +1) runs 600 steps from the
# shipped model (`tuned`) and, as the control, from a fresh initialisation (`scratch`); checkpoints 200, 400
# and 600 of both are scored on the validation scenes, where the step is chosen; the shipped model as it is and
# the chosen checkpoints are then scored once on the test sequences (evals/test/), beside the shipped rooms model
# (jaxdc/pretrained/rooms.npz, trained self-supervised for 1200 steps on the same 25 training scenes rendered in
# the VOID layout: what the whole recipe gives on data of this kind). summary.md collects them (choose.py).
#   bash results/finetune_rooms/run.sh [WORK]     (default WORK = runs/finetune_rooms)
# Run time on 2 idle cores: about a minute to render, a minute or two for the poses, ~7 min per training run,
# half a minute per evaluation.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
work="${1:-runs/finetune_rooms}"
mkdir -p "$work" && cd "$work"
tum=(--set data.dataset=tum --set "data.adjacent_offsets=(-1,1)")
[ -d data ] || jaxdc synth --format tum --style rooms --out data --scenes 30 --frames 8 --height 96 --width 128 \
    --seed 0 --test-scenes 5
[ -d val ] || jaxdc synth --format tum --style rooms --out val --scenes 10 --frames 8 --height 96 --width 128 \
    --seed 1 --test-scenes 5
[ -f data/poses_train.npz ] || jaxdc poses --config synthetic --data data --split train "${tum[@]}"
for run in tuned scratch; do
    init=(); [ "$run" = tuned ] && init=(--init furnished)
    [ -d "runs/$run/checkpoints/600" ] || jaxdc train --config synthetic "${init[@]}" "${tum[@]}" \
        --set data.root=data --set train.num_steps=600 --set train.max_checkpoints=3 --set "train.workdir=runs/$run"
    for step in 200 400 600; do
        out="evals/val/${run}_step$step"
        [ -f "$out/results.json" ] || jaxdc eval --checkpoint "runs/$run/checkpoints/$step" --data val --dataset tum \
            --protocol synthetic --out "$out"
    done
done
rooms_model="$(python -m jaxdc.pretrained rooms)"
for split in val test; do
    data="$split"; [ "$split" = test ] && data=data
    [ -f "evals/$split/shipped/results.json" ] || jaxdc eval --data "$data" --dataset tum --protocol synthetic \
        --out "evals/$split/shipped"
    [ -f "evals/$split/rooms_model/results.json" ] || jaxdc eval --checkpoint "$rooms_model" --data "$data" \
        --dataset tum --protocol synthetic --out "evals/$split/rooms_model"
done
python "$here/choose.py" evals/val > chosen.json
for run in tuned scratch; do
    step="$(python -c "import json, sys; print(json.load(open('chosen.json'))['$run'])")"
    [ -f "evals/test/$run/results.json" ] || jaxdc eval --checkpoint "runs/$run/checkpoints/$step" --data data \
        --dataset tum --protocol synthetic --out "evals/test/$run"
done
python "$here/choose.py" evals/val --report evals/test > summary.md
