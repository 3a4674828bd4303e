"""`jaxdc demo`: the whole method end to end on the embedded synthetic data, written up as a report.

Stages (each timed; all outputs under `out`):

1. render a small synthetic dataset (`jaxdc.data.synth.render_dataset`) -> `out/synthetic`;
2. the offline pose stage on its training split (SIFT + PnP/RANSAC) -> `out/synthetic/poses_train.npz`,
   with its QC summary (success rate, failure reasons, errors against the renderer's exact poses);
3. train the full model from `configs/synthetic.py` (self-supervised: sparse, photometric and
   smoothness terms; no ground truth) -> `out/run` (metrics.jsonl, checkpoints, config.json);
4. evaluate it, its initial depth D0, the shipped rooms model (`jaxdc.pretrained`, as it is: rows
   "Ours (shipped rooms model)", trained on this data's style) and the classical baselines on the held-out
   test scenes -> `out/eval`
   (results.json, tables.md);
5. `out/REPORT.md`: settings, timings, the pose QC, the tables, whether the model beats nearest and
   linear interpolation on RMSE, and the figures (qualitative grid, training curves).

The full demo is sized for a 15-minute budget on 2 CPU cores (its measured run time is in
docs/evaluation.md); `smoke=True` runs the same stages on tiny sizes (the test suite's end-to-end check).
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import time

import numpy as np

from jaxdc.config import Config, apply_overrides, load_config
from jaxdc.eval.baselines import BASELINE_LABELS
from jaxdc.eval.evaluate import D0_SUFFIX, Network, build_tables, evaluate_networks, write_results
from jaxdc.eval.tables import tables_markdown
from jaxdc.pretrained import shipped_label, shipped_model_path
from jaxdc.train.model_file import describe, load_model_file
from jaxdc.workflows.evaluate_checkpoints import load_networks

DEMO_SHIPPED = "rooms"  # the shipped model shown beside the demo's own: trained on the same style of scenes


@dataclasses.dataclass(frozen=True)
class DemoPlan:
    """Sizes of one demo run."""

    scenes: int  # rendered sequences
    test_scenes: int  # the last this many are the held-out test split
    frames: int  # frames per sequence
    height: int  # rendered image height (pixels); test images are evaluated at full size
    width: int  # rendered image width
    overrides: tuple[str, ...]  # config overrides on top of configs/synthetic.py (training length, sizes)
    figure_images: int  # test images shown in the qualitative figure


# Many short sequences rather than a few long ones: 25 training rooms rather than 5 to learn from, and 5
# held-out rooms (40 images) make the test mean less dependent on one room's layout. Training length:
# 300 steps fit the 15-minute budget next to rendering, poses and evaluation (step times of this config:
# benchmarks/results/train_step.md).
FULL = DemoPlan(scenes=30, test_scenes=5, frames=8, height=96, width=128, figure_images=4,
                overrides=("train.num_steps=300", "train.checkpoint_every=100"))
SMOKE = DemoPlan(scenes=2, test_scenes=1, frames=6, height=32, width=48, figure_images=2, overrides=(
    "data.height=32", "data.width=48", "train.num_steps=2", "train.batch_size=2", "train.log_every=1",
    "train.checkpoint_every=2", "model.base_width=8", "model.guidance_channels=8", "model.propagation_steps=2",
    "model.mlp_hidden=8", "model.window_radius=1", "model.num_neighbours=4", "poses.workers=1",
    "eval.sparsity=(200,)"))

MODEL_LABEL = "Ours"


def demo_config(out: str, plan: DemoPlan) -> Config:
    """configs/synthetic.py with the demo's folders and the plan's overrides."""
    config = load_config("synthetic", plan.overrides)
    return apply_overrides(config, [f"data.root={os.path.join(out, 'synthetic')}",
                                    f"train.workdir={os.path.join(out, 'run')}"])


def _rmse_verdict(record: dict, label: str = MODEL_LABEL) -> tuple[bool, str]:
    """Whether the network of row `label` beats nearest and linear interpolation on RMSE at every sparsity,
    as text."""
    lines, ok = [], True
    for points in record["sparsities"]:
        rmse = {e["method"]: e["metrics"]["rmse"] for e in record["results"] if e["sparsity"] == points}
        ours = rmse[label]
        for name in ("nearest", "linear"):
            other = rmse[BASELINE_LABELS[name]]
            beats = ours < other
            ok &= beats
            lines.append(f"- {points} points: {label} RMSE {ours:.4f} vs {BASELINE_LABELS[name]} "
                         f"{other:.4f}: {'better' if beats else 'NOT better'}")
    return ok, "\n".join(lines)


def _figures(config: Config, network: Network, plan: DemoPlan, out: str) -> list[str]:
    """Qualitative grid of the first test images and the training curves; [] without matplotlib."""
    try:
        import matplotlib  # noqa: F401  (the optional 'figures' extra)
    except ImportError:
        return []
    from jaxdc.data.pipeline import make_eval_batches
    from jaxdc.eval.figures import qualitative_grid, training_curves

    samples = []
    for batch in make_eval_batches(config, config.data.root, config.eval.split, config.eval.sparsity[0]):
        _, final = network.forward(batch["rgb"], batch["sparse"], batch["K"])
        for i in np.nonzero(np.asarray(batch["index"]) >= 0)[0]:
            samples.append({"rgb": batch["rgb"][i], "sparse": batch["sparse"][i], "pred": final[i],
                            "gt": batch["gt"][i], "label": f"test image {int(batch['index'][i])}"})
        if len(samples) >= plan.figure_images:
            break
    paths = [qualitative_grid(samples[:plan.figure_images], os.path.join(out, "qualitative.png"),
                              title=f"{MODEL_LABEL}, {config.eval.sparsity[0]} sparse points")]
    metrics = os.path.join(config.train.workdir, "metrics.jsonl")
    if os.path.isfile(metrics):
        paths.append(training_curves(metrics, os.path.join(out, "training_curves.png")))
    return paths


def run_demo(out: str = "demo", smoke: bool = False) -> str:
    """Runs the demo stages (module docstring) into `out`; returns the path of REPORT.md."""
    from jaxdc.data.synth import render_dataset
    from jaxdc.poses.stage import run_pose_command
    from jaxdc.poses.table import PoseTable
    from jaxdc.train.loop import train

    plan = SMOKE if smoke else FULL
    out = os.path.abspath(out)
    os.makedirs(out, exist_ok=True)
    config = demo_config(out, plan)
    timings = {}
    cpu_start = time.process_time()  # CPU seconds of this process (all its threads): load-independent

    def stage(name: str):
        print(f"[demo] {name} ...", flush=True)
        timings[name] = time.monotonic()

    def done(name: str):
        timings[name] = time.monotonic() - timings[name]

    stage("render")
    render_dataset(config.data.root, scenes=plan.scenes, frames=plan.frames, height=plan.height,
                   width=plan.width, seed=config.seed, test_scenes=plan.test_scenes)
    done("render")

    stage("poses")
    pose_path = os.path.join(config.data.root, "poses_train.npz")
    if os.path.exists(pose_path):
        os.remove(pose_path)  # a table of an earlier render must not be resumed into this one
    run_pose_command(config, data=config.data.root, split="train", out=pose_path, workers=None,
                     source=None, summary_only=False)
    pose_summary = PoseTable.load(pose_path).format_summary()
    done("poses")

    stage("train")
    if os.path.isdir(config.train.workdir):
        shutil.rmtree(config.train.workdir)  # the demo's own run folder: a rerun trains afresh
    train(config, resume=False)
    done("train")

    stage("evaluate")
    networks = load_networks([config.train.workdir, shipped_model_path(DEMO_SHIPPED)])
    record = evaluate_networks(networks, config.data.root, ablation=False)
    write_results(record, os.path.join(out, "eval"), heading="Demo evaluation")
    done("evaluate")

    stage("figures")
    figures = _figures(config, networks[0], plan, out)
    done("figures")

    beats, verdict = _rmse_verdict(record)
    shipped_verdict = _rmse_verdict(record, shipped_label(DEMO_SHIPPED))[1]
    cpu = time.process_time() - cpu_start
    report = _report(config, plan, record, pose_summary, verdict, beats, shipped_verdict, figures, timings, cpu,
                     smoke, out)
    path = os.path.join(out, "REPORT.md")
    with open(path, "w") as f:
        f.write(report)
    print(verdict)
    if not beats:
        print("[demo] WARNING: the trained model does not beat nearest and linear interpolation on RMSE")
    return path


def _shipped_note() -> str:
    """What the shipped model's rows are, from its file's provenance."""
    provenance = load_model_file(shipped_model_path(DEMO_SHIPPED))[2]
    made = f" by `{provenance['training_command']}`" if provenance.get("training_command") else ""
    return (f"`{shipped_label(DEMO_SHIPPED)}` is a model the package ships (`jaxdc/pretrained/{DEMO_SHIPPED}.npz`: "
            f"{describe(provenance)}), evaluated as it is, not trained here. It was trained{made} on the data of "
            "the full demo (`jaxdc demo` without `--smoke`): on its training rooms, so its test rooms are held out "
            "from the shipped model as from the model trained here.")


def _report(config: Config, plan: DemoPlan, record: dict, pose_summary: str, verdict: str, beats: bool,
            shipped_verdict: str, figures: list[str], timings: dict, cpu: float, smoke: bool, out: str) -> str:
    num_test = max(e["num_images"] for e in record["results"])
    total = sum(timings.values())
    lines = [
        "# jaxdc demo report" + (" (smoke sizes: numbers are meaningless)" if smoke else ""),
        "",
        "Self-supervised depth completion (3-D perceptual propagation) trained and evaluated end to end on",
        "the procedural synthetic dataset, against classical baselines and the network's own initial depth D0.",
        "",
        "## Settings",
        "",
        f"- data: {plan.scenes} scenes x {plan.frames} frames at {plan.height}x{plan.width}, the last "
        f"{plan.test_scenes} scene(s) held out for testing ({num_test} test images); `{config.data.root}`",
        f"- training: configs/synthetic.py, {config.train.num_steps} steps of batch {config.train.batch_size} "
        f"({config.data.height}x{config.data.width} crops), no ground truth used; `{config.train.workdir}`",
        f"- model: encoder depth {config.model.encoder_depth}, base width {config.model.base_width}, "
        f"{config.model.propagation_steps} propagation steps, k = {config.model.num_neighbours}, "
        f"scaffold {config.model.scaffold}",
        f"- overrides: {', '.join(plan.overrides) or 'none'}",
        "- timings: " + ", ".join(f"{name} {seconds:.0f} s" for name, seconds in timings.items())
        + f"; total {total:.0f} s wall, {cpu:.0f} s CPU in this process (pose workers not counted)",
        "",
        "## Pose stage (training split)",
        "",
        "```",
        pose_summary,
        "```",
        "",
        "## Results",
        "",
        f"The trained model {'beats' if beats else 'does NOT beat'} nearest and linear interpolation on RMSE:",
        "",
        verdict,
        "",
        f"`{MODEL_LABEL}{D0_SUFFIX}` is the encoder-decoder's depth before propagation.",
        "",
        _shipped_note() + " On RMSE:",
        "",
        shipped_verdict,
        "",
        tables_markdown(build_tables(record)),
    ]
    if figures:
        lines += ["## Figures", ""]
        lines += [f"![{os.path.basename(p)}]({os.path.relpath(p, out)})" for p in figures]
    else:
        lines += ["(figures skipped: matplotlib, the 'figures' extra, is not installed)"]
    return "\n".join(lines) + "\n"
