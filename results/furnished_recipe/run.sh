#!/usr/bin/env bash
# The synthetic recipe (configs/synthetic.py, 1200 steps, seed 0) and its component ablation on the furnished
# style: the same commands as results/synthetic_recipe/run.sh with `jaxdc synth --style furnished` (30 scenes x
# 8 frames at 96x128, seed 0, 5 test scenes; validation: seed 1's 5 held-out scenes). Then each style's model
# on the other style's scenes (the rooms model is the shipped jaxdc/pretrained/rooms.npz): evals/cross/;
# validation-only variants (steps6, k16, logit_scale10, no_smoothness, the gt_ceiling diagnostic, no_d0_loss,
# mlp32x3; full_seed1/2 and no_3d_perception_seed1/2: seeds 1 and 2; scenes100_long3000: 100 training scenes;
# long6000: 6000 steps; scenes100_long6000: both; prop_only: the propagation alone trained on top of long3000;
# prop_only_gt and prop_only_gt_2d: the same on the ground truth, over 3-D and 2-D neighbours; dilation2 and
# no_3d_perception_dilation2: a window of candidates 2 px apart; image_guidance: psi also sees the image; width32:
# twice the encoder-decoder's width; edge_aware10: the smoothness prior relaxed at image edges;
# gt_ceiling_long3000 and gt_ceiling_scenes100_long3000: the ground-truth diagnostic at 3000 steps; photometric10:
# the photometric term 10 times heavier; min_reprojection: its per-pixel minimum over the adjacent frames;
# no_photometric: without it; ssim_min: an SSIM error under that minimum; intensity255: the paper's balance of the
# terms; ssim_min_photometric10: ssim_min 10 times heavier; holdout50: more held-out sparse points;
# adjacent4: four adjacent frames; photometric25_smoothness001, photometric10_smoothness001 and
# photometric25_edge_aware10: weights under which the objective ranks the truth first more often; finetune_photometric25_smoothness001 and finetune_recipe: 600 steps from the
# shipped model with those weights and with the recipe's; long3000_seed1: long3000 with seed 1; robust01 and
# photometric10_robust01: a smoothness prior that charges a jump logarithmically;
# scenes100_long3000_photometric10_smoothness001 and scenes100_long3000_photometric10_robust01: those two losses on
# 100 scenes, 3000 steps; long3000_photometric10_smoothness001: the first of them on the 25 scenes;
# scenes100_long6000_photometric10_smoothness001: the first of them at the long6000 schedule, with its 3-D ablation
# no_3d_perception_scenes100_long6000_photometric10_smoothness001, also on the test scenes and exported to
# models/no_3d_perception_long6000.npz, and that ablation's step 3000 on the validation scenes);
# long3000 and its ablations no_3d_perception_long3000 and no_attention_long3000 (3000 steps), also on the test
# scenes; and `jaxdc reach` of each run on the validation scenes.
# scenes100_long6000_photometric10_smoothness001 is the shipped jaxdc/pretrained/furnished.npz (exported from its run by
# `jaxdc export`); long3000, shipped before it, is results/furnished_recipe/models/long3000.npz.
#   bash results/furnished_recipe/run.sh [WORK]     (default WORK = runs/furnished_recipe)
# Run time on 2 idle cores: about a minute to render (100 scenes: 2.5 min), ~17 min per run (steps6, k16,
# logit_scale10, mlp32x3: ~30 min; ssim_min, ssim_min_photometric10: ~20 min; the 3000-step runs about an hour,
# long6000 and scenes100_long6000 two, scenes100_long6000_photometric10_smoothness001 one more after its 3000-step
# run, the prop_only runs ~15 min, the finetune runs ~7 min), a minute per evaluation, 40 s per reach.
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
cross shipped_furnished_model_on_rooms_test "$(python -m jaxdc.pretrained furnished)" rooms
# Variants measured on the validation scenes only (choices, so never on the test scenes): T = 6 propagation steps
# instead of 3, as in the nyu config, for twice the propagation's reach; and, after `jaxdc reach` (below) showed
# that the trained attention makes ~6 % of the repair its neighbours allow in one step, twice the neighbours
# (a wider 3-D set) and attention logits that learn 10 times faster (model.attention_logit_scale).
variant() {  # name, overrides...
  local name=$1; shift
  [ -d "runs/$name/checkpoints" ] || jaxdc train --config synthetic --set data.root=data \
      --set "train.workdir=runs/$name" "$@"
  [ -f "evals/val/$name/results.json" ] || jaxdc eval --checkpoint "runs/$name" --data val --out "evals/val/$name"
}
variant steps6 --set model.propagation_steps=6
variant k16 --set model.num_neighbours=16
variant logit_scale10 --set model.attention_logit_scale=10.0
# The full run and the 3-D ablation again with seed 1 (initialisation and data order): how far two seeds of one
# recipe differ, the yardstick for the differences between the runs above, and a second pair for the ablation.
variant full_seed1 --set seed=1
variant no_3d_perception_seed1 --set model.perception_3d=False --set seed=1
variant full_seed2 --set seed=2
# After `jaxdc reach` showed that the attention makes ~5 % of the repair T ideal steps allow: without the
# smoothness prior, which charges a sharp depth step more than a ramp (jaxdc.losses.smoothness_loss).
variant no_smoothness --set loss.gamma_smoothness=0.0
# A DIAGNOSTIC, not the method: trained on dense ground truth. Does the attention learn to repair edges when the
# loss asks for it directly (a question of the self-supervised signal), or not even then (of the model)?
variant gt_ceiling --set loss.supervision=gt_ceiling
variant no_3d_perception_seed2 --set model.perception_3d=False --set seed=2
# After gt_ceiling improved its D0 and not its propagation: without Eq. 12 on D0 (loss.d0_weight=0), so that every
# gradient reaches the network through the propagation's outputs.
variant no_d0_loss --set loss.d0_weight=0.0
# And wider propagation MLPs (psi and phi: 3 layers of 32 instead of 2 of 16), in case psi is too small to tell
# which neighbour lies on the right surface.
variant mlp32x3 --set model.mlp_hidden=32 --set model.mlp_layers=3
# Longer training: 3000 steps instead of 1200, the learning rate halved once at step 1875 (the recipe's 750 of 1200,
# scaled), in case 1200 steps stop before the attention learns.
variant long3000 --set train.num_steps=3000 --set train.lr_halving_steps=1875
# The one variant better than every seed of the full run on the validation scenes (RMSE 0.6035 against
# 0.6162-0.6392), so reported once on the test scenes, with the learning targets (summary.md), beside its 3-D
# ablation trained as long.
variant no_3d_perception_long3000 --set model.perception_3d=False --set train.num_steps=3000 \
    --set train.lr_halving_steps=1875
# And its attention ablation trained as long, the component ablation of the adopted length complete.
variant no_attention_long3000 --set model.attention=False --set train.num_steps=3000 --set train.lr_halving_steps=1875
for name in long3000 no_3d_perception_long3000 no_attention_long3000; do
  [ -f "evals/test/$name/results.json" ] || jaxdc eval --checkpoint "runs/$name" --data data --out "evals/test/$name"
done
# More training scenes at the long3000 schedule: 100 scenes of seed 2 (800 images; disjoint from seed 0's test
# scenes and seed 1's validation scenes) instead of 25 (200 images). Validation only, not adopted.
[ -d more ] || jaxdc synth --style furnished --out more --scenes 100 --frames 8 --height 96 --width 128 --seed 2 \
    --test-scenes 0
[ -f more/poses_train.npz ] || jaxdc poses --data more --split train --workers 2
variant scenes100_long3000 --set data.root=more --set train.num_steps=3000 --set train.lr_halving_steps=1875
# Training past 3000 steps, the loss still falling there: the long3000 schedule run on to 6000 steps (halvings at
# 3750 and 5625), evaluated at steps 4500 and 6000. Validation only.
variant long6000 --set train.num_steps=6000 --set train.lr_halving_steps=1875 --set train.checkpoint_every=500 \
    --set train.max_checkpoints=8
[ -f evals/val/long6000_step4500/results.json ] || jaxdc eval --checkpoint runs/long6000/checkpoints/4500 \
    --data val --out evals/val/long6000_step4500
# Both levers at once, long6000 having fitted the 25 scenes more closely without gain on unseen ones: 100 training
# scenes and 6000 steps, evaluated at steps 4500 and 6000. Validation only.
variant scenes100_long6000 --set data.root=more --set train.num_steps=6000 --set train.lr_halving_steps=1875 \
    --set train.checkpoint_every=500 --set train.max_checkpoints=8
[ -f evals/val/scenes100_long6000_step4500/results.json ] || jaxdc eval \
    --checkpoint runs/scenes100_long6000/checkpoints/4500 --data val --out evals/val/scenes100_long6000_step4500
# Joint training puts its gains into D0 (gt_ceiling, long3000), and the attention makes ~5 % of the repair its
# neighbours allow: the propagation alone (psi and phi; train.trainable=propagation) trained on top of long3000,
# whose encoder-decoder, D0 and guidance stay as they are, for 1000 steps of the recipe's schedule. Validation only.
variant prop_only --init runs/long3000 --set train.trainable=propagation --set train.num_steps=1000
# Whether the attention can learn to pick neighbours from what it sees at all: the same on the ground truth of every
# pixel (the gt_ceiling diagnostic's loss), D0 and the guidance still long3000's. Validation only.
variant prop_only_gt --init runs/long3000 --set train.trainable=propagation --set loss.supervision=gt_ceiling \
    --set train.num_steps=1000
variant prop_only_gt_2d --init runs/long3000 --set model.perception_3d=False --set train.trainable=propagation \
    --set loss.supervision=gt_ceiling --set train.num_steps=1000
# The 3-D nearest neighbours of a blurred D0 lie on the blur: a window reaching past it (candidates 2 px apart,
# 13 x 13 px), for the recipe and its 3-D ablation, 1200 steps. Validation only.
variant dilation2 --set model.window_dilation=2
variant no_3d_perception_dilation2 --set model.window_dilation=2 --set model.perception_3d=False
# After prop_only_gt learned no more on the ground truth: the image and the sparse mask appended to the guidance
# (model.image_guidance), so that psi sees the colours of i and j, as a bilateral filter does, 1200 steps.
# Validation only.
variant image_guidance --set model.image_guidance=True
# After 4x the scenes and 5x the steps did not help: twice the encoder-decoder's width (base_width 32, ~4x its
# parameters), in case the network is too small to place the edges, 1200 steps. Validation only.
variant width32 --set model.base_width=32
# And the smoothness prior relaxed where the image changes (Eq. 11 weighted by exp(-10 |image gradient|), not the
# paper's), so that a sharp depth step at a colour edge costs less than a ramp, 1200 steps. Validation only.
variant edge_aware10 --set loss.smoothness_edge_aware=10
# How far this network gets when the signal is the truth, at the long3000 schedule: the gt_ceiling DIAGNOSTIC
# trained 3000 steps, on the 25 training scenes and on more's 100. Validation only.
variant gt_ceiling_long3000 --set loss.supervision=gt_ceiling --set train.num_steps=3000 \
    --set train.lr_halving_steps=1875
variant gt_ceiling_scenes100_long3000 --set data.root=more --set loss.supervision=gt_ceiling \
    --set train.num_steps=3000 --set train.lr_halving_steps=1875
# After gt_ceiling_scenes100_long3000 pointed at the self-supervised signal: the photometric term 10 times heavier
# (gamma_1 = 1 instead of 0.1), 1200 steps. Validation only.
variant photometric10 --set loss.gamma_photometric=1.0
# The photometric term taken per pixel as the smaller error of the two adjacent frames (loss.photometric_reduction,
# not the paper's), so that a pixel one frame does not see is judged by the other, 1200 steps. Validation only.
variant min_reprojection --set 'loss.photometric_reduction="min"'
# Without the photometric term at all (loss.geometry_consistency=False, the paper's ablation of it), 1200 steps:
# what it adds on these scenes. Validation only.
variant no_photometric --set loss.geometry_consistency=False
# After benchmarks/photometric_signal.py measured that the SSIM error under the per-pixel minimum charges the
# trained D0 1.70 times the truth's error at depth edges (the paper's L1 mean: 1.23): both (loss.photometric_ssim
# = 0.85, not the paper's), 1200 steps. Validation only.
variant ssim_min --set loss.photometric_ssim=0.85 --set 'loss.photometric_reduction="min"'
# The paper's balance of the terms: the photometric L1 on 0-255 (loss.intensity_scale=255, as configs/nyu.py), 255
# times the recipe's 1, chosen on the rooms style; 1200 steps. Validation only.
variant intensity255 --set loss.intensity_scale=255.0
# And ssim_min with the photometric term 10 times heavier (gamma_1 = 1): the more discriminating error, weighed
# more; 1200 steps. Validation only.
variant ssim_min_photometric10 --set loss.photometric_ssim=0.85 --set 'loss.photometric_reduction="min"' \
    --set loss.gamma_photometric=1.0
# More of the sparse points held out as targets (loss.sparse_holdout=0.5 instead of 0.2: 250 instead of 100 of the
# 500 per image supervise D0 where the network sees no point), 1200 steps. Validation only.
variant holdout50 --set loss.sparse_holdout=0.5
# Four adjacent frames instead of two (i -4, -2, +2, +4; clipped to the sequence), with a pose table of their own
# pairs, 1200 steps. Validation only.
[ -f data/poses_train_adjacent4.npz ] || jaxdc poses --data data --split train --workers 2 \
    --out data/poses_train_adjacent4.npz --set 'data.adjacent_offsets=(-4, -2, 2, 4)'
variant adjacent4 --set 'data.adjacent_offsets=(-4, -2, 2, 4)' --set data.pose_table=data/poses_train_adjacent4.npz
# After benchmarks/objective_ranking.py measured that the recipe's Eq. 12 scores linear interpolation and the
# shipped D0 below the true depth on every training frame (the smoothness term outweighs the photometric one 36-43:1):
# weights under which the truth scores below both on most frames (gamma_1 = 2.5, gamma_2 = 0.01: 82-85 % of them),
# and on about half (gamma_1 = 1, gamma_2 = 0.01), 1200 steps. Validation only.
variant photometric25_smoothness001 --set loss.gamma_photometric=2.5 --set loss.gamma_smoothness=0.01
variant photometric10_smoothness001 --set loss.gamma_photometric=1.0 --set loss.gamma_smoothness=0.01
# And gamma_1 = 2.5 with the recipe's gamma_2 kept but relaxed at image edges (loss.smoothness_edge_aware=10; the
# truth scores below D0 on half the frames), so that textureless surfaces keep the prior. Validation only.
variant photometric25_edge_aware10 --set loss.gamma_photometric=2.5 --set loss.smoothness_edge_aware=10
# The same weights from a trained start instead of a random one: 600 steps fine-tuned from long3000 (the shipped
# furnished model then; its file is models/long3000.npz) at learning rate 5e-4 (long3000's last), beside the same
# fine-tune with the recipe's weights as the control for the 600 extra steps. Validation only.
furnished="$here/models/long3000.npz"
finetune() {  # name, overrides...
  local name=$1; shift
  variant "$name" --init "$furnished" --set train.num_steps=600 --set train.learning_rate=5e-4 \
      --set train.lr_halving_steps=10000 "$@"
}
finetune finetune_photometric25_smoothness001 --set loss.gamma_photometric=2.5 --set loss.gamma_smoothness=0.01
finetune finetune_recipe
# long3000 again with seed 1 (initialisation and data order): how far two seeds of the shipped recipe differ, a
# yardstick for long3000's validation numbers; it adopts nothing. Validation only.
variant long3000_seed1 --set seed=1 --set train.num_steps=3000 --set train.lr_halving_steps=1875
# A robust smoothness prior (loss.smoothness_robust=0.01: each second difference s costs 0.01 log(1 + |s| / 0.01) m),
# which keeps the recipe's pull on flat surfaces but charges a sharp step less than a blurred one; with it the truth
# scores below D0 on 58 % of the training frames at the recipe's gamma_1 and on 88 % at gamma_1 = 1
# (benchmarks/objective_ranking.py). 1200 steps. Validation only.
variant robust01 --set loss.smoothness_robust=0.01
variant photometric10_robust01 --set loss.smoothness_robust=0.01 --set loss.gamma_photometric=1.0
# More training scenes for a loss that ranks the truth first more often: photometric10_smoothness001's weights
# (the truth below D0 on 48 % of the frames) at the long3000 schedule on more's 100 scenes, the levers that took the
# gt_ceiling diagnostic from 0.6574 to 0.4867 but the recipe from 0.6035 to 0.6324. Rule fixed before: adopted only if
# better than long3000 on both RMSE and MAE. Validation only.
variant scenes100_long3000_photometric10_smoothness001 --set data.root=more --set train.num_steps=3000 \
    --set train.lr_halving_steps=1875 --set loss.gamma_photometric=1.0 --set loss.gamma_smoothness=0.01
# And photometric10_robust01's loss (the truth below D0 on 88 % of the frames) the same way, after the 48 % loss did
# better than the recipe's on the 100 scenes: does a loss that ranks the truth first still more often do better still?
# The same rule. Validation only.
variant scenes100_long3000_photometric10_robust01 --set data.root=more --set train.num_steps=3000 \
    --set train.lr_halving_steps=1875 --set loss.smoothness_robust=0.01 --set loss.gamma_photometric=1.0
# And the 48 % loss at the long3000 schedule on long3000's own 25 scenes, where the recipe's weights made the shipped
# model: is the 100-scene gain over the recipe a gain of the loss, or of the loss with more data? The same rule.
# Validation only.
variant long3000_photometric10_smoothness001 --set train.num_steps=3000 --set train.lr_halving_steps=1875 \
    --set loss.gamma_photometric=1.0 --set loss.gamma_smoothness=0.01
# The two levers that each moved the recipe on the 100 scenes, together: the 48 % loss at the long6000 schedule
# (scenes100_long6000 reached RMSE 0.6052, MAE 0.2482 at step 6000; the 48 % loss 0.6205, 0.2517 at step 3000).
# Continued from scenes100_long3000_photometric10_smoothness001's step-3000 checkpoint: the two schedules are the
# same up to there (the rate halves every 1875 steps) and the data order does not depend on train.num_steps, so this
# is the run a fresh 6000-step one would be. Evaluated at steps 4500 and 6000. The same rule (better than long3000 on
# both RMSE and MAE). Validation only.
s6=runs/scenes100_long6000_photometric10_smoothness001
if [ ! -d "$s6/checkpoints/6000" ]; then
  [ -d "$s6" ] || cp -r runs/scenes100_long3000_photometric10_smoothness001 "$s6"
  jaxdc train --config synthetic --set data.root=more --set "train.workdir=$s6" --set train.num_steps=6000 \
      --set train.lr_halving_steps=1875 --set loss.gamma_photometric=1.0 --set loss.gamma_smoothness=0.01 \
      --set train.checkpoint_every=500 --set train.max_checkpoints=8 --resume --allow-config-change
fi
[ -f evals/val/scenes100_long6000_photometric10_smoothness001/results.json ] || jaxdc eval --checkpoint "$s6" \
    --data val --out evals/val/scenes100_long6000_photometric10_smoothness001
[ -f evals/val/scenes100_long6000_photometric10_smoothness001_step4500/results.json ] || jaxdc eval \
    --checkpoint "$s6/checkpoints/4500" --data val --out evals/val/scenes100_long6000_photometric10_smoothness001_step4500
# It passed the rule at step 6000 (RMSE 0.5866, MAE 0.2362 against long3000's 0.6035, 0.2509; step 4500 did not), so
# it is reported once on the test scenes and is the shipped furnished model (jaxdc/pretrained/furnished.npz, exported
# from $s6 by `jaxdc export`). Its 3-D ablation trained alike, for the 3-D-perception target (~1.5 h).
[ -f evals/test/scenes100_long6000_photometric10_smoothness001/results.json ] || jaxdc eval --checkpoint "$s6" \
    --data data --out evals/test/scenes100_long6000_photometric10_smoothness001
a6=runs/no_3d_perception_scenes100_long6000_photometric10_smoothness001
[ -d "$a6/checkpoints/6000" ] || jaxdc train --config synthetic --set data.root=more --set "train.workdir=$a6" \
    --set model.perception_3d=False --set train.num_steps=6000 --set train.lr_halving_steps=1875 \
    --set loss.gamma_photometric=1.0 --set loss.gamma_smoothness=0.01 --set train.checkpoint_every=500 \
    --set train.max_checkpoints=8 $( [ -d "$a6/checkpoints" ] && echo --resume )
# Read by rules fixed before its step-6000 result (2026-12-22): the 3-D-perception target is met on the test
# scenes if the shipped model's edge-band RMSE is below this ablation's by more than the 1200-step full runs' seed
# spread on validation (0.9353-0.9740: 4 %); a smaller gap is "not measurable". If the ablation beats the shipped
# run on both validation RMSE and MAE, it is exported to models/no_3d_perception_long6000.npz and the model card
# names it as the better network on this data; the package keeps shipping the method (3-D neighbours).
for split in val test; do
  [ -f "evals/$split/no_3d_perception_scenes100_long6000_photometric10_smoothness001/results.json" ] || jaxdc eval \
      --checkpoint "$a6" --data "$([ $split = val ] && echo val || echo data)" \
      --out "evals/$split/no_3d_perception_scenes100_long6000_photometric10_smoothness001"
done
# Result: on validation it beats the shipped run on RMSE and MAE (0.5608, 0.2194 against 0.5866, 0.2362), so it is
# exported as the rule says (the committed file was; this writes it into WORK/models, never over the committed one).
# On test its edge RMSE is the lower one (0.7439 against the shipped model's 0.7727): the 3-D target is not met.
mkdir -p models
[ -f models/no_3d_perception_long6000.npz ] || jaxdc export --checkpoint "$a6" --out models/no_3d_perception_long6000.npz
# And its step 3000 on the validation scenes, against the shipped run's step 3000
# (scenes100_long3000_photometric10_smoothness001: the same schedule to there): a 3000-step pair of the 3-D ablation.
# Validation only.
a3=no_3d_perception_scenes100_long6000_photometric10_smoothness001_step3000
[ -f "evals/val/$a3/results.json" ] || jaxdc eval --checkpoint "$a6/checkpoints/3000" --data val --out "evals/val/$a3"
[ -f "evals/reach/$a3/reach.json" ] || jaxdc reach --checkpoint "$a6/checkpoints/3000" --data val --k 8,16 \
    --out "evals/reach/$a3"
# Neighbour reach on the validation scenes: the best one step, and T greedy steps, from each run's D0.
for name in full full_seed1 full_seed2 no_attention no_3d_perception no_3d_perception_seed1 no_3d_perception_seed2 \
    k16 logit_scale10 steps6 no_smoothness gt_ceiling no_d0_loss mlp32x3 long3000 \
    no_3d_perception_long3000 no_attention_long3000 scenes100_long3000 long6000 scenes100_long6000 prop_only \
    prop_only_gt prop_only_gt_2d dilation2 no_3d_perception_dilation2 image_guidance width32 edge_aware10 \
    gt_ceiling_long3000 gt_ceiling_scenes100_long3000 photometric10 min_reprojection no_photometric ssim_min \
    intensity255 ssim_min_photometric10 holdout50 adjacent4 photometric25_smoothness001 \
    photometric10_smoothness001 photometric25_edge_aware10 finetune_photometric25_smoothness001 finetune_recipe \
    long3000_seed1 robust01 photometric10_robust01 scenes100_long3000_photometric10_smoothness001 \
    scenes100_long3000_photometric10_robust01 long3000_photometric10_smoothness001 \
    scenes100_long6000_photometric10_smoothness001 no_3d_perception_scenes100_long6000_photometric10_smoothness001; do
  [ -f "evals/reach/$name/reach.json" ] || jaxdc reach --checkpoint "runs/$name" --data val --k 8,16 \
      --out "evals/reach/$name"
done
# The kinds of the input's error (reach.md's second table, `jaxdc.eval.edge_errors`, added after the runs above):
# the shipped model, its 3-D ablation and long3000 again from their exported model files (their runs' last
# checkpoints, so the first table comes out the same).
kinds() {  # name, model file
  grep -q error_kinds "evals/reach/$1/reach.json" 2>/dev/null || jaxdc reach --checkpoint "$2" --data val --k 8,16 \
      --out "evals/reach/$1" --overwrite
}
kinds scenes100_long6000_photometric10_smoothness001 "$(python -m jaxdc.pretrained furnished)"
kinds no_3d_perception_scenes100_long6000_photometric10_smoothness001 "$here/models/no_3d_perception_long6000.npz"
kinds long3000 "$here/models/long3000.npz"
# The recipe at a larger image size, 144x192 (2.25 times the pixels; the same scenes, cameras and 500 sparse points,
# so the 7 x 7 window covers a smaller part of the scene): data144 and val144 render data's and val's scenes at that
# size. Evaluated on val144 against the baselines at the same size, so it is compared with the 96x128 runs through
# its ratios (RMSE to linear interpolation's, propagation over its D0), not its metres; summarise.py leaves it out of
# its tables. Rule fixed before the result: taken further (3000 steps, with its 3-D ablation) only if its RMSE is a
# smaller fraction of linear's than every seed of full's (0.887-0.921 x) and its propagation improves its D0 by at
# least 1.5 % (twice any 1200-step seed's). Validation only. ~45 min.
[ -d data144 ] || jaxdc synth --style furnished --out data144 --scenes 30 --frames 8 --height 144 --width 192 --seed 0 \
    --test-scenes 5
[ -d val144 ] || jaxdc synth --style furnished --out val144 --scenes 10 --frames 8 --height 144 --width 192 --seed 1 \
    --test-scenes 5
[ -f data144/poses_train.npz ] || jaxdc poses --data data144 --split train --workers 2
[ -d runs/size144x192/checkpoints ] || jaxdc train --config synthetic --set data.root=data144 --set data.height=144 \
    --set data.width=192 --set train.workdir=runs/size144x192
[ -f evals/val144/size144x192/results.json ] || jaxdc eval --checkpoint runs/size144x192 --data val144 \
    --out evals/val144/size144x192
[ -f evals/reach144/size144x192/reach.json ] || jaxdc reach --checkpoint runs/size144x192 --data val144 --k 8,16 \
    --out evals/reach144/size144x192
# The shipped model (trained at 96x128) on val144 as it is: how it fares at a size it was not trained at; and long3000,
# shipped before it, from its committed model file.
[ -f evals/val144/shipped/results.json ] || jaxdc eval --data val144 --out evals/val144/shipped
[ -f evals/val144/long3000/results.json ] || jaxdc eval --checkpoint "$here/models/long3000.npz" --data val144 \
    --out evals/val144/long3000
# After `jaxdc reach`'s kinds of error showed a third of the edge band's error to be D0 on another surface of the
# window (misplaced edges: a pixel's 3-D nearest then all lie on that wrong surface): the recipe with the 4-ring of
# image neighbours fixed among the k = 8 slots, the other 4 the 3-D nearest of the rest (model.fixed_neighbours=4,
# not the paper), 1200 steps. Validation only, against full (three seeds) and no_3d_perception.
variant fixed4 --set model.fixed_neighbours=4
[ -f evals/reach/fixed4/reach.json ] || jaxdc reach --checkpoint runs/fixed4 --data val --k 8,16 --out evals/reach/fixed4
# After fixed4: whether a D0 that blurs its edges (mixed depths, which the 3-D set can reach, where steps drawn in
# the wrong place are out of its reach: results/propagation_learnability) lets the 3-D propagation repair it. D0's
# head reads the decoder at 1/2 and 1/4 and is upsampled bilinearly (model.d0_stride, not the paper), 1200 steps,
# with stride 2's 3-D ablation. Validation only, against full (three seeds) and no_3d_perception.
variant d0_stride2 --set model.d0_stride=2
variant no_3d_perception_d0_stride2 --set model.d0_stride=2 --set model.perception_3d=False
variant d0_stride4 --set model.d0_stride=4
for name in d0_stride2 no_3d_perception_d0_stride2 d0_stride4; do
  [ -f "evals/reach/$name/reach.json" ] || jaxdc reach --checkpoint "runs/$name" --data val --k 8,16 --out "evals/reach/$name"
done
python "$here/../synthetic_recipe/summarise.py" .
