"""Our models and the classical baselines on a real RGB-D frame: Middlebury 2014 Motorcycle, or RPX scene049.

--frame motorcycle (default): the Middlebury 2014 "Motorcycle" scene (a workshop, structured-light ground truth),
whose left and right images and left-view disparity scikit-image ships, downsampled 4x (`jaxdc.data.middlebury`;
--data: another folder of those three files, or a Middlebury 2014 scene folder with calib.txt, read at its stored
size). The scene is close (depths 2.1-4.8 m) and its camera narrower than NYU's (37 degrees across the 4:3 crop,
against 63 for NYU's 640-px camera at f = 519 px). Its second view is the right camera, at a known pose.
--frame rpx: RPX's scene049 frame 185 (a RealSense D435 outdoors: a ledge and paving under tree shade, 1.2-5 m,
55 degrees across), whose colour, next colour frame and colour-mapped depth the rpx-benchmark package ships
(`jaxdc.data.rpx`; --data: a folder of those three files). Its second view is the next frame, whose pose is
unknown: the pose stage's estimate stands in for it. Its protocol was fixed before any model was scored on it
(results/real_frame_rpx/PROTOCOL.md).

    pip install scikit-image                      # motorcycle: its wheel holds the three files
    pip install --no-deps rpx-benchmark==0.3.7    # rpx: its wheel holds the three files (nothing else is needed)
    python benchmarks/real_frame.py [--frame motorcycle|rpx] [--out DIR] [--data DIR] [--checkpoint FILE ...]
                                    [--draws N] [--sizes HxW,...] [--quick]

Nothing is downloaded at run time. At each of SIZES (--sizes: others, e.g. 480x640, a camera's full frame) the frame
is cropped about its centre to the size's aspect and resized (`jaxdc.data.frame_resize.frame_at_size`: colour by
area averaging, depth by the pixel nearest each output pixel's centre, K alike), written as one TUM-format sequence
(`jaxdc.data.tum.write_sequence`) of DRAWS copies of the view and read back by our TUM reader, so that each copy
gets its own SPARSE_POINTS uniform points of the true depth (the reader's deterministic test-time draw).
`jaxdc.eval.evaluate.evaluate_networks` evaluates the baselines and each --checkpoint (default CHECKPOINTS: the two
shipped models, the two furnished models kept beside them and the fine-tuned model kept in
results/image_reliance/finetune/models) with protocol `nyu` (metres). The metrics are means over the DRAWS copies
(--draws: another number, at least 2): one real scene, several sparse patterns, not several scenes. Beside each
ratio to linear interpolation, its 90 % paired-bootstrap interval over the draws (`jaxdc.eval.ratio_interval`): how
much the ratio depends on which points were drawn.
Beside that, the frame's statistics at each size (`frame_statistics`: what benchmarks/scene_stats.py reports for
the synthetic styles), with the photometric contrast measured on the frame's two views, and the pose stage on them
(`pose_check`: against the true pose where it is known).
--quick: one size of 24x32, two draws, unless --sizes or --draws say otherwise (to check that the script runs; its
numbers mean nothing).

Writes real_frame.json, real_frame.md and (with matplotlib) real_frame.png in --out (default: results/real_frame
or results/real_frame_rpx); the figure has one row for linear interpolation and one for each of the first two
--checkpoint (the shipped models by default), at the first size and the first draw.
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
from jaxdc.data.real_frames import FRAMES, SizedFrame
from jaxdc.data.sparse import sample_uniform
from jaxdc.data.tum import TumDataset, write_sequence
from jaxdc.errors import InputDataError
from jaxdc.eval.baselines import BASELINE_LABELS, linear_fill
from jaxdc.eval.metrics import EdgeBand, depth_edge_band
from jaxdc.eval.photometric_contrast import photometric_contrast
from jaxdc.eval.ratio_interval import LEVEL, RESAMPLES, ratio_of_means_interval
from jaxdc.poses.config import PoseConfig
from jaxdc.poses.estimate import estimate_relative_pose, pose_error, rotation_angle_deg
from jaxdc.pretrained import SHIPPED_MODELS

SIZES = ((96, 128), (228, 304))  # the shipped models' training size; NYU's evaluation size
DRAWS = 8  # the default; the RPX protocol (results/real_frame_rpx/PROTOCOL.md) fixed this number
QUICK_DRAWS = 2  # --quick's
QUICK_SIZES = ((24, 32),)
SPARSE_POINTS = 500
PROTOCOL = "nyu"
_RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "results")
CHECKPOINTS = (SHIPPED_MODELS["furnished"], SHIPPED_MODELS["rooms"],
               *(os.path.normpath(os.path.join(_RESULTS, *parts)) for parts in (
                   ("furnished_recipe", "models", "no_3d_perception_long6000.npz"),
                   ("furnished_recipe", "models", "long3000.npz"),
                   ("image_reliance", "finetune", "models", "ft_smoothness03.npz"))))
COLUMNS = (("MAE [m]", "mae"), ("RMSE [m]", "rmse"), ("edge MAE [m]", "edge_mae"), ("edge RMSE [m]", "edge_rmse"),
           ("rest MAE [m]", "rest_mae"), ("rest RMSE [m]", "rest_rmse"))
LINEAR = BASELINE_LABELS["linear"]
RATIO_KEYS = ("mae", "rmse")  # the metrics reported as ratios to linear interpolation's, with intervals


OUT = {"motorcycle": "results/real_frame", "rpx": "results/real_frame_rpx"}  # the default --out of each frame


def sizes_text(sizes) -> str:
    """((96, 128), (480, 640)) -> "96x128,480x640", as --sizes takes them."""
    return ",".join(f"{h}x{w}" for h, w in sizes)


def parse_sizes(text: str) -> tuple[tuple[int, int], ...]:
    """--sizes: "96x128,480x640" -> ((96, 128), (480, 640)); each side at least 16 pixels."""
    try:
        sizes = tuple(tuple(int(side) for side in size.lower().split("x")) for size in text.split(","))
    except ValueError:
        sizes = ()
    if not sizes or any(len(size) != 2 or min(size) < 16 for size in sizes):
        raise argparse.ArgumentTypeError(f"expected sizes as HxW[,HxW...] with sides of at least 16, got {text!r}")
    return sizes


def estimated_pose(frame: SizedFrame, draw: int):
    """The pose stage (`jaxdc.poses.estimate`, default PoseConfig) on the frame's two views, from draw `draw` of
    SPARSE_POINTS uniform points of the view's depth."""
    sparse = sample_uniform(frame.depth, SPARSE_POINTS, np.random.default_rng(draw))
    return estimate_relative_pose(frame.view, frame.other, sparse, frame.K, PoseConfig())


def frame_statistics(frame: SizedFrame, first_estimate) -> dict:
    """The statistics that benchmarks/scene_stats.py reports for the synthetic styles, for one real frame:
    the edge band's share of the valid pixels, SIFT keypoints, depth percentiles, and the photometric contrast
    of the two views (mean |I_view - warp(I_other)| on 0-255) with the true depth and with the linear
    interpolation of SPARSE_POINTS uniform points of it, over pixels with ground truth. The warp takes the true
    pose, or where that is unknown `first_estimate`, the pose stage's from draw 0 (no contrast if it refused)."""
    valid = frame.depth > 0
    rgb8 = np.clip(np.round(frame.view * 255), 0, 255).astype(np.uint8)
    keypoints = len(cv2.SIFT_create().detect(cv2.cvtColor(rgb8, cv2.COLOR_RGB2GRAY), None))
    stats = {"valid_fraction": float(valid.mean()),
             "edge_band_fraction": float(depth_edge_band(frame.depth, valid, EdgeBand())[valid].mean()),
             "sift_keypoints": keypoints, "depth_percentiles_m": {
                 str(q): float(v) for q, v in zip((0, 5, 50, 95, 100),
                                                  np.percentile(frame.depth[valid], (0, 5, 50, 95, 100)))},
             "photometric_pose": "true" if frame.T is not None else "estimated"}
    T = frame.T
    if T is None:
        T = first_estimate.T_ij if first_estimate.valid else None
    if T is None:
        return stats | {"photometric_true_depth": None, "photometric_linear_depth": None, "photometric_pixels": 0}
    sparse = sample_uniform(frame.depth, SPARSE_POINTS, np.random.default_rng(0))
    (true_sum, count), (linear_sum, _) = photometric_contrast(frame.view, frame.other,
                                                              [frame.depth, linear_fill(sparse)], frame.K, T,
                                                              valid_i=valid)
    return stats | {"photometric_true_depth": true_sum / (3 * count),
                    "photometric_linear_depth": linear_sum / (3 * count), "photometric_pixels": count}


def pose_check(frame: SizedFrame, estimates: list) -> dict:
    """The pose stage's `estimates` on the frame's two views, one per draw of the sparse points (`estimated_pose`):
    how many pairs it accepts and, of the accepted ones, the rotation (degrees) and translation (metres) errors against the true
    pose, or where that is unknown the estimated rotation angle and translation length (medians and maxima)."""
    accepted = [e.T_ij for e in estimates if e.valid]
    if frame.T is not None:
        kind = "error"
        values = [pose_error(T, frame.T) for T in accepted]
    else:
        kind = "estimate"
        values = [(rotation_angle_deg(T[:3, :3]), float(np.linalg.norm(T[:3, 3]))) for T in accepted]
    rotation, translation = (np.array(v) for v in zip(*values)) if values else (np.array([np.nan]),) * 2
    report = {"pairs": len(estimates), "valid": len(accepted), "statuses": [e.qc.get("status") for e in estimates],
              "kind": kind, "baseline_m": None if frame.T is None else float(-frame.T[0, 3])}
    for name, array in ((f"rotation_{kind}_deg", rotation), (f"translation_{kind}_m", translation)):
        report[name + "_median"], report[name + "_max"] = float(np.median(array)), float(np.max(array))
    return report


def evaluate_size(networks, frame: SizedFrame, draws: int, folder: str) -> dict:
    """Writes the frame as `draws` copies in `folder`, evaluates every method on them and measures the frame's
    statistics at that size."""
    from jaxdc.eval.evaluate import evaluate_networks

    write_sequence(folder, [frame.view] * draws, [frame.depth] * draws, None, frame.K)
    record = evaluate_networks(networks, folder, protocol=PROTOCOL, sparsity=(SPARSE_POINTS,), split="test",
                               dataset="tum", ablation=False, per_image=True)
    height, width = frame.depth.shape
    estimates = [estimated_pose(frame, draw) for draw in range(draws)]  # one per draw, shared by both reports
    return {"height": height, "width": width, "K": frame.K.tolist(),
            "statistics": frame_statistics(frame, estimates[0]), "poses": pose_check(frame, estimates),
            "results": with_ratio_intervals([{
                "method": r["method"], "kind": r["kind"], "checkpoint": r["checkpoint"], "num_images": r["num_images"],
                "metrics": r["metrics"], "per_draw": {key: [s[key] for s in r["per_image"]] for key in RATIO_KEYS}}
                for r in record["results"]])}


def with_ratio_intervals(results: list[dict]) -> list[dict]:
    """Each result with `ratio_to_linear`: per metric of RATIO_KEYS, [ratio, low, high] of its mean over its
    per-draw values against linear interpolation's on the same draws (`ratio_of_means_interval`; draw i of every
    method is the same copy of the frame, `evaluate_networks(..., per_image=True)`)."""
    linear = next(r for r in results if r["method"] == LINEAR)["per_draw"]
    return [r | {"ratio_to_linear": {key: list(ratio_of_means_interval(r["per_draw"][key], linear[key]))
                                     for key in RATIO_KEYS}} for r in results]


def size_markdown(size: dict) -> str:
    """One table: each method's metrics and its MAE and RMSE over linear interpolation's, with their intervals."""
    lines = [f"### {size['height']}x{size['width']}, {SPARSE_POINTS} sparse points, "
             f"{size['results'][0]['num_images']} draws",
             "", "| method | " + " | ".join(name for name, _ in COLUMNS) + " | MAE / linear | RMSE / linear |",
             "| --- |" + " ---: |" * (len(COLUMNS) + 2)]
    for r in size["results"]:
        m = r["metrics"]
        cells = [f"{m[key]:.4f}" if key in m else "-" for _, key in COLUMNS] + [
            "{:.3f} [{:.3f}, {:.3f}]".format(*r["ratio_to_linear"][key]) for key in RATIO_KEYS]
        lines.append(f"| {r['method']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def statistics_markdown(sizes: list[dict]) -> str:
    """One table of the frame's statistics, a column per size."""
    head = [f"{z['height']}x{z['width']}" for z in sizes]
    stats = [z["statistics"] for z in sizes]
    def contrast(s, key):
        return "-" if s[key] is None else f"{s[key]:.2f}"
    pose = "true" if stats[0]["photometric_pose"] == "true" else "estimated"
    rows = [("pixels with ground truth", lambda s: f"{s['valid_fraction']:.1%}"),
            ("of those, within 3 px of a depth edge", lambda s: f"{s['edge_band_fraction']:.1%}"),
            ("SIFT keypoints", lambda s: f"{s['sift_keypoints']}"),
            ("depth 5 / 50 / 95 % [m]", lambda s: " / ".join(f"{s['depth_percentiles_m'][q]:.2f}"
                                                            for q in ("5", "50", "95"))),
            (f"photometric contrast of the two views ({pose} pose), true depth [0-255]",
             lambda s: contrast(s, "photometric_true_depth")),
            (f"the same, linear interpolation of {SPARSE_POINTS} points [0-255]",
             lambda s: contrast(s, "photometric_linear_depth"))]
    poses = [z["poses"] for z in sizes]
    kind = poses[0]["kind"]
    def values(p, key, scale, digits):
        name = f"{key}_{kind}_{'deg' if key == 'rotation' else 'm'}"
        if not p["valid"]:
            return "-"
        return f"{scale * p[name + '_median']:.{digits}f} / {scale * p[name + '_max']:.{digits}f}"
    what = "error" if kind == "error" else "estimated"
    pose_rows = [("pose stage on the pair: pairs accepted", lambda p: f"{p['valid']} of {p['pairs']}"),
                 (f"rotation {what}, median / max [deg]", lambda p: values(p, "rotation", 1, 3)),
                 (f"translation {what}, median / max [cm]", lambda p: values(p, "translation", 100, 2))]
    lines = ["| statistic | " + " | ".join(head) + " |", "| --- |" + " ---: |" * len(head)]
    lines += [f"| {label} | " + " | ".join(cell(s) for s in stats) + " |" for label, cell in rows]
    lines += [f"| {label} | " + " | ".join(cell(p) for p in poses) + " |" for label, cell in pose_rows]
    return "\n".join(lines)


def _views_note(report: dict) -> str:
    poses = report["sizes"][0]["poses"]
    if poses["baseline_m"] is not None:
        return ("The photometric contrast warps the right view (resampled to the left camera's K) into the left with "
                "the true stereo baseline, over the left pixels with ground truth that land inside the right view. "
                "The pose stage estimates the pair's relative pose (true: a translation of "
                f"{100 * poses['baseline_m']:.1f} cm in x, no rotation) once per draw of the sparse points, with "
                "the default pose settings.")
    return ("The second view is the next frame of the sequence, whose pose the data does not give: the photometric "
            "contrast warps it into the view with the pose stage's estimate from the first draw of the sparse "
            "points, over the pixels with ground truth that land inside it, and the pose rows give what the pose "
            "stage estimates (no error: there is no true pose to compare with).")


def report_markdown(report: dict) -> str:
    s = report["settings"]
    source = FRAMES[s["frame"]]
    default_draws, default_sizes = (QUICK_DRAWS, QUICK_SIZES) if s["quick"] else (DRAWS, SIZES)
    sizes = tuple((z["height"], z["width"]) for z in report["sizes"])
    command = "python benchmarks/real_frame.py" + (" --frame rpx" if s["frame"] == "rpx" else "") + (
        " --quick" if s["quick"] else "") + (f" --draws {s['draws']}" if s["draws"] != default_draws else "") + (
        f" --sizes {sizes_text(sizes)}" if sizes != default_sizes else "")
    head = [f"# Our models and the classical baselines on one real RGB-D frame: {source.title}", "",
            f"`{command}`; frame files from {s['data']}; "
            f"protocol `{PROTOCOL}` (metres); edge band: pixels within 3 px of a true depth jump of more than "
            f"10 %; rest: the other valid pixels. Each table is one real scene under {s['draws']} draws of the "
            f"sparse points; in brackets a ratio's {LEVEL:.0%} interval over the draws (paired percentile bootstrap, "
            f"{RESAMPLES} resamples): how much it depends on which points were drawn, not on the scene. "
            "Machine: " + f"{report['machine']['cpu']}, jax {report['machine']['jax']}, "
            f"{source.package} {report['machine'][source.package]}.", "", "## The frame", "",
            statistics_markdown(report["sizes"]), "", _views_note(report), "", "## Completion from sparse points", ""]
    return "\n".join(head + [size_markdown(size) + "\n" for size in report["sizes"]]).rstrip()


def save_figure(networks, folder: str, path: str, title: str) -> str | None:
    """`jaxdc.eval.figures.qualitative_grid` of linear interpolation and the first two networks, first draw."""
    try:
        from jaxdc.eval.figures import qualitative_grid
        import matplotlib  # noqa: F401  (the figure is optional: the report stands without it)
    except ImportError:
        return None

    frame = TumDataset(folder, "test", num_sparse=SPARSE_POINTS).load(0)
    rows = [{"label": LINEAR, "pred": linear_fill(frame["sparse"])}]
    for net in networks[:2]:
        prediction, _ = net.forward(frame["rgb"][None], frame["sparse"][None], frame["K"][None])
        rows.append({"label": net.label, "pred": np.asarray(prediction)[0]})
    samples = [{"rgb": frame["rgb"], "sparse": frame["sparse"], "gt": frame["gt"], **row} for row in rows]
    return qualitative_grid(samples, path, title=title)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frame", choices=sorted(FRAMES), default="motorcycle")
    parser.add_argument("--out", default=None, help="default: results/real_frame, or results/real_frame_rpx")
    parser.add_argument("--data", default=None, help="folder with the frame's files (default: the installed "
                                                     "scikit-image's skimage/data, or rpx-benchmark's assets)")
    parser.add_argument("--checkpoint", action="append", default=None,
                        help="model file or run to evaluate (repeatable; default: the two shipped models and the "
                             "three kept in results/)")
    parser.add_argument("--draws", type=int, default=None, help=f"draws of the sparse points at each size, at least "
                                                                  f"2 (default {DRAWS}; --quick: {QUICK_DRAWS})")
    parser.add_argument("--sizes", type=parse_sizes, default=None, help=f"HxW sizes to evaluate at (default "
                                                                        f"{sizes_text(SIZES)}; --quick: "
                                                                        f"{sizes_text(QUICK_SIZES)})")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    if args.draws is not None and args.draws < 2:
        parser.error(f"--draws must be at least 2 (an interval over the draws needs two), got {args.draws}")
    from jaxdc.workflows.evaluate_checkpoints import load_networks

    source = FRAMES[args.frame]
    out = args.out or OUT[args.frame]
    try:
        frame = source.load(args.data or source.default_folder())
    except InputDataError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    sizes, draws = (QUICK_SIZES, QUICK_DRAWS) if args.quick else (SIZES, DRAWS)
    sizes, draws = args.sizes or sizes, args.draws or draws
    networks = load_networks(list(args.checkpoint or CHECKPOINTS))
    report = {"machine": machine_info((source.package,)),
              "settings": {"frame": args.frame, "data": f"`{args.data}`" if args.data else source.folder_label,
                           "draws": draws, "sparse_points": SPARSE_POINTS, "protocol": PROTOCOL, "quick": args.quick,
                           "checkpoints": [n.checkpoint for n in networks]},
              "sizes": []}
    with tempfile.TemporaryDirectory() as scratch:
        for height, width in sizes:
            folder = os.path.join(scratch, f"{args.frame}_{height}x{width}")
            report["sizes"].append(evaluate_size(networks, source.at_size(frame, height, width), draws, folder))
            print(size_markdown(report["sizes"][-1]), flush=True)
        first = os.path.join(scratch, f"{args.frame}_{sizes[0][0]}x{sizes[0][1]}")
        os.makedirs(out, exist_ok=True)
        figure = save_figure(networks, first, os.path.join(out, "real_frame.png"), source.title)
    report["figure"] = figure and os.path.basename(figure)
    paths = save_results(report, report_markdown(report), out, "real_frame")
    print("wrote", *paths, *([figure] if figure else []))
    return 0


if __name__ == "__main__":
    sys.exit(main())
