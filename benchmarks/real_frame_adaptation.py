"""Self-supervised adaptation of the shipped model on a real frame's own second view, without ground truth.

    pip install scikit-image                      # --frame motorcycle (default)
    pip install --no-deps rpx-benchmark==0.3.7    # --frame rpx
    python benchmarks/real_frame_adaptation.py [--frame motorcycle|rpx] [--draws 3] [--steps 600] [--out DIR]
                                               [--data DIR] [--quick]

The frame is benchmarks/real_frame.py's (`jaxdc.data.real_frames`) at 96x128: Middlebury 2014 Motorcycle, whose
second view is the right camera at the known stereo pose, or RPX scene049 frame 185, whose second view is the next
frame at a pose the data does not give. For each draw i of the sparse points, the test-time draw of real_frame.py's
copy i (SPARSE_POINTS uniform points of the view's true depth):
  1. a two-frame TUM-format sequence (`adaptation_sequence`): the view with those points as its depth, and the
     second view with the SAME 3-D points moved into it (`points_in_view`) by the true pose (Motorcycle: the right
     view moved into the left camera by `jaxdc.data.middlebury.right_in_left_camera`) or, where there is none
     (RPX), by the pose stage's estimate from those points, so that the sequence holds no depth beyond the view's
     points; the true poses, where known, go to groundtruth.txt, where the pose stage only checks its estimate;
  2. docs/pretrained.md's fine-tuning commands, in this process: `jaxdc poses` (SIFT + PnP), then
     `jaxdc train --config synthetic --init furnished` for --steps steps at batch 2 (the sequence has two frames),
     in two arms: "stereo" (RPX: "two_frames"), the commands as documented (the photometric term warps each view
     into the other), and "no_photometric", the same with loss.geometry_consistency=False: what fitting the view's
     own points, with the smoothness prior, gives without the second view;
  3. every method completes the view from the same points and is scored on its dense true depth (protocol
     `nyu`, metres): the baselines, the shipped models, and the two adapted runs.
No ground truth reaches training; the adapted runs are scored on the frame they adapted to (test-time adaptation),
which the shipped models never saw. The step count is docs/pretrained.md's rooms fine-tuning length (600), fixed
before any result here; nothing was chosen on either frame (RPX's protocol: results/real_frame_rpx/PROTOCOL.md).
--quick: 24x32, one draw, 2 steps, the first arm only and no rooms row (to check that the script runs; its
numbers mean nothing).

Writes real_frame_adaptation.json and real_frame_adaptation.md in --out (default: results/real_frame_adaptation,
or results/real_frame_adaptation_rpx); the runs' folders (metrics.jsonl, config.json, and checkpoints, which git
ignores) are kept under --out/runs/.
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
from jaxdc.data.real_frames import FRAMES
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
ARMS = {"stereo": [], "no_photometric": ["loss.geometry_consistency=False"]}  # Motorcycle's; RPX's: arms("rpx")
OUT = {"motorcycle": "results/real_frame_adaptation", "rpx": "results/real_frame_adaptation_rpx"}
COLUMNS = (("MAE [m]", "mae"), ("RMSE [m]", "rmse"), ("edge MAE [m]", "edge_mae"), ("rest MAE [m]", "rest_mae"))


def arms(frame: str) -> dict[str, list[str]]:
    """The two arms' names and overrides: the first is named for the frame's second view."""
    first = "stereo" if frame == "motorcycle" else "two_frames"
    return {first: ARMS["stereo"], "no_photometric": ARMS["no_photometric"]}


def points_in_view(sparse: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(H,W) sparse depth of one view -> the same 3-D points in a second view with the same K, T (4,4) moving
    first-view points into the second camera; rounded to the nearest pixel, the nearer point winning a pixel two
    points reach, points behind the camera or outside the view dropped."""
    v, u = np.nonzero(sparse > 0)
    z = sparse[v, u]
    points = np.linalg.solve(K, np.stack([u, v, np.ones_like(u)]).astype(np.float64)) * z
    moved = T[:3, :3] @ points + T[:3, 3:]
    projected = K @ moved
    ahead = moved[2] > 0
    u_new = np.round(projected[0] / np.where(ahead, projected[2], 1.0)).astype(int)
    v_new = np.round(projected[1] / np.where(ahead, projected[2], 1.0)).astype(int)
    inside = ahead & (u_new >= 0) & (u_new < sparse.shape[1]) & (v_new >= 0) & (v_new < sparse.shape[0])
    second = np.full(sparse.shape, np.inf)
    np.minimum.at(second, (v_new[inside], u_new[inside]), moved[2, inside])
    return np.where(np.isfinite(second), second, 0.0)


def second_view_pose(view: np.ndarray, other: np.ndarray, sparse: np.ndarray, K: np.ndarray,
                     T: np.ndarray | None) -> np.ndarray:
    """T, or where it is None the pose stage's estimate (default PoseConfig) from `sparse`; RuntimeError if the
    stage refuses the pair (the sequence would then have nothing to carry the points into the second view)."""
    if T is not None:
        return T
    from jaxdc.poses.config import PoseConfig
    from jaxdc.poses.estimate import estimate_relative_pose

    estimate = estimate_relative_pose(view, other, sparse, K, PoseConfig())
    if not estimate.valid:
        raise RuntimeError(f"the pose stage refused the pair ({estimate.qc.get('status')})")
    return estimate.T_ij


def adaptation_sequence(folder: str, view: np.ndarray, other: np.ndarray, sparse: np.ndarray, K: np.ndarray,
                        T: np.ndarray, T_known: bool) -> None:
    """Writes the two-frame sequence of the module docstring in `folder`; the true poses (the view's camera at
    the origin) only where `T_known`."""
    poses = [np.eye(4), np.linalg.inv(T)] if T_known else None
    write_sequence(folder, [view, other], [sparse, points_in_view(sparse, K, T)], poses, K)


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


def run_draw(view: dict, other: np.ndarray, T: np.ndarray | None, draw: int, steps: int, scratch: str,
             runs: str, arms: dict[str, list[str]], shipped: list[str]) -> dict:
    """Adapts each of `arms` on the pair of one draw and scores the baselines, the `shipped` models and the
    adapted runs on its view.

    view: the view as the TUM reader serves copy `draw` (rgb, sparse, gt, K); other: the second view, with the
    view's K; T: view -> second camera, None where unknown (the pose stage's estimate stands in).
    Returns {"draw", "methods": {method: metrics}}.
    """
    sequence = os.path.join(scratch, f"pair_draw{draw}")
    sparse = view["sparse"][..., 0]
    moved_by = second_view_pose(view["rgb"], other, sparse, view["K"], T)
    adaptation_sequence(sequence, view["rgb"], other, sparse, view["K"], moved_by, T_known=T is not None)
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
             f"`python benchmarks/real_frame_adaptation.py{' --frame rpx' if s['frame'] == 'rpx' else ''}"
             f"{' --quick' if s['quick'] else ''}`; {FRAMES[s['frame']].title}, {s['height']}x"
             f"{s['width']}, {SPARSE_POINTS} sparse points, {len(draws)} draws (an adaptation of each arm per draw), "
             f"{s['steps']} steps at batch 2 from the shipped furnished model; protocol `{PROTOCOL}` (metres), on the "
             "view's dense true depth; means over the draws. Machine: "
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
    parser.add_argument("--frame", choices=sorted(FRAMES), default="motorcycle")
    parser.add_argument("--out", default=None, help="default: results/real_frame_adaptation, or "
                                                    "results/real_frame_adaptation_rpx")
    parser.add_argument("--data", default=None, help="the frame's folder (default: the installed scikit-image's "
                                                     "skimage/data, or rpx-benchmark's assets)")
    parser.add_argument("--draws", type=int, default=DRAWS)
    parser.add_argument("--steps", type=int, default=STEPS)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    source = FRAMES[args.frame]
    out = args.out or OUT[args.frame]
    try:
        frame = source.load(args.data or source.default_folder())
    except InputDataError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    (height, width), draws, steps = ((24, 32), 1, 2) if args.quick else (SIZE, args.draws, args.steps)
    frame_arms = arms(args.frame)
    if args.quick:
        frame_arms = dict(list(frame_arms.items())[:1])
    shipped = ["furnished"] if args.quick else ["furnished", "rooms"]
    runs = os.path.join(out, "runs")
    if os.path.exists(runs):
        print(f"error: {runs} exists already: its runs would be resumed, not redone; choose another --out",
              file=sys.stderr)
        return 2
    sized = source.at_size(frame, height, width)
    report = {"machine": machine_info(), "settings": {"frame": args.frame,
                                                      "data": args.data or source.folder_label.replace("`", ""),
                                                      "height": height, "width": width, "steps": steps,
                                                      "arms": frame_arms, "quick": args.quick}, "draws": []}
    with tempfile.TemporaryDirectory() as scratch:
        dense = os.path.join(scratch, "dense")  # real_frame.py's evaluation sequence: copy i draws its points
        copies = max(draws, 2)  # the reader wants a frame adjacent to each
        write_sequence(dense, [sized.view] * copies, [sized.depth] * copies, None, sized.K)
        views = TumDataset(dense, "test", num_sparse=SPARSE_POINTS)
        for draw in range(draws):
            report["draws"].append(run_draw(views.load(draw), sized.other, sized.T, draw, steps, scratch, runs,
                                            frame_arms, shipped))
    markdown = report_markdown(report)
    save_results(report, markdown, out, "real_frame_adaptation")
    print(markdown)
    return 0


if __name__ == "__main__":
    sys.exit(main())
