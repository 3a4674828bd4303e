"""Self-supervised adaptation of the shipped model on the real frame's own stereo pair, without ground truth.

    pip install scikit-image
    python benchmarks/real_frame_adaptation.py [--draws 3] [--steps 600] [--out results/real_frame_adaptation]
                                               [--data DIR] [--quick]

The frame is benchmarks/real_frame.py's (Middlebury 2014 Motorcycle as scikit-image ships it) at 96x128. For each
draw i of the sparse points, the test-time draw of real_frame.py's copy i (SPARSE_POINTS uniform points of the
left view's true depth):
  1. a two-frame TUM-format sequence (`adaptation_sequence`): the left view with those points as its depth, and the
     right view, moved into the left camera (`jaxdc.data.middlebury.right_in_left_camera`), with the SAME 3-D
     points projected into it (`points_in_right_view`), so that the sequence holds no depth beyond the left view's
     points; the true poses go to groundtruth.txt, where the pose stage only checks its estimate against them;
  2. docs/pretrained.md's fine-tuning commands, in this process: `jaxdc poses` (SIFT + PnP), then
     `jaxdc train --config synthetic --init furnished` for --steps steps at batch 2 (the sequence has two frames),
     in two arms: "stereo", the commands as documented (the photometric term warps each view into the other), and
     "no_photometric", the same with loss.geometry_consistency=False: what fitting the left view's own points,
     with the smoothness prior, gives without the second view;
  3. every method completes the left view from the same points and is scored on its dense true depth (protocol
     `nyu`, metres): the baselines, the shipped models, and the two adapted runs.
No ground truth reaches training; the adapted runs are scored on the frame they adapted to (test-time adaptation),
which the shipped models never saw. The step count is docs/pretrained.md's rooms fine-tuning length (600), fixed
before any result here; nothing was chosen on this frame.
--quick: 24x32, one draw, 2 steps, the "stereo" arm only and no rooms row (to check that the script runs; its
numbers mean nothing).

Writes real_frame_adaptation.json and real_frame_adaptation.md in --out; the runs' folders (metrics.jsonl,
config.json, and checkpoints, which git ignores) are kept under --out/runs/.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile

import numpy as np

from jaxdc.bench.measure import machine_info
from jaxdc.bench.report import save_results
from jaxdc.data.middlebury import load_stereo_frame, pair_at_size, skimage_data_folder
from jaxdc.data.tum import TumDataset, write_sequence
from jaxdc.errors import InputDataError
from jaxdc.eval.baselines import BASELINE_LABELS
from jaxdc.pretrained import SHIPPED_MODELS, shipped_label

SIZE = (96, 128)  # the shipped models' training size
SPARSE_POINTS = 500  # as benchmarks/real_frame.py
PROTOCOL = "nyu"
LINEAR = BASELINE_LABELS["linear"]
DRAWS = 3
STEPS = 600
ARMS = {"stereo": [], "no_photometric": ["loss.geometry_consistency=False"]}
COLUMNS = (("MAE [m]", "mae"), ("RMSE [m]", "rmse"), ("edge MAE [m]", "edge_mae"), ("rest MAE [m]", "rest_mae"))


def points_in_right_view(sparse: np.ndarray, K: np.ndarray, baseline_m: float) -> np.ndarray:
    """(H,W) sparse depth of the left view -> the same 3-D points in the right view that shares its K.

    A point at (u, v) with depth Z lands at (u - f * baseline / Z, v) with the same depth (a translation along x
    changes no depth); it is rounded to the nearest pixel, the nearer point winning a pixel two points reach.
    """
    v, u = np.nonzero(sparse > 0)
    z = sparse[v, u]
    u_right = np.round(u - K[0, 0] * baseline_m / z).astype(int)
    inside = (u_right >= 0) & (u_right < sparse.shape[1])
    right = np.full(sparse.shape, np.inf)
    np.minimum.at(right, (v[inside], u_right[inside]), z[inside])
    return np.where(np.isfinite(right), right, 0.0)


def adaptation_sequence(folder: str, left: np.ndarray, right: np.ndarray, sparse: np.ndarray, K: np.ndarray,
                        baseline_m: float) -> None:
    """Writes the two-frame sequence of the module docstring in `folder` (right camera at +baseline in x)."""
    right_pose = np.eye(4)
    right_pose[0, 3] = baseline_m
    write_sequence(folder, [left, right], [sparse, points_in_right_view(sparse, K, baseline_m)],
                   [np.eye(4), right_pose], K)


def adapt(sequence: str, workdir: str, size: tuple[int, int], steps: int, overrides: list[str]) -> str:
    """docs/pretrained.md's `jaxdc poses` and `jaxdc train --init furnished` on `sequence` (frames of `size`),
    into `workdir`; returns the run to score (`workdir`)."""
    from jaxdc import cli

    common = ["--set", "data.dataset=tum", "--set", "data.adjacent_offsets=(-1,1)"]
    if cli.main(["poses", "--config", "synthetic", "--data", sequence, "--split", "train", *common]) != 0:
        raise RuntimeError(f"jaxdc poses failed on {sequence}")
    extra = [arg for override in overrides for arg in ("--set", override)]
    code = cli.main(["train", "--config", "synthetic", "--init", "furnished", *common, "--set", f"data.root={sequence}",
                     "--set", f"train.workdir={workdir}", "--set", f"train.num_steps={steps}",
                     "--set", "train.batch_size=2", "--set", f"data.height={size[0]}", "--set",
                     f"data.width={size[1]}", *extra])
    if code != 0:
        raise RuntimeError(f"jaxdc train failed in {workdir}")
    return workdir


def score(batch: dict, checkpoints: dict[str, str]) -> dict[str, dict]:
    """{method: metrics} of the baselines and each checkpoint ({row label: path}; D0 rows dropped) on one view."""
    from jaxdc.eval.evaluate import D0_SUFFIX, evaluate_batches
    from jaxdc.eval.metrics import get_protocol
    from jaxdc.workflows.evaluate_checkpoints import load_networks

    networks = [dataclasses.replace(net, label=label)
                for net, label in zip(load_networks(list(checkpoints.values())), checkpoints)]
    scores = evaluate_batches([batch], networks, get_protocol(PROTOCOL))
    return {label: acc.mean() for label, acc in scores.items() if not label.endswith(D0_SUFFIX)}


def run_draw(view: dict, right: np.ndarray, baseline_m: float, draw: int, steps: int, scratch: str,
             runs: str, arms: dict[str, list[str]], shipped: list[str]) -> dict:
    """Adapts each of `arms` on the pair of one draw and scores the baselines, the `shipped` models and the
    adapted runs on its left view.

    view: the left view as the TUM reader serves copy `draw` (rgb, sparse, gt, K); right: the right view in the
    left camera. Returns {"draw", "methods": {method: metrics}}.
    """
    sequence = os.path.join(scratch, f"pair_draw{draw}")
    adaptation_sequence(sequence, view["rgb"], right, view["sparse"][..., 0], view["K"], baseline_m)
    adapted = {f"furnished, adapted: {arm}": adapt(sequence, os.path.join(runs, f"draw{draw}_{arm}"),
                                                   view["rgb"].shape[:2], steps, overrides)
               for arm, overrides in arms.items()}
    batch = {key: np.asarray(view[key])[None] for key in ("rgb", "sparse", "gt", "K")}
    batch["index"] = np.array([draw])
    checkpoints = {shipped_label(name): SHIPPED_MODELS[name] for name in shipped}
    checkpoints.update(adapted)
    return {"draw": draw, "methods": score(batch, checkpoints)}


def report_markdown(report: dict) -> str:
    """Per method: the mean over draws of each metric, and of its MAE and RMSE over linear interpolation's."""
    s = report["settings"]
    draws = report["draws"]
    methods = list(draws[0]["methods"])
    lines = [f"# {__doc__.splitlines()[0]}", "",
             f"`python benchmarks/real_frame_adaptation.py{' --quick' if s['quick'] else ''}`; {s['height']}x"
             f"{s['width']}, {SPARSE_POINTS} sparse points, {len(draws)} draws (an adaptation of each arm per draw), "
             f"{s['steps']} steps at batch 2 from the shipped furnished model; protocol `{PROTOCOL}` (metres), on the "
             "left view's dense true depth; means over the draws. Machine: "
             f"{report['machine']['cpu']}, jax {report['machine']['jax']}.", "",
             "| method | " + " | ".join(name for name, _ in COLUMNS) + " | MAE / linear | RMSE / linear | "
             "better than linear on both, draws |", "| --- |" + " ---: |" * (len(COLUMNS) + 3)]
    for method in methods:
        rows = [d["methods"][method] for d in draws]
        linear = [d["methods"][LINEAR] for d in draws]
        mean = {key: float(np.mean([r[key] for r in rows if key in r] or [np.nan])) for _, key in COLUMNS}
        mae = np.mean([r["mae"] / lin["mae"] for r, lin in zip(rows, linear)])
        rmse = np.mean([r["rmse"] / lin["rmse"] for r, lin in zip(rows, linear)])
        wins = sum(r["mae"] < lin["mae"] and r["rmse"] < lin["rmse"] for r, lin in zip(rows, linear))
        lines.append(f"| {method} | " + " | ".join(f"{mean[key]:.4f}" for _, key in COLUMNS)
                     + f" | {mae:.3f} | {rmse:.3f} | {wins} of {len(draws)} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/real_frame_adaptation")
    parser.add_argument("--data", default=None, help="the frame's folder (default: the installed scikit-image's "
                                                     "skimage/data)")
    parser.add_argument("--draws", type=int, default=DRAWS)
    parser.add_argument("--steps", type=int, default=STEPS)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    try:
        frame = load_stereo_frame(args.data or skimage_data_folder())
    except InputDataError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    (height, width), draws, steps = ((24, 32), 1, 2) if args.quick else (SIZE, args.draws, args.steps)
    arms = {"stereo": ARMS["stereo"]} if args.quick else ARMS
    shipped = ["furnished"] if args.quick else ["furnished", "rooms"]
    runs = os.path.join(args.out, "runs")
    if os.path.exists(runs):
        print(f"error: {runs} exists already: its runs would be resumed, not redone; choose another --out",
              file=sys.stderr)
        return 2
    left, right, depth, K = pair_at_size(frame, height, width)
    report = {"machine": machine_info(), "settings": {"data": args.data or "scikit-image's skimage/data/",
                                                      "height": height, "width": width, "steps": steps,
                                                      "arms": arms, "quick": args.quick}, "draws": []}
    with tempfile.TemporaryDirectory() as scratch:
        dense = os.path.join(scratch, "dense")  # real_frame.py's evaluation sequence: copy i draws its points
        copies = max(draws, 2)  # the reader wants a frame adjacent to each
        write_sequence(dense, [left] * copies, [depth] * copies, None, K)
        views = TumDataset(dense, "test", num_sparse=SPARSE_POINTS)
        for draw in range(draws):
            report["draws"].append(run_draw(views.load(draw), right, frame.calibration.baseline_m, draw, steps,
                                            scratch, runs, arms, shipped))
    markdown = report_markdown(report)
    save_results(report, markdown, args.out, "real_frame_adaptation")
    print(markdown)
    return 0


if __name__ == "__main__":
    sys.exit(main())
