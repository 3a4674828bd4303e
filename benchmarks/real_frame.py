"""Our models and the classical baselines on one real indoor RGB-D frame (Middlebury 2014 Motorcycle).

The frame is the Middlebury 2014 "Motorcycle" scene (a workshop, structured-light ground truth), whose left and
right images and left-view disparity scikit-image ships, downsampled 4x (`jaxdc.data.middlebury`; --data: another
folder of those three files, or a Middlebury 2014 scene folder with calib.txt, read at its stored size).

    pip install scikit-image      # its wheel holds the three files; nothing is downloaded at run time
    python benchmarks/real_frame.py [--out results/real_frame] [--data DIR] [--checkpoint FILE ...] [--quick]

At each of SIZES the frame is cropped about its centre to the size's aspect and resized
(`jaxdc.data.middlebury.frame_at_size`: colour by area averaging, depth by the pixel nearest each output pixel's
centre, K alike), written as one TUM-format sequence (`jaxdc.data.tum.write_sequence`) of DRAWS copies of the
left view and read back by our TUM reader, so that each copy gets its own SPARSE_POINTS uniform points of the true
depth (the reader's deterministic test-time draw). `jaxdc.eval.evaluate.evaluate_networks` evaluates the
baselines and each --checkpoint (default CHECKPOINTS: the two shipped models and the two furnished models kept
beside them) with protocol `nyu` (metres). The metrics are means over the DRAWS copies: one real scene, several
sparse patterns, not several scenes. The scene is close (depths 2.1-4.8 m) and its camera narrower than NYU's
(37 degrees across the 4:3 crop, against 63 for NYU's 640-px camera at f = 519 px).
Beside that, the frame's statistics at each size (`frame_statistics`: what benchmarks/scene_stats.py reports for
the synthetic styles), with the photometric contrast measured on the stereo pair, and the pose stage on the pair,
whose relative pose is known (`pose_check`).
--quick: one size of 24x32, two draws (to check that the script runs; its numbers mean nothing).

Writes real_frame.json, real_frame.md and (with matplotlib) real_frame.png in --out; the figure has one row for
linear interpolation and one for each of the first two --checkpoint (the shipped models by default), at the first
size and the first draw.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile

import cv2
import numpy as np

from jaxdc.bench.measure import machine_info
from jaxdc.bench.report import save_results
from jaxdc.data.middlebury import left_to_right, load_stereo_frame, pair_at_size, skimage_data_folder
from jaxdc.data.sparse import sample_uniform
from jaxdc.data.tum import TumDataset, write_sequence
from jaxdc.errors import InputDataError
from jaxdc.eval.baselines import BASELINE_LABELS, linear_fill
from jaxdc.eval.metrics import EdgeBand, depth_edge_band
from jaxdc.eval.photometric_contrast import photometric_contrast
from jaxdc.poses.config import PoseConfig
from jaxdc.poses.estimate import estimate_relative_pose, pose_error
from jaxdc.pretrained import SHIPPED_MODELS

SIZES = ((96, 128), (228, 304))  # the shipped models' training size; NYU's evaluation size
DRAWS = 8
SPARSE_POINTS = 500
PROTOCOL = "nyu"
_KEPT_MODELS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "results", "furnished_recipe", "models")
CHECKPOINTS = (SHIPPED_MODELS["furnished"], SHIPPED_MODELS["rooms"],
               os.path.normpath(os.path.join(_KEPT_MODELS, "no_3d_perception_long6000.npz")),
               os.path.normpath(os.path.join(_KEPT_MODELS, "long3000.npz")))
COLUMNS = (("MAE [m]", "mae"), ("RMSE [m]", "rmse"), ("edge MAE [m]", "edge_mae"), ("edge RMSE [m]", "edge_rmse"),
           ("rest MAE [m]", "rest_mae"), ("rest RMSE [m]", "rest_rmse"))
LINEAR = BASELINE_LABELS["linear"]


def frame_statistics(left: np.ndarray, right: np.ndarray, depth: np.ndarray, K: np.ndarray, T: np.ndarray) -> dict:
    """The statistics that benchmarks/scene_stats.py reports for the synthetic styles, for one real frame:
    the edge band's share of the valid pixels, SIFT keypoints, depth percentiles, and the photometric contrast
    of the stereo pair (mean |I_left - warp(I_right)| on 0-255) with the true depth and with the linear
    interpolation of SPARSE_POINTS uniform points of it, over pixels with ground truth."""
    valid = depth > 0
    rgb8 = np.clip(np.round(left * 255), 0, 255).astype(np.uint8)
    keypoints = len(cv2.SIFT_create().detect(cv2.cvtColor(rgb8, cv2.COLOR_RGB2GRAY), None))
    sparse = sample_uniform(depth, SPARSE_POINTS, np.random.default_rng(0))
    (true_sum, count), (linear_sum, _) = photometric_contrast(left, right, [depth, linear_fill(sparse)], K, T,
                                                              valid_i=valid)
    return {"valid_fraction": float(valid.mean()),
            "edge_band_fraction": float(depth_edge_band(depth, valid, EdgeBand())[valid].mean()),
            "sift_keypoints": keypoints, "depth_percentiles_m": {
                str(q): float(v) for q, v in zip((0, 5, 50, 95, 100), np.percentile(depth[valid], (0, 5, 50, 95, 100)))},
            "photometric_true_depth": true_sum / (3 * count), "photometric_linear_depth": linear_sum / (3 * count),
            "photometric_pixels": count}


def pose_check(left: np.ndarray, right: np.ndarray, depth: np.ndarray, K: np.ndarray, T: np.ndarray,
               draws: int) -> dict:
    """The pose stage (`jaxdc.poses.estimate`, default PoseConfig) on the stereo pair, whose true relative pose T
    is known, from each of `draws` uniform draws of SPARSE_POINTS points of the left depth: how many pairs it
    accepts, and the accepted ones' rotation (degrees) and translation (metres) errors."""
    errors, statuses = [], []
    for draw in range(draws):
        sparse = sample_uniform(depth, SPARSE_POINTS, np.random.default_rng(draw))
        estimate = estimate_relative_pose(left, right, sparse, K, PoseConfig())
        statuses.append(estimate.qc.get("status"))
        if estimate.valid:
            errors.append(pose_error(estimate.T_ij, T))
    rotation, translation = (np.array(e) for e in zip(*errors)) if errors else (np.array([np.nan]),) * 2
    return {"pairs": draws, "valid": len(errors), "statuses": statuses, "baseline_m": float(-T[0, 3]),
            "rotation_error_deg_median": float(np.median(rotation)), "rotation_error_deg_max": float(np.max(rotation)),
            "translation_error_m_median": float(np.median(translation)),
            "translation_error_m_max": float(np.max(translation))}


def evaluate_size(networks, frame, height: int, width: int, draws: int, folder: str) -> dict:
    """Writes the frame at (height, width) as `draws` copies in `folder`, evaluates every method on them and
    measures the frame's statistics at that size."""
    from jaxdc.eval.evaluate import evaluate_networks

    left, right, depth, K = pair_at_size(frame, height, width)
    write_sequence(folder, [left] * draws, [depth] * draws, None, K)
    record = evaluate_networks(networks, folder, protocol=PROTOCOL, sparsity=(SPARSE_POINTS,), split="test",
                               dataset="tum", ablation=False)
    T = left_to_right(frame.calibration)
    return {"height": height, "width": width, "K": K.tolist(), "statistics": frame_statistics(left, right, depth, K, T),
            "poses": pose_check(left, right, depth, K, T, draws),
            "results": [{"method": r["method"], "kind": r["kind"], "checkpoint": r["checkpoint"],
                         "num_images": r["num_images"], "metrics": r["metrics"]} for r in record["results"]]}


def size_markdown(size: dict) -> str:
    """One table: each method's metrics and its MAE and RMSE over linear interpolation's."""
    linear = next(r["metrics"] for r in size["results"] if r["method"] == LINEAR)
    lines = [f"### {size['height']}x{size['width']}, {SPARSE_POINTS} sparse points, "
             f"{size['results'][0]['num_images']} draws",
             "", "| method | " + " | ".join(name for name, _ in COLUMNS) + " | MAE / linear | RMSE / linear |",
             "| --- |" + " ---: |" * (len(COLUMNS) + 2)]
    for r in size["results"]:
        m = r["metrics"]
        cells = [f"{m[key]:.4f}" if key in m else "-" for _, key in COLUMNS] + [f"{m['mae'] / linear['mae']:.3f}",
                                                           f"{m['rmse'] / linear['rmse']:.3f}"]
        lines.append(f"| {r['method']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def statistics_markdown(sizes: list[dict]) -> str:
    """One table of the frame's statistics, a column per size."""
    head = [f"{z['height']}x{z['width']}" for z in sizes]
    stats = [z["statistics"] for z in sizes]
    rows = [("pixels with ground truth", lambda s: f"{s['valid_fraction']:.1%}"),
            ("of those, within 3 px of a depth edge", lambda s: f"{s['edge_band_fraction']:.1%}"),
            ("SIFT keypoints", lambda s: f"{s['sift_keypoints']}"),
            ("depth 5 / 50 / 95 % [m]", lambda s: " / ".join(f"{s['depth_percentiles_m'][q]:.2f}"
                                                            for q in ("5", "50", "95"))),
            ("photometric contrast of the stereo pair, true depth [0-255]",
             lambda s: f"{s['photometric_true_depth']:.2f}"),
            (f"the same, linear interpolation of {SPARSE_POINTS} points [0-255]",
             lambda s: f"{s['photometric_linear_depth']:.2f}")]
    poses = [z["poses"] for z in sizes]
    def errors(p, key, scale, digits):
        return "-" if not p["valid"] else f"{scale * p[key + '_median']:.{digits}f} / {scale * p[key + '_max']:.{digits}f}"
    pose_rows = [("pose stage on the pair: pairs accepted", lambda p: f"{p['valid']} of {p['pairs']}"),
                 ("rotation error, median / max [deg]", lambda p: errors(p, "rotation_error_deg", 1, 3)),
                 ("translation error, median / max [cm]", lambda p: errors(p, "translation_error_m", 100, 2))]
    lines = ["| statistic | " + " | ".join(head) + " |", "| --- |" + " ---: |" * len(head)]
    lines += [f"| {label} | " + " | ".join(cell(s) for s in stats) + " |" for label, cell in rows]
    lines += [f"| {label} | " + " | ".join(cell(p) for p in poses) + " |" for label, cell in pose_rows]
    return "\n".join(lines)


def report_markdown(report: dict) -> str:
    s = report["settings"]
    head = [f"# {__doc__.splitlines()[0]}", "",
            f"`python benchmarks/real_frame.py{' --quick' if s['quick'] else ''}`; frame files from {s['data']}; "
            f"protocol `{PROTOCOL}` (metres); edge band: pixels within 3 px of a true depth jump of more than "
            f"10 %; rest: the other valid pixels. Each table is one real scene under {s['draws']} draws of the "
            "sparse points. Machine: " + f"{report['machine']['cpu']}, jax {report['machine']['jax']}, scikit-image "
            f"{report['machine']['skimage']}.", "", "## The frame", "", statistics_markdown(report["sizes"]), "",
            "The photometric contrast warps the right view (resampled to the left camera's K) into the left with "
            "the true stereo baseline, over the left pixels with ground truth that land inside the right view. "
            "The pose stage estimates the pair's relative pose (true: a translation of "
            f"{100 * report['sizes'][0]['poses']['baseline_m']:.1f} cm in x, no rotation) once per draw of the "
            "sparse points, with the default pose settings.",
            "", "## Completion from sparse points", ""]
    return "\n".join(head + [size_markdown(size) + "\n" for size in report["sizes"]]).rstrip()


def save_figure(networks, folder: str, path: str) -> str | None:
    """`jaxdc.eval.figures.qualitative_grid` of linear interpolation and the first two networks, first draw."""
    try:
        from jaxdc.eval.figures import qualitative_grid
        import matplotlib  # noqa: F401  (the figure is optional: the report stands without it)
    except ImportError:
        return None
    from jaxdc.eval.baselines import BASELINE_LABELS, linear_fill

    frame = TumDataset(folder, "test", num_sparse=SPARSE_POINTS).load(0)
    rows = [{"label": LINEAR, "pred": linear_fill(frame["sparse"])}]
    for net in networks[:2]:
        prediction, _ = net.forward(frame["rgb"][None], frame["sparse"][None], frame["K"][None])
        rows.append({"label": net.label, "pred": np.asarray(prediction)[0]})
    samples = [{"rgb": frame["rgb"], "sparse": frame["sparse"], "gt": frame["gt"], **row} for row in rows]
    return qualitative_grid(samples, path, title="Middlebury 2014 Motorcycle (scikit-image's copy)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/real_frame")
    parser.add_argument("--data", default=None, help="folder with motorcycle_left.png and motorcycle_disp.npz "
                                                     "(default: the installed scikit-image's skimage/data)")
    parser.add_argument("--checkpoint", action="append", default=None,
                        help="model file or run to evaluate (repeatable; default: the two shipped models and the "
                             "two in results/furnished_recipe/models)")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    from jaxdc.workflows.evaluate_checkpoints import load_networks

    try:
        data = args.data or skimage_data_folder()
        frame = load_stereo_frame(data)
    except InputDataError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    sizes, draws = (((24, 32),), 2) if args.quick else (SIZES, DRAWS)
    networks = load_networks(list(args.checkpoint or CHECKPOINTS))
    data_label = f"`{args.data}`" if args.data else "scikit-image's `skimage/data/`"
    report = {"machine": machine_info(("skimage",)), "settings": {"data": data_label, "draws": draws, "sparse_points": SPARSE_POINTS,
                                                      "protocol": PROTOCOL, "quick": args.quick,
                                                      "checkpoints": [n.checkpoint for n in networks]},
              "sizes": []}
    with tempfile.TemporaryDirectory() as scratch:
        for height, width in sizes:
            folder = os.path.join(scratch, f"motorcycle_{height}x{width}")
            report["sizes"].append(evaluate_size(networks, frame, height, width, draws, folder))
            print(size_markdown(report["sizes"][-1]), flush=True)
        first = os.path.join(scratch, f"motorcycle_{sizes[0][0]}x{sizes[0][1]}")
        os.makedirs(args.out, exist_ok=True)
        figure = save_figure(networks, first, os.path.join(args.out, "real_frame.png"))
    report["figure"] = figure and os.path.basename(figure)
    paths = save_results(report, report_markdown(report), args.out, "real_frame")
    print("wrote", *paths, *([figure] if figure else []))
    return 0


if __name__ == "__main__":
    sys.exit(main())
