"""Whether the propagation alone, trained on the truth, can repair a trained network's own D0 (the furnished
validation scenes), over 3-D and over 2-D neighbours, with the network's guidance and with noise.

    python benchmarks/propagation_on_trained_d0.py [--out results/propagation_on_trained_d0] [--quick]

The counterpart of benchmarks/propagation_learnability.py (two-plane scenes, D0 blurred or shifted by hand) on the
D0 a trained network really makes. It renders the furnished validation scenes as results/furnished_recipe/run.sh
does (`jaxdc synth --style furnished --scenes 10 --frames 8 --height 96 --width 128 --seed 1 --test-scenes 5`,
seconds, in a temporary folder), runs the shipped furnished model (`jaxdc/pretrained/furnished.npz`) on IMAGES
frames of its train split (to train on) and IMAGES of its test split (to evaluate on), frames spread evenly over
the scenes, each with the 500 sparse points of `jaxdc eval`, and keeps the propagation's input (D0 with the sparse
points re-inserted) and the guidance. No scene of the recipe's test split is used.
Then a propagation of the model's own shape (k, C, width, layers, window, T), from fresh
parameters (one seed for every variant), is trained alone on the dense truth (`jaxdc.bench.fit_propagation`: MSE
over the valid pixels, Adam LEARNING_RATE, STEPS steps) with the model's guidance or with noise of std 0.1 in its
place, over 3-D and over 2-D neighbours. Reported, pooled over pixels: RMSE of D0 and of the trained propagation on
the training frames (what it can fit) and on the evaluation frames (what carries over), beside the untrained
propagation's (the same fresh parameters: what its initial smoothing does), the training loss's first
and last 10 %, and on the evaluation frames the RMSE per kind of D0's error in the edge band
(`jaxdc.eval.edge_errors`) before and after.
--quick: 2 scenes of 2 frames at 40x48, 2 images, 4 steps (to check that the script runs; its numbers mean little).

Writes propagation_on_trained_d0.json and .md in --out.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time

import jax.numpy as jnp
import numpy as np
from flax import nnx

from jaxdc.bench import programs
from jaxdc.bench.fit_propagation import final_depth, fit_to_truth
from jaxdc.bench.measure import machine_info
from jaxdc.bench.report import save_results
from jaxdc.data.pipeline import make_eval_batches
from jaxdc.data.synth import render_dataset
from jaxdc.eval.edge_errors import KINDS, ErrorKinds
from jaxdc.eval.evaluate import data_setting
from jaxdc.eval.metrics import EdgeBand
from jaxdc.model.diagnostics import propagation_input
from jaxdc.model.propagation import Propagation
from jaxdc.pretrained import shipped_model_path
from jaxdc.workflows.evaluate_checkpoints import load_networks

MODEL = "furnished"  # the shipped model whose D0 is repaired
FULL = dict(scenes=10, frames=8, height=96, width=128, test_scenes=5, images=8, steps=400)
QUICK = dict(scenes=2, frames=2, height=40, width=48, test_scenes=1, images=2, steps=4)
LEARNING_RATE = 1e-3
NOISE_STD = 0.1
VARIANTS = (("3-D", "model"), ("3-D", "noise"), ("2-D", "model"), ("2-D", "noise"))  # (neighbours, guidance)


def frames(net, root: str, split: str, count: int) -> dict:
    """`count` frames of `split` spread evenly over its images: rgb, sparse, K, gt and the propagation's input
    ("guidance", "depth": D0 with the sparse points re-inserted), as jnp arrays, and "protocol"."""
    config, protocol = data_setting(net.config, root)
    batches = [{key: np.asarray(batch[key])[np.asarray(batch["index"]) >= 0] for key in ("rgb", "sparse", "K", "gt")}
               for batch in make_eval_batches(config, root, split, config.eval.sparsity[0])]
    every = {key: np.concatenate([batch[key] for batch in batches]) for key in batches[0]}
    chosen = np.linspace(0, len(every["gt"]) - 1, count).round().astype(int)
    data = {key: jnp.asarray(value[chosen], jnp.float32) for key, value in every.items()}
    data["guidance"], data["depth"] = propagation_input(net.model, data["rgb"], data["sparse"])
    data["valid"] = (data["gt"] > protocol.min_depth) & (data["gt"] < protocol.max_depth)
    return data | {"protocol": protocol}


def pooled_rmse(depth: jnp.ndarray, data: dict) -> float:
    """RMSE over every valid pixel of the frames, metres."""
    return float(jnp.sqrt(jnp.sum(jnp.where(data["valid"], (depth - data["gt"]) ** 2, 0.0)) / jnp.sum(data["valid"])))


def run_variant(net, data: dict, sizes: dict, perception_3d: bool, model_guidance: bool) -> dict:
    """Trains one variant's propagation from the shared fresh parameters; its numbers."""
    config = dataclasses.replace(net.config.model, perception_3d=perception_3d)
    propagation = Propagation(config, rngs=nnx.Rngs(0))
    rng = np.random.default_rng(1)
    inputs = {}
    for split, frames_of in data.items():
        guidance = frames_of["guidance"] if model_guidance else \
            jnp.asarray(rng.normal(0, NOISE_STD, frames_of["guidance"].shape), jnp.float32)
        inputs[split] = {"guidance": guidance, "depth": frames_of["depth"], "sparse": frames_of["sparse"],
                         "K": frames_of["K"]}
    train, test = data["train"], data["test"]
    before = {split: final_depth(propagation, inputs[split]) for split in data}
    started = time.time()
    trained, losses = fit_to_truth(propagation, inputs["train"], train["gt"], train["valid"], sizes["steps"],
                                   LEARNING_RATE)
    after = {split: final_depth(trained, inputs[split]) for split in data}
    kinds = ErrorKinds(test["protocol"], EdgeBand(), config.window_radius, config.window_dilation,
                       EdgeBand().threshold / 2, ["D0", "trained"])
    kinds.add_batch({"D0": np.asarray(test["depth"]), "trained": np.asarray(after["test"])}, np.asarray(test["gt"]))
    tail = max(1, len(losses) // 10)
    return {"neighbours": "3-D" if perception_3d else "2-D", "guidance": "model" if model_guidance else "noise",
            **{f"{split}_{what}_rmse": pooled_rmse(depth, data[split]) for split in data
               for what, depth in (("d0", data[split]["depth"]), ("untrained", before[split]),
                                   ("trained", after[split]))},
            "train_loss_first": float(np.mean(losses[:tail])), "train_loss_last": float(np.mean(losses[-tail:])),
            "test_edge_band_kinds": [row for row in kinds.record()["rows"] if row["region"] == "edge band"],
            "train_s": time.time() - started}


def gain(before: float, after: float) -> str:
    return f"{100 * (1 - after / before):.1f} %"


def render(result: dict) -> str:
    s, m = result["sizes"], result["model"]
    lines = ["# Can the propagation learn to repair a trained network's D0?", "",
             f"The shipped `{MODEL}` model's D0 and guidance on {s['images']} training and {s['images']} evaluation "
             f"frames of the furnished validation scenes ({s['height']}x{s['width']}); a propagation of its shape "
             f"(k={m['k']} C={m['channels']} hidden={m['hidden']} L={m['layers']} r={m['radius']} T={m['steps']}) "
             f"trained alone from fresh parameters on the dense truth (MSE, Adam {LEARNING_RATE:g}, {s['steps']} "
             "steps), with the model's guidance or noise in its place. RMSE pooled over valid pixels, metres. "
             "Regenerate: `python benchmarks/propagation_on_trained_d0.py`.", "",
             "| neighbours | guidance | train: D0 / untrained / trained RMSE | train gain | "
             "evaluation: D0 / untrained / trained RMSE | evaluation gain | train loss first / last 10 % |",
             "| --- | --- |" + " ---: |" * 5]
    for r in result["variants"]:
        cells = [f"{r[f'{split}_d0_rmse']:.4f} / {r[f'{split}_untrained_rmse']:.4f} / {r[f'{split}_trained_rmse']:.4f} | "
                 f"{gain(r[f'{split}_d0_rmse'], r[f'{split}_trained_rmse'])}" for split in ("train", "test")]
        lines.append(f"| {r['neighbours']} | {r['guidance']} | {cells[0]} | {cells[1]} | "
                     f"{r['train_loss_first']:.4f} / {r['train_loss_last']:.4f} |")
    lines += ["", "## The evaluation frames' edge band, per kind of D0's error", "",
              "Kinds against the true depths of each pixel's window (jaxdc/eval/edge_errors.py): share of the band's "
              "pixels and of D0's squared error there; RMSE D0 → trained, pooled over the kind's pixels.", "",
              "| neighbours | guidance | " + " | ".join(KINDS) + " |", "| --- | --- |" + " ---: |" * len(KINDS)]
    for r in result["variants"]:
        cells = []
        for row in r["test_edge_band_kinds"][:len(KINDS)]:
            rmse = row["rmse"]
            cells.append("–" if not row["pixels"] else
                         f"{100 * row['pixel_share']:.0f} % / {100 * row['error_share']:.0f} %: "
                         f"{rmse['D0']:.3f} → {rmse['trained']:.3f}")
        lines.append(f"| {r['neighbours']} | {r['guidance']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    name = "propagation_on_trained_d0"
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=f"results/{name}")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    sizes = QUICK if args.quick else FULL
    net = load_networks([shipped_model_path(MODEL)])[0]
    with tempfile.TemporaryDirectory() as tmp:
        root = render_dataset(f"{tmp}/val", scenes=sizes["scenes"], frames=sizes["frames"], height=sizes["height"],
                              width=sizes["width"], seed=1, test_scenes=sizes["test_scenes"], style="furnished")
        data = {split: frames(net, root, split, sizes["images"]) for split in ("train", "test")}
    variants = []
    for neighbours, guidance in VARIANTS:
        variants.append(run_variant(net, data, sizes, neighbours == "3-D", guidance == "model"))
        v = variants[-1]
        print(f"[{time.strftime('%H:%M:%S')}] {neighbours} {guidance}: evaluation RMSE {v['test_d0_rmse']:.4f} (D0) -> "
              f"{v['test_trained_rmse']:.4f}", file=sys.stderr, flush=True)
    result = {"sizes": sizes, "model": programs.propagation_shape(net.config.model), "checkpoint": net.checkpoint,
              "variants": variants}
    text = render(result)
    save_results({"machine": machine_info(), "result": result}, text, args.out, name)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
