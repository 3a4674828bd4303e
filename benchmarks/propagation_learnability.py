"""Whether the propagation alone can learn to repair a wrong depth edge (blurred, or a sharp one in the wrong
place), over 3-D and over 2-D neighbours, with guidance that says which side of the edge a pixel is on and with
guidance that says nothing.

    python benchmarks/propagation_learnability.py [--out results/propagation_learnability] [--quick]

A control experiment for the furnished recipe's finding that the trained propagation barely changes D0
(docs/evaluation.md). Nothing but the propagation is trained, on the dense true depth (MSE), so the question is
only whether its parameterisation (psi's attention over the k nearest window candidates, phi's feature update) can
express and find a repair when one exists.
Scenes (numpy, seeded): IMAGES images of H x W, each two fronto-parallel planes (near 1.5-2.5 m, far 3.5-5 m)
split by a straight edge of random angle through the middle third; no sparse points. D0 is either the true
depth blurred by a Gaussian of BLUR_PX pixels ("blur": mixed depths at the edge) or the same two planes with the
edge moved SHIFT_PX pixels into the far plane ("shift": a sharp edge in the wrong place, every D0 on a true
plane). Guidance (C channels): noise of std 0.1, and in the "side" variant channel 0 is +1 on the near side and
-1 on the far side. Training images and
evaluation images are drawn with different seeds.
The propagation is the synthetic config's (`configs/synthetic.py`: k, C, hidden width, MLP layers, window radius,
T), trained with Adam for STEPS steps; each of the eight variants (and each width row) starts from the same
initial parameters.
Reported on the evaluation images: RMSE of D0, of the untrained and the trained propagation, and the one-step
reach (the truth clipped into the range of the pixel's and its neighbours' D0: the best any one step's weights
could do, `jaxdc reach`'s bound). Then the blur's width: the 3-D set with noise guidance on D0 blurred by each of
WIDER_BLURS_PX as well. And each D0's error sorted into `jaxdc reach`'s kinds (`jaxdc.eval.edge_errors`: right
surface, other surface, between, beyond; over the edge band of `jaxdc eval`), so that a trained network's D0 can
be set beside these scenes by the kinds' shares.
--quick: 16x24, 2 images, 40 steps (to check that the script runs; its numbers mean little).

Writes propagation_learnability.json and .md in --out.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time

import cv2
import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxdc.bench import programs
from jaxdc.bench.fit_propagation import final_depth, fit_to_truth
from jaxdc.bench.measure import machine_info
from jaxdc.bench.report import save_results
from jaxdc.config import load_config
from jaxdc.eval.edge_errors import KINDS, ErrorKinds
from jaxdc.eval.metrics import EdgeBand, get_protocol
from jaxdc.geometry import gather_neighbours
from jaxdc.model.propagation import Propagation

CONFIG = "synthetic"  # the config of configs/ whose propagation is trained
FULL = dict(height=32, width=48, images=8, steps=400)
QUICK = dict(height=16, width=24, images=2, steps=40)
BLUR_PX = 2.0
WIDER_BLURS_PX = (1.0, 4.0, 6.0)  # the blur-width rows: D0 blurred by these as well (3-D set, noise guidance)
SHIFT_PX = 2.0
FOCAL_PX = 40.0
LEARNING_RATE = 1e-3
# (D0's error, neighbours, guidance)
VARIANTS = tuple((d0, n, g) for d0 in ("blur", "shift") for n in ("3-D", "2-D") for g in ("side", "noise"))


def scenes(count: int, height: int, width: int, channels: int, seed: int, side_channel: bool,
           d0_error: str = "blur", blur_px: float = BLUR_PX) -> dict:
    """{"gt", "d0"} (N, H, W, 1) metres and "guidance" (N, H, W, C) of `count` two-plane scenes (module docstring);
    d0_error "blur" (a Gaussian of blur_px pixels) or "shift"."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:height, 0:width]
    gt, d0, guidance = [], [], []
    for _ in range(count):
        angle = rng.uniform(0, np.pi)
        cu, cv = rng.uniform(width / 3, 2 * width / 3), rng.uniform(height / 3, 2 * height / 3)
        signed_distance = (u - cu) * np.cos(angle) + (v - cv) * np.sin(angle)  # pixels, > 0 on the near side
        near, far = rng.uniform(1.5, 2.5), rng.uniform(3.5, 5.0)
        near_side = signed_distance > 0
        depth = np.where(near_side, near, far).astype(np.float32)
        features = rng.normal(0, 0.1, (height, width, channels)).astype(np.float32)
        if side_channel:
            features[..., 0] = np.where(near_side, 1.0, -1.0)
        gt.append(depth)
        if d0_error == "blur":
            d0.append(cv2.GaussianBlur(depth, (0, 0), blur_px))
        else:
            d0.append(np.where(signed_distance > -SHIFT_PX, near, far).astype(np.float32))
        guidance.append(features)
    return {"gt": jnp.asarray(np.stack(gt))[..., None], "d0": jnp.asarray(np.stack(d0))[..., None],
            "guidance": jnp.asarray(np.stack(guidance))}


def rmse(depth: jax.Array, gt: jax.Array) -> float:
    return float(jnp.sqrt(jnp.mean((depth - gt) ** 2)))


def one_step_reach(propagation: Propagation, d0: jax.Array, gt: jax.Array, K: jax.Array) -> float:
    """RMSE of the truth clipped into [min, max] of the pixel's and its valid neighbours' D0."""
    index, valid, _, _ = propagation.neighbours(d0, K)  # batch 1 for the fixed 2-D pattern: broadcasts
    d_j = jnp.where(valid, gather_neighbours(d0, index)[..., 0], d0)
    low, high = jnp.minimum(d0[..., 0], d_j.min(-1)), jnp.maximum(d0[..., 0], d_j.max(-1))
    return rmse(jnp.clip(gt[..., 0], low, high), gt[..., 0])


def d0_error_kinds(sizes: dict, radius: int, d0_error: str, blur_px: float = BLUR_PX) -> dict:
    """Shares of the edge band's pixels and of D0's squared error there per kind (`jaxdc.eval.edge_errors`, the
    window of `radius`), on the evaluation scenes of that D0."""
    data = scenes(sizes["images"], sizes["height"], sizes["width"], 1, 2, False, d0_error, blur_px)
    kinds = ErrorKinds(get_protocol("synthetic"), EdgeBand(), radius, 1, EdgeBand().threshold / 2, ["d0"])
    kinds.add_batch({"d0": np.asarray(data["d0"])}, np.asarray(data["gt"]))
    return {row["kind"]: {"pixel_share": row["pixel_share"], "error_share": row["error_share"]}
            for row in kinds.record()["rows"] if row["region"] == "edge band" and row["kind"] != "all"}


def run_variant(model_config, sizes: dict, d0_error: str, perception_3d: bool, side_channel: bool,
                blur_px: float = BLUR_PX) -> dict:
    """Trains one variant's propagation from the shared initial parameters; its evaluation numbers."""
    config = dataclasses.replace(model_config, perception_3d=perception_3d, replace_sparse=False)
    propagation = Propagation(config, rngs=nnx.Rngs(0))
    height, width, count = sizes["height"], sizes["width"], sizes["images"]
    channels = config.guidance_channels
    train = scenes(count, height, width, channels, 1, side_channel, d0_error, blur_px)
    test = scenes(count, height, width, channels, 2, side_channel, d0_error, blur_px)
    K = jnp.broadcast_to(jnp.array([[FOCAL_PX, 0, width / 2], [0, FOCAL_PX, height / 2], [0, 0, 1]]), (count, 3, 3))
    inputs = {split: {"guidance": data["guidance"], "depth": data["d0"], "sparse": jnp.zeros_like(data["d0"]), "K": K}
              for split, data in (("train", train), ("test", test))}
    untrained = rmse(final_depth(propagation, inputs["test"]), test["gt"])
    started = time.time()
    trained_propagation, losses = fit_to_truth(propagation, inputs["train"], train["gt"],
                                               jnp.ones(train["gt"].shape, bool), sizes["steps"], LEARNING_RATE)
    d0_rmse, trained = rmse(test["d0"], test["gt"]), rmse(final_depth(trained_propagation, inputs["test"]), test["gt"])
    tail = max(1, len(losses) // 10)
    return {"d0_error": d0_error, "blur_px": blur_px if d0_error == "blur" else None,
            "neighbours": "3-D" if perception_3d else "2-D",
            "guidance": "side" if side_channel else "noise",
            "d0_rmse": d0_rmse, "untrained_rmse": untrained, "trained_rmse": trained,
            "trained_gain": 1 - trained / d0_rmse, "untrained_gain": 1 - untrained / d0_rmse,
            "one_step_reach_rmse": one_step_reach(propagation, test["d0"], test["gt"], K),
            "train_loss_first": float(np.mean(losses[:tail])), "train_loss_last": float(np.mean(losses[-tail:])),
            "train_s": time.time() - started}


def render(result: dict) -> str:
    s, m = result["sizes"], result["model"]
    lines = ["# Can the propagation learn to repair a wrong edge?", "",
             f"The propagation alone (the synthetic config's: k={m['k']} C={m['channels']} hidden={m['hidden']} "
             f"L={m['layers']} r={m['radius']} T={m['steps']}), trained on the true depth (MSE, Adam "
             f"{LEARNING_RATE:g}, {s['steps']} steps) of {s['images']} two-plane scenes of {s['height']}x{s['width']} "
             f"whose D0 is the truth blurred by {BLUR_PX:g} px (\"blur\") or its edge moved {SHIFT_PX:g} px into "
             f"the far plane (\"shift\"); evaluated on {s['images']} other such scenes. "
             "Guidance \"side\": one channel says which side of the edge a pixel is on; \"noise\": it says nothing. "
             "Regenerate: `python benchmarks/propagation_learnability.py`.", "",
             "| D0 | neighbours | guidance | D0 RMSE | untrained RMSE | trained RMSE | trained gain over D0 | "
             "one-step reach RMSE | train loss first / last 10 % |",
             "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for r in result["variants"]:
        lines.append(f"| {r['d0_error']} | {r['neighbours']} | {r['guidance']} | {r['d0_rmse']:.4f} | "
                     f"{r['untrained_rmse']:.4f} | {r['trained_rmse']:.4f} | {100 * r['trained_gain']:.1f} % | "
                     f"{r['one_step_reach_rmse']:.4f} | "
                     f"{r['train_loss_first']:.4f} / {r['train_loss_last']:.4f} |")
    lines += ["", "## The blur's width", "",
              "3-D neighbours, noise guidance, D0 the truth blurred by a Gaussian of each width (the same training).",
              "", "| blur [px] | D0 RMSE | trained RMSE | trained gain over D0 | one-step reach RMSE |",
              "| ---: | ---: | ---: | ---: | ---: |"]
    for r in result["blur_widths"]:
        lines.append(f"| {r['blur_px']:g} | {r['d0_rmse']:.4f} | {r['trained_rmse']:.4f} | "
                     f"{100 * r['trained_gain']:.1f} % | {r['one_step_reach_rmse']:.4f} |")
    lines += ["", "## D0's error by kind", "",
              "The edge band's pixels (within 3 px of a true depth jump of more than 10 %) sorted by the kind of D0's "
              f"error against the true depths of the {2 * m['radius'] + 1}x{2 * m['radius'] + 1} window "
              "(jaxdc/eval/edge_errors.py, `jaxdc reach`'s second table): share of the band's pixels / share of its "
              "squared error.", "",
              "| D0 | " + " | ".join(KINDS) + " |", "| --- |" + " ---: |" * len(KINDS)]
    for row in result["d0_kinds"]:
        cells = [f"{100 * row['kinds'][k]['pixel_share']:.1f} % / {100 * (row['kinds'][k]['error_share'] or 0):.1f} %"
                 for k in KINDS]
        lines.append(f"| {row['d0']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    name = "propagation_learnability"
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=f"results/{name}")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    sizes = QUICK if args.quick else FULL
    model_config = load_config(CONFIG).model
    variants = []
    for d0_error, neighbours, guidance in VARIANTS:
        variants.append(run_variant(model_config, sizes, d0_error, neighbours == "3-D", guidance == "side"))
        print(f"[{time.strftime('%H:%M:%S')}] {d0_error} {neighbours} {guidance}: RMSE "
              f"{variants[-1]['d0_rmse']:.4f} (D0) -> {variants[-1]['trained_rmse']:.4f}", file=sys.stderr, flush=True)
    same_width = next(v for v in variants if (v["d0_error"], v["neighbours"], v["guidance"]) == ("blur", "3-D", "noise"))
    widths = [run_variant(model_config, sizes, "blur", True, False, blur) for blur in WIDER_BLURS_PX]
    widths = sorted(widths + [same_width], key=lambda v: v["blur_px"])
    d0_kinds = [{"d0": f"blur {blur:g} px", "kinds": d0_error_kinds(sizes, model_config.window_radius, "blur", blur)}
                for blur in sorted(WIDER_BLURS_PX + (BLUR_PX,))]
    d0_kinds.append({"d0": f"shift {SHIFT_PX:g} px",
                     "kinds": d0_error_kinds(sizes, model_config.window_radius, "shift")})
    shape = {key: value for key, value in programs.config_propagation(CONFIG).items() if key in programs.SHAPE_KEYS}
    result = {"sizes": sizes, "model": shape, "blur_px": BLUR_PX, "shift_px": SHIFT_PX, "variants": variants,
              "blur_widths": widths, "d0_kinds": d0_kinds}
    text = render(result)
    save_results({"machine": machine_info(), "result": result}, text, args.out, name)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
