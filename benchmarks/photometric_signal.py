"""How much more the photometric term charges a wrong depth than the true one, at depth edges and away from them,
for each per-pixel error (the paper's L1; the SSIM mix of `loss.photometric_ssim`) and each reduction over the
adjacent frames (the paper's mean; the per-pixel minimum of `loss.photometric_reduction`; docs/training.md).

    python benchmarks/photometric_signal.py [--out results/photometric_signal] [--model FILE] [--quick]

Scenes: SCENES furnished scenes rendered as `jaxdc synth --style furnished --seed 0` renders the training data
(`render_sequence(scene_seed(SEED, k), FRAMES, 96, 128, style="furnished")`). For every frame i that has frames
i - 2 and i + 2 (the synthetic config's adjacent offsets), with the TRUE relative poses (so pose error plays no
part), the per-pixel error of warp(I_j) against I_i on 0-255 at full resolution (`jaxdc.losses.photometric_error`:
the L1, and (1 - a) L1 + a (1 - SSIM) / 2 with a = SSIM_WEIGHT) for each depth map of frame i:
  true       the true depth;
  D0, final  the initial and final depth of --model (default MODEL: long3000, the furnished model shipped when
             these studies were made, trained on exactly these scenes) from SPARSE_POINTS uniform points of
             the 16-bit sensor depth (as the dataset's default variant draws them);
  linear     the linear interpolation (`jaxdc.eval.baselines.linear_fill`) of the same points.
The two frames' errors are reduced per pixel by their mean or their minimum, over the pixels where every warp of
every depth is valid (for the SSIM error, its whole 3x3 window), and averaged in the edge band
(`jaxdc.eval.metrics.depth_edge_band`, EdgeBand defaults) and over the rest. The signal of a depth is its error minus
the true depth's: what the loss would save by moving it to the truth. An error and reduction whose signal is larger
at the edges tells the network more about where the edges are. The scenes are long3000's training scenes: what its
loss saw (the furnished model shipped now trained on other scenes of the same style).
--quick: one scene at 24x32 (to check that the script runs; its numbers mean nothing).

Writes photometric_signal.json and photometric_signal.md in --out.
"""

from __future__ import annotations

import argparse
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

from jaxdc.bench.measure import machine_info
from jaxdc.bench.report import save_results
from jaxdc.data.io import DEPTH_SCALE
from jaxdc.data.sparse import sample_uniform
from jaxdc.data.synth import render_sequence, scene_seed
from jaxdc.eval.baselines import linear_fill
from jaxdc.eval.evaluate import make_forward
from jaxdc.eval.metrics import EdgeBand, depth_edge_band
from jaxdc.geometry.sampling import inverse_warp
from jaxdc.losses import LossConfig, photometric_error
from jaxdc.train.model_file import load_model_file

SEED = 0
SCENES, FRAMES, HEIGHT, WIDTH = 10, 8, 96, 128
OFFSETS = (-2, 2)
SPARSE_POINTS = 500
DEPTHS = ("true", "D0", "final", "linear")
REDUCTIONS = ("mean", "min")
SSIM_WEIGHT = 0.85
MODEL = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "results", "furnished_recipe", "models",
                     "long3000.npz")
ERRORS = {"L1": LossConfig(intensity_scale=255.0),  # the per-pixel error of each row, on 0-255
          "SSIM": LossConfig(intensity_scale=255.0, photometric_ssim=SSIM_WEIGHT)}

_warp = jax.jit(inverse_warp)  # one compilation per image size, not one per operation


def pair_errors(rgb_i: np.ndarray, rgb_j: np.ndarray, depth: np.ndarray, K: np.ndarray,
                T_ij: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """For each error of ERRORS: its map (H,W) on 0-255 of warp(I_j) against I_i with depth (H,W) metres of view i,
    and where it is defined (H,W) bool. rgb (H,W,3) in [0,1], K (3,3), T_ij (4,4) maps camera-i to camera-j."""
    rgb_i = jnp.asarray(rgb_i[None], jnp.float32)
    warped, valid = _warp(jnp.asarray(rgb_j[None], jnp.float32), jnp.asarray(depth[None, ..., None], jnp.float32),
                          jnp.asarray(K[None], jnp.float32), jnp.asarray(T_ij[None], jnp.float32))
    out = {}
    for kind, config in ERRORS.items():
        error, defined = photometric_error(rgb_i, warped, valid, config)
        out[kind] = (np.asarray(error)[0, ..., 0], np.asarray(defined)[0, ..., 0] > 0)
    return out


def reduce_frames(errors: np.ndarray, how: str) -> np.ndarray:
    """(J,H,W) errors of the adjacent frames -> (H,W) by their mean or their minimum."""
    return errors.mean(axis=0) if how == "mean" else errors.min(axis=0)


def training_frames(scenes: int, height: int, width: int, forward):
    """Every frame i of the first `scenes` training scenes that has frames i + OFFSETS, with its depth maps.

    Yields (sequence, i, sparse, depths): the rendered `jaxdc.data.synth` sequence, the frame index, the sparse map
    (H,W) metres of SPARSE_POINTS uniform points of the 16-bit sensor depth, and depths {name: (H,W) metres} for
    DEPTHS (D0 and final from forward(rgb (1,H,W,3), sparse (1,H,W,1), K (1,3,3)) -> (d0, final) (1,H,W,1)).
    """
    for scene in range(scenes):
        sequence = render_sequence(scene_seed(SEED, scene), FRAMES, height, width, style="furnished")
        for i in range(-min(OFFSETS), FRAMES - max(OFFSETS)):
            quantised = np.round(sequence.sensor_depth[i] * DEPTH_SCALE) / DEPTH_SCALE
            rng = np.random.default_rng(np.random.SeedSequence((SEED, scene, i)))
            sparse = sample_uniform(quantised, SPARSE_POINTS, rng)
            d0, final = forward(sequence.rgb[i][None].astype(np.float32), sparse[None, ..., None].astype(np.float32),
                                sequence.K[None].astype(np.float32))
            yield sequence, i, sparse, {"true": sequence.depth[i], "D0": d0[0, ..., 0], "final": final[0, ..., 0],
                                        "linear": linear_fill(sparse)}


def relative_pose(sequence, i: int, j: int) -> np.ndarray:
    """T_ij (4,4): camera-i to camera-j coordinates, from the sequence's true camera-to-world poses."""
    return np.linalg.inv(sequence.cam_to_world[j]) @ sequence.cam_to_world[i]


def signal_statistics(scenes: int, height: int, width: int, forward) -> dict:
    """Per error, reduction and depth the mean error in the edge band and off it (module docstring); pixel counts."""
    regions = ("edge", "rest")
    sums = {(kind, how, name, region): 0.0
            for kind in ERRORS for how in REDUCTIONS for name in DEPTHS for region in regions}
    counts = {(kind, region): 0 for kind in ERRORS for region in regions}
    for sequence, i, _, depths in training_frames(scenes, height, width, forward):
        errors = {kind: {} for kind in ERRORS}
        valid = {kind: np.ones((height, width), bool) for kind in ERRORS}
        for name, depth in depths.items():
            per_frame = [pair_errors(sequence.rgb[i], sequence.rgb[i + offset], depth, sequence.K,
                                     relative_pose(sequence, i, i + offset)) for offset in OFFSETS]
            for kind in ERRORS:
                errors[kind][name] = np.stack([frame[kind][0] for frame in per_frame])
                for frame in per_frame:
                    valid[kind] &= frame[kind][1]
        edge = depth_edge_band(sequence.depth[i], sequence.depth[i] > 0, EdgeBand())
        for kind in ERRORS:
            for region, mask in (("edge", valid[kind] & edge), ("rest", valid[kind] & ~edge)):
                counts[(kind, region)] += int(mask.sum())
                for how in REDUCTIONS:
                    for name in DEPTHS:
                        sums[(kind, how, name, region)] += float(reduce_frames(errors[kind][name], how)[mask].sum())
    return {"scenes": scenes, "frames": FRAMES, "height": height, "width": width, "offsets": list(OFFSETS),
            "ssim_weight": SSIM_WEIGHT,
            "pixels": {kind: {region: counts[(kind, region)] for region in regions} for kind in ERRORS},
            "error": {kind: {how: {name: {region: sums[(kind, how, name, region)] / max(counts[(kind, region)], 1)
                                          for region in regions} for name in DEPTHS} for how in REDUCTIONS}
                      for kind in ERRORS}}


def signal_markdown(result: dict) -> str:
    pixels = "; ".join(f"{kind}: {p['edge']} edge-band and {p['rest']} other pixels"
                       for kind, p in result["pixels"].items())
    lines = ["# Photometric signal at depth edges: L1 and SSIM, mean and per-pixel minimum over the adjacent frames",
             "", f"Written by `python benchmarks/photometric_signal.py`: {result['scenes']} furnished scenes x "
             f"{result['frames']} frames at {result['height']}x{result['width']} (the training scenes of seed "
             f"{SEED}), frames i{result['offsets'][0]:+d} and i{result['offsets'][1]:+d} warped into frame i with the "
             f"true poses ({pixels}). Error on 0-255 at full resolution: L1 the channel-mean L1, SSIM "
             f"{1 - result['ssim_weight']:.2f} L1 + {result['ssim_weight']:.2f} (1 - SSIM) / 2. Signal: a depth's "
             "error minus the true depth's (what the loss saves by moving it to the truth); ratio: its error over "
             "the true depth's.", "",
             "| error | reduction | depth | error, edge band | error, rest | signal, edge band | signal, rest "
             "| ratio, edge band | ratio, rest |",
             "| --- | --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for kind, by_reduction in result["error"].items():
        for how, table in by_reduction.items():
            true_edge, true_rest = table["true"]["edge"], table["true"]["rest"]
            for name in DEPTHS:
                edge, rest = table[name]["edge"], table[name]["rest"]
                lines.append(f"| {kind} | {how} | {name} | {edge:.2f} | {rest:.2f} | {edge - true_edge:.2f} "
                             f"| {rest - true_rest:.2f} | {edge / true_edge:.2f} | {rest / true_rest:.2f} |")
    return "\n".join(lines)


def run_study(argv: list[str] | None, description: str, name: str, statistics, markdown) -> int:
    """The command line this script and its siblings share: `statistics(scenes, height, width, forward)`
    of the --model network (a dict), saved with the machine and the model's provenance as NAME.json and
    `markdown(result)` as NAME.md under --out (default results/NAME); --quick: one scene at 24x32."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--out", default=f"results/{name}")
    parser.add_argument("--model", default=MODEL,
                        help="a model file (`jaxdc export`); default: long3000, trained on these scenes")
    parser.add_argument("--quick", action="store_true", help="one scene at 24x32")
    args = parser.parse_args(argv)
    scenes, height, width = (1, 24, 32) if args.quick else (SCENES, HEIGHT, WIDTH)
    model, _, provenance = load_model_file(args.model)
    result = statistics(scenes, height, width, make_forward(model))
    result["model"] = provenance
    text = markdown(result)
    save_results({"machine": machine_info(), "result": result}, text, args.out, name)
    print(text)
    return 0


def main(argv: list[str] | None = None) -> int:
    return run_study(argv, __doc__.splitlines()[0], "photometric_signal", signal_statistics, signal_markdown)


if __name__ == "__main__":
    sys.exit(main())
