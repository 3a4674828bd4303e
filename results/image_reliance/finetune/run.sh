#!/usr/bin/env bash
# Does a screen-fixed texture on the network's image (loss.image_overlay) stop the furnished model drawing a real
# image's texture into its depth? 600 steps fine-tuned from the shipped furnished model on the furnished recipe's
# scenes (30 x 8 frames at 96x128, seed 0) with the shipped model's loss weights (photometric 1, smoothness 0.01)
# at learning rate 5e-4: ft_control without the overlay (the control for the 600 extra steps), ft_overlay03 and
# ft_overlay10 with overlays of strength up to 0.3 and 1.0 (both fixed before any result); after them
# ft_contrast09, the colour jitter's contrast range widened from 0.8-1.2 to 0.1-1.9 (data.contrast=0.9), since the
# real frame's image has up to twice the synthetic frames' local contrast; then ft_smoothness01 and ft_smoothness03,
# the smoothness prior 10 and 30 times the shipped model's (loss.gamma_smoothness 0.1, the recipe's and the rooms
# model's, and 0.3), since the blanked model's error on the frame is mostly off the depth edges, where the prior
# acts (these two were chosen after the real frame's scores of the first four). Each evaluated on the
# furnished validation scenes (seed 1's 5 held-out scenes) and, with benchmarks/image_reliance.py, on those
# scenes and on the real frame with its image as is, grey, blurred and blank. Added later, after the second real
# frame's protocol (results/real_frame_rpx/PROTOCOL.md) and measured once: all six on RPX's frame, by
# benchmarks/real_frame.py --frame rpx and benchmarks/image_reliance.py --frame rpx (needs rpx-benchmark).
# Then three more, chosen on both real frames as validation by the rule fixed in PROTOCOL_real_validation.md
# before they were trained: ft_smoothness10, ft_smoothness03_overlay10 and ft_smoothness10_overlay10.
#   bash results/image_reliance/finetune/run.sh [WORK]     (default WORK = runs/image_reliance)
# Run time on 2 idle cores: about 10 min per fine-tune (9), a minute per evaluation, 5 min per image_reliance.py,
# 2-3 per real_frame.py (8 draws; 64 draws: 6-7 min), about 2 h 25 min in all.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../../.." && pwd)"
work="${1:-runs/image_reliance}"
mkdir -p "$work" && cd "$work"
[ -d data ] || jaxdc synth --style furnished --out data --scenes 30 --frames 8 --height 96 --width 128 --seed 0 --test-scenes 5
[ -d val ] || jaxdc synth --style furnished --out val --scenes 10 --frames 8 --height 96 --width 128 --seed 1 --test-scenes 5
[ -f data/poses_train.npz ] || jaxdc poses --data data --split train --workers 2
finetune() {  # name, overrides...
  local name=$1; shift
  [ -d "runs/$name/checkpoints" ] || jaxdc train --config synthetic --init furnished --set data.root=data \
      --set "train.workdir=runs/$name" --set train.num_steps=600 --set train.learning_rate=5e-4 \
      --set train.lr_halving_steps=10000 --set loss.gamma_photometric=1.0 --set loss.gamma_smoothness=0.01 "$@"
  [ -f "evals/val/$name/results.json" ] || jaxdc eval --checkpoint "runs/$name" --data val --out "evals/val/$name"
  mkdir -p "$here/runs/$name" "$here/evals/val/$name"
  cp "runs/$name/config.json" "runs/$name/metrics.jsonl" "$here/runs/$name/"
  cp "evals/val/$name/results.json" "evals/val/$name/tables.md" "$here/evals/val/$name/"
}
finetune ft_control
finetune ft_overlay03 --set loss.image_overlay=0.3
finetune ft_overlay10 --set loss.image_overlay=1.0
finetune ft_contrast09 --set data.contrast=0.9
finetune ft_smoothness01 --set loss.gamma_smoothness=0.1
finetune ft_smoothness03 --set loss.gamma_smoothness=0.3
python "$repo/benchmarks/image_reliance.py" --out "$here" --checkpoint runs/ft_control \
    --checkpoint runs/ft_overlay03 --checkpoint runs/ft_overlay10 --checkpoint runs/ft_contrast09 \
    --checkpoint runs/ft_smoothness01 --checkpoint runs/ft_smoothness03
python "$repo/benchmarks/real_frame.py" --out "$here/real_frame" --checkpoint runs/ft_control \
    --checkpoint runs/ft_smoothness01 --checkpoint runs/ft_smoothness03
six=(--checkpoint runs/ft_control --checkpoint runs/ft_overlay03 --checkpoint runs/ft_overlay10
     --checkpoint runs/ft_contrast09 --checkpoint runs/ft_smoothness01 --checkpoint runs/ft_smoothness03)
python "$repo/benchmarks/real_frame.py" --frame rpx --out "$here/real_frame_rpx" "${six[@]}"
python "$repo/benchmarks/image_reliance.py" --frame rpx --out "$here/image_reliance_rpx" "${six[@]}"
finetune ft_smoothness10 --set loss.gamma_smoothness=1.0
finetune ft_smoothness03_overlay10 --set loss.gamma_smoothness=0.3 --set loss.image_overlay=1.0
finetune ft_smoothness10_overlay10 --set loss.gamma_smoothness=1.0 --set loss.image_overlay=1.0
three=(--checkpoint runs/ft_smoothness03 --checkpoint runs/ft_smoothness10 --checkpoint runs/ft_smoothness03_overlay10
       --checkpoint runs/ft_smoothness10_overlay10)
python "$repo/benchmarks/real_frame.py" --out "$here/real_validation/motorcycle" "${three[@]}"
python "$repo/benchmarks/real_frame.py" --frame rpx --out "$here/real_validation/rpx" "${three[@]}"
# Added after the rule's decision, which it does not change: the same four on 64 draws of the sparse points instead
# of 8 (the first 8 are the rule's), for intervals that rest on more than 8 draws.
python "$repo/benchmarks/real_frame.py" --draws 64 --out "$here/real_validation_draws64/motorcycle" "${three[@]}"
python "$repo/benchmarks/real_frame.py" --frame rpx --draws 64 --out "$here/real_validation_draws64/rpx" "${three[@]}"
# Once, on the furnished test scenes: the model the real-validation rule chose, beside the shipped model.
[ -f evals/test/ft_real_validation/results.json ] || jaxdc eval --checkpoint runs/ft_smoothness10_overlay10 \
    --checkpoint "$repo/jaxdc/pretrained/furnished.npz" --data data --split test --out evals/test/ft_real_validation
mkdir -p "$here/evals/test_real_validation"
cp evals/test/ft_real_validation/results.json evals/test/ft_real_validation/tables.md "$here/evals/test_real_validation/"
# Once, on the furnished test scenes: the kept model beside its control.
[ -f evals/test/ft/results.json ] || jaxdc eval --checkpoint runs/ft_smoothness03 --checkpoint runs/ft_control \
    --data data --split test --out evals/test/ft
mkdir -p "$here/evals/test" && cp evals/test/ft/results.json evals/test/ft/tables.md "$here/evals/test/"
mkdir -p "$here/models"
[ -f "$here/models/ft_smoothness03.npz" ] || jaxdc export --checkpoint runs/ft_smoothness03 \
    --out "$here/models/ft_smoothness03.npz"
