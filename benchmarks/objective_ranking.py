"""Does the training objective rank the true depth first? Eq. 12 as the synthetic recipe weighs it (and as each of
VARIANTS does), evaluated on the true depth, on the true depth blurred, and on a trained model's and linear
interpolation's depths, on that model's training scenes.

    python benchmarks/objective_ranking.py [--out results/objective_ranking] [--model FILE] [--quick]

Frames as in `photometric_signal.py` (`training_frames`: the furnished training scenes of seed 0 at 96x128, frames
i - 2 and i + 2, the TRUE relative poses, 500 uniform sparse points of the sensor depth). Each depth map D of frame
i gets the recipe's loss L(D) = sparse MSE + gamma_1 photometric + gamma_2 smoothness, computed by
`jaxdc.losses.total_loss` itself (one depth, `d0_weight=0`), with the same LossConfig as training
(configs/synthetic.py's `loss`, and each VARIANTS override on it). Depths:
  true        the rendered depth;
  blur s      the true depth under a Gaussian blur of s pixels (BLURS): a depth that is right except that every
              edge is a ramp, the way a network that hedges across an edge predicts it;
  D0, final   --model's (as in `photometric_signal.py`: by default long3000, the furnished model shipped when this
              study was made); linear: `jaxdc.eval.baselines.linear_fill` of the sparse points.
An objective whose minimum is the truth scores every other depth higher: delta = L(D) - L(true) > 0. Where a blurred
truth scores lower (delta < 0), training that minimises the objective is pulled towards ramps at the edges, whatever
the network. The report gives, per variant, the mean delta over the frames and the share of frames where the depth
scores below the truth, and for the recipe the delta split into its three weighted terms.
--quick: one scene at 24x32 (to check that the script runs; its numbers mean nothing).

Writes objective_ranking.json and objective_ranking.md in --out.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import sys

import cv2
import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
# A sibling script: its frames, poses and command line.
from photometric_signal import OFFSETS, SEED, relative_pose, run_study, training_frames  # noqa: E402

from jaxdc.config import load_config  # noqa: E402
from jaxdc.losses import LossConfig, total_loss  # noqa: E402

BLURS = (0.5, 1.0, 2.0, 4.0)  # Gaussian sigma, pixels
# name -> overrides of the recipe's LossConfig, named as results/furnished_recipe's runs of the same loss (smoothness001,
# photometric25, robust003, robust03 and robust1 were evaluated here only, never trained)
VARIANTS = {"recipe": {}, "no_photometric": {"geometry_consistency": False},
            "photometric10": {"gamma_photometric": 1.0}, "intensity255": {"intensity_scale": 255.0},
            "ssim_min": {"photometric_ssim": 0.85, "photometric_reduction": "min"},
            "edge_aware10": {"smoothness_edge_aware": 10.0}, "no_smoothness": {"gamma_smoothness": 0.0},
            "smoothness001": {"gamma_smoothness": 0.01},
            "photometric10_smoothness001": {"gamma_photometric": 1.0, "gamma_smoothness": 0.01},
            "photometric25_smoothness001": {"gamma_photometric": 2.5, "gamma_smoothness": 0.01},
            "photometric25": {"gamma_photometric": 2.5},
            "photometric25_edge_aware10": {"gamma_photometric": 2.5, "smoothness_edge_aware": 10.0},
            "robust003": {"smoothness_robust": 0.003}, "robust01": {"smoothness_robust": 0.01},
            "robust03": {"smoothness_robust": 0.03}, "robust1": {"smoothness_robust": 0.1},
            "photometric10_robust01": {"gamma_photometric": 1.0, "smoothness_robust": 0.01}}
TERMS = ("sparse_mse", "photometric", "smoothness")
KEYS = ("loss",) + TERMS  # what `objective_terms` returns, in this order in the per-frame rows


def depth_names() -> list[str]:
    return ["true"] + [f"blur {s:g}" for s in BLURS] + ["D0", "final", "linear"]


def blurred(depth: np.ndarray, sigma: float) -> np.ndarray:
    """depth (H,W) metres under a Gaussian blur of sigma pixels (edges reflected)."""
    return cv2.GaussianBlur(depth.astype(np.float32), (0, 0), sigma, borderType=cv2.BORDER_REFLECT)


@functools.partial(jax.jit, static_argnames="config")
def objective_terms(depth, batch, config: LossConfig) -> dict:
    """Eq. 12 of one depth (N,H,W,1) by `total_loss` (the training loss itself): {KEYS} scalars."""
    config = dataclasses.replace(config, d0_weight=0.0, step_weights=())
    _, metrics = total_loss({"d0": depth, "depths": depth[None]}, batch, config)
    return {key: metrics[key] for key in KEYS}


def frame_batch(sequence, i: int, sparse: np.ndarray) -> dict:
    """The training batch of frame i alone (batch 1, every pose valid: the true ones)."""
    adjacent = [i + offset for offset in OFFSETS]
    return {"rgb": jnp.asarray(sequence.rgb[i][None], jnp.float32),
            "rgb_adj": jnp.asarray(np.stack([sequence.rgb[j] for j in adjacent])[None], jnp.float32),
            "sparse": jnp.asarray(sparse[None, ..., None], jnp.float32),
            "K": jnp.asarray(sequence.K[None], jnp.float32),
            "pose": jnp.asarray(np.stack([relative_pose(sequence, i, j) for j in adjacent])[None], jnp.float32),
            "pose_valid": jnp.ones((1, len(adjacent)), jnp.float32)}


def ranking_statistics(scenes: int, height: int, width: int, forward, base: LossConfig,
                       variants: dict = VARIANTS) -> dict:
    """Per variant (name -> LossConfig overrides on `base`) and depth: the mean over frames of L(D) - L(true) and of
    each unweighted term's difference, and the share of frames with L(D) < L(true); the truth's mean terms; the
    weights used."""
    configs = {name: dataclasses.replace(base, **overrides) for name, overrides in variants.items()}
    names = depth_names()
    rows = {variant: {name: [] for name in names} for variant in configs}  # per frame: KEYS
    frames = 0
    for sequence, i, sparse, depths in training_frames(scenes, height, width, forward):
        frames += 1
        depths = {"true": depths["true"], **{f"blur {s:g}": blurred(depths["true"], s) for s in BLURS},
                  **{name: depths[name] for name in ("D0", "final", "linear")}}
        batch = frame_batch(sequence, i, sparse)
        for variant, config in configs.items():
            for name in names:
                terms = objective_terms(jnp.asarray(depths[name][None, ..., None], jnp.float32), batch, config)
                rows[variant][name].append([float(terms[key]) for key in KEYS])
    result = {"scenes": scenes, "frames": frames, "height": height, "width": width, "offsets": list(OFFSETS),
              "blurs": list(BLURS), "variants": {}}
    for variant, config in configs.items():
        truth = np.asarray(rows[variant]["true"])
        by_depth = {}
        for name in names:
            delta = np.asarray(rows[variant][name]) - truth
            by_depth[name] = {"delta_loss": float(delta[:, 0].mean()),
                              "below_truth": float(np.mean(delta[:, 0] < 0)),
                              "delta_terms": {key: float(delta[:, 1 + t].mean()) for t, key in enumerate(TERMS)}}
        gamma_1 = config.gamma_photometric if config.geometry_consistency else 0.0
        result["variants"][variant] = {
            "overrides": variants[variant], "weights": {"sparse_mse": config.sparse_weight, "photometric": gamma_1,
                                                        "smoothness": config.gamma_smoothness},
            "truth": {key: float(truth[:, t].mean()) for t, key in enumerate(KEYS)},
            "depths": by_depth}
    return result


def ranking_markdown(result: dict) -> str:
    names = depth_names()[1:]
    lines = ["# Does the training objective rank the true depth first?", "",
             f"Written by `python benchmarks/objective_ranking.py`: {result['frames']} frames of {result['scenes']} "
             f"furnished training scenes (seed {SEED}) at {result['height']}x{result['width']}, frames "
             f"i{result['offsets'][0]:+d} and i{result['offsets'][1]:+d} with the true poses. Each cell: the mean "
             "over the frames of L(D) - L(true), Eq. 12 as `jaxdc.losses.total_loss` computes it with the "
             "variant's weights (> 0: the objective prefers the truth), and in brackets the share of frames where "
             "D scores below the truth. blur s: the true depth under a Gaussian blur of s pixels.", "",
             "| variant | L(true) | " + " | ".join(names) + " |",
             "| --- | ---: | " + " | ".join("---:" for _ in names) + " |"]
    for variant, entry in result["variants"].items():
        cells = [f"{entry['depths'][n]['delta_loss']:+.4g} ({100 * entry['depths'][n]['below_truth']:.0f} %)"
                 for n in names]
        lines.append(f"| {variant} | {entry['truth']['loss']:.4g} | " + " | ".join(cells) + " |")
    recipe = result["variants"]["recipe"]
    weights = recipe["weights"]
    lines += ["", "The recipe's delta split into its weighted terms (weight x mean difference of the term; the "
              f"weights: sparse {weights['sparse_mse']:g}, photometric {weights['photometric']:g}, smoothness "
              f"{weights['smoothness']:g}):", "",
              "| depth | sparse MSE | photometric | smoothness | total |", "| --- | ---: | ---: | ---: | ---: |"]
    for name in names:
        entry = recipe["depths"][name]
        parts = [weights[key] * entry["delta_terms"][key] for key in TERMS]
        lines.append(f"| {name} | " + " | ".join(f"{p:+.4g}" for p in parts) + f" | {entry['delta_loss']:+.4g} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    loss = load_config("synthetic").loss
    return run_study(argv, __doc__.splitlines()[0], "objective_ranking",
                     lambda scenes, height, width, forward: ranking_statistics(scenes, height, width, forward, loss),
                     ranking_markdown)


if __name__ == "__main__":
    sys.exit(main())
