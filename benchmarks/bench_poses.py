"""Accuracy and throughput of the offline pose stage on synthetic sequences with exact poses.

    python benchmarks/bench_poses.py [--out benchmarks/results] [--workers N] [--quick]

Accuracy: every pair (i, i +- offset) of a few sequences rendered with `render_sequence` defaults is
estimated and compared with the ground truth T_ij = inv(P_j) @ P_i: success rate, median and
90th-percentile rotation error (degrees) and translation error (cm) over the valid pairs, and the
share of valid pairs that are badly wrong (> 1 degree or > 5 cm: those would mislead training).
Four tables:
  main     : 240x320 (the `jaxdc synth` default) and 480x640; offset 2 (configs/synthetic.py's
             adjacency); uniform-500 and feature-like-500 sparse samples (jaxdc.data.sparse); both policies;
  radius   : 240x320 and 480x640, offset 2, 150 / 500 / 1500 uniform and feature-like samples (VOID's
             densities): the "nearest" radius fixed at 4 px against radii that follow the samples' spacing;
  harder   : 240x320, offsets 5 and 10 (VOID's adjacency), 200 uniform / 150 feature-like samples;
  policy   : 240x320, offset 10, the parameters of each depth policy.
Throughput: pairs per second of the whole `jaxdc poses` stage (PNG reading included, worker start-up
included, SIFT features reused across a frame's pairs) on a VOID-layout dataset, 1 and N workers.

Writes pose_accuracy.json and pose_accuracy.md in --out (machine, versions, date, settings, results).
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import functools
import os
import sys
import tempfile
import time

import numpy as np

from jaxdc.bench import measure
from jaxdc.bench.report import save_results
from jaxdc.data.sparse import sample_features, sample_uniform
from jaxdc.data.synth import render_dataset, render_sequence
from jaxdc.poses import estimate
from jaxdc.poses.config import PoseConfig
from jaxdc.poses.stage import build_pose_table, open_dataset, pose_settings

BAD_ROTATION_DEG, BAD_TRANSLATION_M = 1.0, 0.05  # a "valid" pair worse than this would mislead training
NO_CHECK = 1e9  # a depth_consistency no pair of samples can exceed: the check switched off
RADIUS_SPACINGS = (0.25, 0.32, 0.5)  # "nearest" radii as fractions of the samples' spacing, compared in "radius"


@dataclasses.dataclass(frozen=True)
class Case:
    """One row of a table: sparse pattern ("uniform"/"features", count), frame offset, pose config."""

    table: str
    sparse: str
    count: int
    offset: int
    config: PoseConfig
    label: str  # the policy and its parameters, as printed


def _policy_label(config: PoseConfig) -> str:
    if config.depth_policy == "dilate":
        return f"dilate {config.dilate_size}x{config.dilate_size}"
    consistency = "off" if config.depth_consistency >= NO_CHECK else f"{config.depth_consistency:g}"
    radius = f"r={config.nearest_radius_px:g} px"
    if config.nearest_radius_spacing > 0:
        radius = (f"r={config.nearest_radius_spacing:g} x spacing" if config.nearest_radius_px == 0
                  else f"r=max({config.nearest_radius_px:g} px, {config.nearest_radius_spacing:g} x spacing)")
    return f"nearest {radius}, consistency {consistency}"


def cases_for(table: str, sparse: list[tuple[str, int]], offsets: list[int], configs: list[PoseConfig]) -> list[Case]:
    return [Case(table, kind, count, offset, config, _policy_label(config))
            for kind, count in sparse for offset in offsets for config in configs]


def draw_sparse(sequence, k: int, kind: str, count: int, seed: int) -> np.ndarray:
    """Frame k's sparse samples: "uniform" or "features" (Shi-Tomasi corners, like VIO points)."""
    rng = np.random.default_rng((seed, k, count))
    if kind == "uniform":
        return sample_uniform(sequence.depth[k], count, rng)
    return sample_features(sequence.rgb[k], sequence.depth[k], count, rng)


@contextlib.contextmanager
def matches_reused():
    """Within the block, `estimate.match_features` matches each (frame i, frame j) feature pair once.

    The SIFT matches of a pair do not depend on the depth policy, and at 480x640 matching is about half
    of an estimate's time; every case of a pair then reuses them (estimate_from_features calls the
    module's match_features). Keyed on the Features objects, which stay alive for the whole block.
    """
    real = estimate.match_features
    memo = {}

    def memoised(features_i, features_j, ratio):
        key = (id(features_i), id(features_j), ratio)
        if key not in memo:
            memo[key] = (features_i, features_j, real(features_i, features_j, ratio))
        return memo[key][2]

    estimate.match_features = memoised
    try:
        yield
    finally:
        estimate.match_features = real


def accuracy(height: int, width: int, seeds: list[int], frames: int, cases: list[Case]) -> list[dict]:
    """One result row per case: success rate and error quantiles against ground truth."""
    results = {case: [] for case in cases}  # case -> (valid, rotation error deg, translation error m, corr, radius)
    with matches_reused():
        for seed in seeds:
            _accuracy_of_sequence(height, width, seed, frames, cases, results)
    return [_row(case, values, height, width) for case, values in results.items()]


def _accuracy_of_sequence(height: int, width: int, seed: int, frames: int, cases: list[Case], results: dict) -> None:
    """Appends every case's pair results on one rendered sequence to `results`."""
    sequence = render_sequence(seed, frames, height, width)
    features = [estimate.extract_features(rgb, PoseConfig()) for rgb in sequence.rgb]
    sparse_maps = {}
    for case in cases:
        key = (case.sparse, case.count)
        if key not in sparse_maps:
            sparse_maps[key] = [draw_sparse(sequence, k, *key, seed) for k in range(frames)]
        for i in range(frames):
            for j in (i - case.offset, i + case.offset):
                if not 0 <= j < frames:
                    continue
                result = estimate.estimate_from_features(features[i], features[j], sparse_maps[key][i],
                                                         sequence.K, case.config)
                truth = np.linalg.inv(sequence.cam_to_world[j]) @ sequence.cam_to_world[i]
                rot, trans = estimate.pose_error(result.T_ij, truth)
                radius = (estimate.nearest_radius(sparse_maps[key][i], case.config)
                          if case.config.depth_policy == "nearest" else float("nan"))
                results[case].append((result.valid, rot, trans, result.qc["num_correspondences"], radius))


def _row(case: Case, values: list, height: int, width: int) -> dict:
    valid = np.array([v[0] for v in values])
    rot = np.array([v[1] for v in values])[valid]
    trans = np.array([v[2] for v in values])[valid]
    corr = np.array([v[3] for v in values], dtype=np.float64)
    return {"table": case.table, "resolution": f"{height}x{width}", "sparse": f"{case.sparse}_{case.count}",
            "offset": case.offset, "policy": case.label, "pairs": len(values),
            "success_rate": float(valid.mean()),
            "rot_median_deg": _quantile(rot, 50), "rot_p90_deg": _quantile(rot, 90),
            "trans_median_cm": 100 * _quantile(trans, 50), "trans_p90_cm": 100 * _quantile(trans, 90),
            "bad_valid_rate": float(np.mean((rot > BAD_ROTATION_DEG) | (trans > BAD_TRANSLATION_M)))
            if valid.any() else float("nan"),
            "median_correspondences": float(np.nanmedian(corr)) if np.isfinite(corr).any() else 0.0,
            "median_radius_px": _quantile(np.array([v[4] for v in values]), 50)}


def _quantile(values: np.ndarray, q: float) -> float:
    values = values[np.isfinite(values)]
    return float(np.percentile(values, q)) if len(values) else float("nan")


def throughput(root: str, workers: int, config: PoseConfig) -> dict:
    """Pairs per second of the stage on the VOID-layout dataset at `root` (offsets +-2, default sparse)."""
    offsets = (-2, 2)
    open_reader = functools.partial(open_dataset, "synthetic", root, "train", offsets, "", 500, 0)
    settings = pose_settings("sift_pnp", "synthetic", offsets, config)
    start = time.perf_counter()
    table = build_pose_table(open_reader, root, "train", settings, config, workers=workers, progress=False)
    seconds = time.perf_counter() - start
    height, width = open_reader().load(0)["rgb"].shape[:2]
    return {"resolution": f"{height}x{width}", "workers": workers, "pairs": len(table), "seconds": seconds,
            "pairs_per_s": len(table) / seconds, "success_rate": float(table.valid.mean())}


_COLUMNS = ("| resolution | sparse | offset | policy | pairs | success | rot median (deg) | rot p90 (deg) "
            "| trans median (cm) | trans p90 (cm) | bad valid | correspondences (median) | radius (px, median) |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|")
_TITLES = {"main": "Default data (targets: success >= 90 %, median rotation < 0.5 deg, median translation < 2 cm)",
           "radius": "Keypoint-depth radius: fixed, or following the samples' spacing sqrt(H*W / samples) (offset 2)",
           "harder": "Harder: larger baselines, fewer samples",
           "policy": "Depth-policy parameters (240x320, offset 10)"}


def markdown(report: dict) -> str:
    m = report["machine"]
    lines = [f"# Pose stage accuracy ({report['date']})", "",
             f"Machine: {m['cpu']} ({m['cores']} cores, 1-min load {m['load_average_at_start'][0]:.1f}), "
             f"OpenCV {m['cv2']}, numpy {m['numpy']}, Python {m['python']}, jaxdc {m['jaxdc']}.",
             f"Sequences: {report['settings']['sequences']}. PoseConfig defaults unless the policy column says "
             "otherwise. Errors are over the valid pairs; 'bad valid' = share of valid pairs with > 1 deg or "
             "> 5 cm error."]
    for table in _TITLES:
        lines += ["", f"## {_TITLES[table]}", "", _COLUMNS]
        for r in (r for r in report["accuracy"] if r["table"] == table):
            lines.append(f"| {r['resolution']} | {r['sparse']} | {r['offset']} | {r['policy']} | {r['pairs']} | "
                         f"{100 * r['success_rate']:.1f} % | {r['rot_median_deg']:.3f} | {r['rot_p90_deg']:.3f} | "
                         f"{r['trans_median_cm']:.2f} | {r['trans_p90_cm']:.2f} | {100 * r['bad_valid_rate']:.1f} % | "
                         f"{r['median_correspondences']:.0f} | {r['median_radius_px']:.1f} |")
    lines += ["", "## Throughput of `jaxdc poses` (VOID-layout PNGs, offsets +-2)", "",
              "| resolution | workers | pairs | seconds | pairs/s | success |", "|---|---|---|---|---|---|"]
    for r in report["throughput"]:
        lines.append(f"| {r['resolution']} | {r['workers']} | {r['pairs']} | {r['seconds']:.2f} | "
                     f"{r['pairs_per_s']:.1f} | {100 * r['success_rate']:.1f} % |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    parser.add_argument("--quick", action="store_true", help="one short sequence per resolution (a smoke run)")
    parser.add_argument("--workers", type=int, default=min(4, os.cpu_count() or 1))
    args = parser.parse_args(argv)
    base = PoseConfig()
    policies = [base, dataclasses.replace(base, depth_policy="dilate")]
    main_cases = cases_for("main", [("uniform", 500), ("features", 500)], [2], policies)
    radius_sparse = [(kind, count) for kind in ("uniform", "features") for count in (150, 500, 1500)]
    radius_cases = cases_for("radius", radius_sparse, [2],
                             [dataclasses.replace(base, nearest_radius_spacing=0.0),  # fixed at 4 px
                              dataclasses.replace(base, nearest_radius_px=0.0)]  # the spacing rule without its floor
                             + [dataclasses.replace(base, nearest_radius_spacing=c) for c in RADIUS_SPACINGS])
    low_res = (main_cases + radius_cases
               + cases_for("harder", [("uniform", 500), ("uniform", 200), ("features", 150)], [5, 10], policies)
               + cases_for("policy", [("uniform", 500)], [10],
                           [dataclasses.replace(base, nearest_radius_px=r, nearest_radius_spacing=0.0)
                            for r in (2.0, 6.0, 8.0)]
                           + [dataclasses.replace(base, depth_consistency=NO_CHECK)]
                           + [dataclasses.replace(base, depth_policy="dilate", dilate_size=s) for s in (8, 12)]))
    seeds, frames, high_seeds, high_frames, dataset_frames = [0, 1, 2, 3], 24, [0, 1, 2], 10, 40
    if args.quick:
        seeds, frames, high_seeds, high_frames, dataset_frames = [0], 12, [0], 5, 8
    report = {"date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
              "machine": measure.machine_info(extra_modules=("cv2", "jaxdc")),
              "settings": {"sequences": f"240x320: seeds {seeds}, {frames} frames each; 480x640: seeds {high_seeds}, "
                                        f"{high_frames} frames each (render_sequence defaults)",
                           "pose_config": dataclasses.asdict(base)},
              "accuracy": [], "throughput": []}
    for (height, width), run_seeds, run_frames, cases in (((240, 320), seeds, frames, low_res),
                                                          ((480, 640), high_seeds, high_frames,
                                                           main_cases + radius_cases)):
        start = time.perf_counter()
        report["accuracy"] += accuracy(height, width, run_seeds, run_frames, cases)
        print(f"accuracy {height}x{width}: {time.perf_counter() - start:.1f} s", flush=True)
    report["accuracy"].sort(key=lambda r: (list(_TITLES).index(r["table"]), r["resolution"] != "240x320"))
    with tempfile.TemporaryDirectory() as tmp:
        root = render_dataset(os.path.join(tmp, "synth"), scenes=1, frames=dataset_frames, height=240, width=320,
                              seed=0, test_scenes=0)
        for workers in sorted({1, args.workers}):
            report["throughput"].append(throughput(root, workers, base))
    text = markdown(report)
    print(text)
    save_results(report, text, args.out, "pose_accuracy")
    return 0


if __name__ == "__main__":
    sys.exit(main())
