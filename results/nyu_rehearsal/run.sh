#!/usr/bin/env bash
# A rehearsal of the paper's NYU recipe on this CPU: configs/nyu.py (ResNet-34 encoder, C 32, hidden 64, r 4, T 6,
# intensity scale 255, no hold-out) trained on synthetic rooms written in the NYU-Depth-v2 HDF5 layout (480x640, read
# by the NYU reader with its 1/2 resize and 228x304 centre crop), for 100 steps at batch 2 instead of the paper's 12
# (the CPU's memory and time; nothing else differs). It shows that the recipe runs at its size: the loss falls, D0 and
# the propagation stay finite and close, evaluation on the held-out scenes works. It is NOT a trained NYU model.
#   bash results/nyu_rehearsal/run.sh [WORK]     (default WORK = runs/nyu_rehearsal)
# Run time on 2 idle cores: about 30 min (rendering ~2 min, poses ~3 min, 100 steps ~20 min, evaluation ~2 min).
# Writes WORK/{data,run,eval}; results/nyu_rehearsal/summarise.py turns them into summary.{md,json}.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
work="${1:-runs/nyu_rehearsal}"
mkdir -p "$work" && cd "$work"
# 12 scenes x 18 frames: 10 training scenes (180 frames: 100 steps x 2 images see each about once), 2 test scenes.
[ -d data ] || jaxdc synth --format nyu --out data --scenes 12 --frames 18 --seed 3 --test-scenes 2
[ -f data/poses_train.npz ] || jaxdc poses --config nyu --data data --split train --workers 2
[ -d run/checkpoints ] || jaxdc train --config nyu --set data.root=data --set train.workdir=run \
    --set train.batch_size=2 --set train.num_steps=100 --set train.log_every=5 --set train.checkpoint_every=50
[ -f eval/results.json ] || jaxdc eval --checkpoint run --data data --out eval
python "$here/summarise.py" .
