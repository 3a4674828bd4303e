"""Statistics of the synthetic scenes of both styles (rooms, furnished), and the time to render the demo's data.

    python benchmarks/scene_stats.py [--out results/scene_stats] [--quick]
    python benchmarks/scene_stats.py --timing [--out results/scene_stats]

For each style at 96x128 (SCENES_SMALL scenes) and 240x320 (SCENES_LARGE scenes), FRAMES frames a scene,
rendered with `render_sequence` from seeds `scene_seed(SEED, k)`:
  depth histogram   fraction of pixels of the true depth in each of DEPTH_BINS (metres);
  edge band         fraction of pixels within 3 px of a depth discontinuity (a relative 4-neighbour jump
                    > 10 %): `jaxdc.eval.metrics.depth_edge_band` with the evaluation's default EdgeBand;
  sensor holes      fraction of pixels without a sensor value (furnished only; rooms has no sensor);
  SIFT keypoints    per frame, cv2.SIFT_create() with default settings on the 8-bit grey image;
  photometric contrast
                    mean |I_k - warp(I_k+1)| on 0-255 over adjacent frames (k, k+1) with the true relative
                    pose, warping (`jaxdc.geometry.sampling.inverse_warp`) once with the TRUE depth of frame
                    k and once with the LINEAR interpolation (`jaxdc.eval.baselines.linear_fill`) of 500
                    uniform sparse points (drawn, as the dataset's default variant, from the true depth
                    for rooms and from the sensor depth for furnished); over the pixels valid in both warps.
--timing instead renders the demo's dataset (`jaxdc.workflows.demo.FULL`: scenes x frames at its size) with
`render_dataset` once per style, files included, and records the wall time, the process's CPU time (less
sensitive than the wall time to other processes on shared cores) and the load average.
--quick: one scene of two frames at 24x32 (to check that the script runs; its numbers mean nothing).

Writes stats.json and stats.md (with --timing: render_time.json and render_time.md) in --out.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import cv2
import numpy as np

from jaxdc.bench.measure import machine_info
from jaxdc.bench.report import save_results
from jaxdc.data.io import DEPTH_SCALE
from jaxdc.data.sparse import sample_uniform
from jaxdc.data.synth import STYLES, render_dataset, render_sequence, scene_seed
from jaxdc.eval.baselines import linear_fill
from jaxdc.eval.metrics import EdgeBand, depth_edge_band
from jaxdc.eval.photometric_contrast import photometric_contrast

SEED = 0
FRAMES = 4
SCENES_SMALL, SCENES_LARGE = 6, 3
SPARSE_POINTS = 500
DEPTH_BINS = (0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, np.inf)
# Published NYU-Depth-v2 figures that can be named: the Kinect's working range, which the NYU evaluation
# protocols keep (depth capped at 10 m). No published depth histogram, edge fraction or SIFT count of NYU is
# quoted here: none was found whose source could be named.
NYU_DEPTH_RANGE = "about 0.5-10 (the Kinect's working range; NYU protocols cap depth at 10 m)"


def style_statistics(style: str, height: int, width: int, scenes: int, frames: int) -> dict:
    """The statistics of the module docstring for `scenes` scenes of `frames` frames of one style and size."""
    sift = cv2.SIFT_create()
    histogram = np.zeros(len(DEPTH_BINS) - 1)
    edge, holes, keypoints, pixels = 0, 0, [], 0
    nearest, farthest = np.inf, 0.0
    contrast = np.zeros(2)
    contrast_pixels = 0
    for scene in range(scenes):
        sequence = render_sequence(scene_seed(SEED, scene), frames, height, width, style=style)
        measured = sequence.depth if sequence.sensor_depth is None else sequence.sensor_depth
        for k in range(frames):
            depth = sequence.depth[k]
            histogram += np.histogram(depth, bins=DEPTH_BINS)[0]
            nearest, farthest = min(nearest, float(depth.min())), max(farthest, float(depth.max()))
            edge += int(depth_edge_band(depth, depth > 0, EdgeBand()).sum())
            holes += int((measured[k] <= 0).sum())
            pixels += depth.size
            rgb8 = np.clip(np.round(sequence.rgb[k] * 255), 0, 255).astype(np.uint8)
            keypoints.append(len(sift.detect(cv2.cvtColor(rgb8, cv2.COLOR_RGB2GRAY), None)))
            if k + 1 < frames:
                quantised = np.round(measured[k] * DEPTH_SCALE) / DEPTH_SCALE
                rng = np.random.default_rng(np.random.SeedSequence((SEED, scene, k)))
                interpolated = linear_fill(sample_uniform(quantised, SPARSE_POINTS, rng))
                T_ij = np.linalg.inv(sequence.cam_to_world[k + 1]) @ sequence.cam_to_world[k]
                (true_sum, count), (linear_sum, _) = photometric_contrast(
                    sequence.rgb[k], sequence.rgb[k + 1], [depth, interpolated], sequence.K, T_ij)
                contrast += (true_sum, linear_sum)
                contrast_pixels += 3 * count
    return {"style": style, "height": height, "width": width, "scenes": scenes, "frames": frames,
            "depth_bins_m": [float(b) for b in DEPTH_BINS], "depth_histogram": (histogram / pixels).tolist(),
            "depth_min_m": nearest, "depth_max_m": farthest,
            "edge_band_fraction": edge / pixels, "sensor_hole_fraction": holes / pixels,
            "sift_keypoints_per_frame": float(np.mean(keypoints)),
            "photometric_true_depth": float(contrast[0] / contrast_pixels),
            "photometric_linear_depth": float(contrast[1] / contrast_pixels)}


def _bin_label(lo: float, hi: float) -> str:
    return f">= {lo:g} m" if np.isinf(hi) else f"{lo:g}-{hi:g} m"


def stats_markdown(results: list[dict]) -> str:
    """The results as Markdown: a table of the scalar statistics, one of the depth histograms."""
    head = [f"{r['style']} {r['height']}x{r['width']}" for r in results]
    lines = ["# Synthetic scene statistics", "",
             "Written by `python benchmarks/scene_stats.py`; each column: "
             + "; ".join(f"{h}: {r['scenes']} scenes x {r['frames']} frames" for h, r in zip(head, results)) + ".",
             "", "| statistic | " + " | ".join(head) + " | NYU-Depth-v2 (published) |",
             "| --- | " + " | ".join("---:" for _ in head) + " | --- |"]
    rows = [("pixels within 3 px of a depth edge", "edge_band_fraction", "{:.1%}"),
            ("pixels without a sensor value (rooms: no sensor model)", "sensor_hole_fraction", "{:.1%}"),
            ("SIFT keypoints per frame", "sift_keypoints_per_frame", "{:.0f}"),
            ("photometric contrast, true depth [0-255]", "photometric_true_depth", "{:.2f}"),
            ("photometric contrast, linear-interpolated depth [0-255]", "photometric_linear_depth", "{:.2f}")]
    for label, key, fmt in rows:
        lines.append(f"| {label} | " + " | ".join(fmt.format(r[key]) for r in results) + " | not quoted |")
    lines.append("| depth range [m] | " + " | ".join(f"{r['depth_min_m']:.2f}-{r['depth_max_m']:.2f}" for r in results)
                 + f" | {NYU_DEPTH_RANGE} |")
    lines += ["", "Depth histogram (fraction of pixels of the true depth):", "",
              "| depth | " + " | ".join(head) + " |", "| --- | " + " | ".join("---:" for _ in head) + " |"]
    bins = results[0]["depth_bins_m"]
    for b in range(len(bins) - 1):
        lines.append(f"| {_bin_label(bins[b], bins[b + 1])} | "
                     + " | ".join(f"{r['depth_histogram'][b]:.1%}" for r in results) + " |")
    return "\n".join(lines)


def render_timing() -> dict:
    """Wall time of `render_dataset` for the demo's dataset, once per style (files written to a temp dir)."""
    from jaxdc.workflows.demo import FULL
    times = {}
    for style in STYLES:
        with tempfile.TemporaryDirectory() as folder:
            start, start_cpu = time.perf_counter(), time.process_time()
            render_dataset(folder, scenes=FULL.scenes, frames=FULL.frames, height=FULL.height, width=FULL.width,
                           seed=SEED, test_scenes=FULL.test_scenes, style=style)
            times[style] = {"wall": time.perf_counter() - start, "cpu": time.process_time() - start_cpu}
    return {"scenes": FULL.scenes, "frames": FULL.frames, "height": FULL.height, "width": FULL.width,
            "seconds": times, "load_average_after": list(os.getloadavg())}


def timing_markdown(timing: dict, machine: dict) -> str:
    return "\n".join([
        "# Rendering the demo's data", "",
        f"`render_dataset` of {timing['scenes']} scenes x {timing['frames']} frames at {timing['height']}x"
        f"{timing['width']} (the demo's dataset, PNG files and every sparse variant included), measured once "
        f"per style on {machine['cores']} cores ({machine['cpu']}), load average "
        f"{machine['load_average_at_start']} before and {timing['load_average_after']} after: other processes "
        "on shared cores inflate these times.", "",
        "| style | wall time [s] | CPU time [s] |", "| --- | ---: | ---: |"]
        + [f"| {s} | {t['wall']:.1f} | {t['cpu']:.1f} |" for s, t in timing["seconds"].items()])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/scene_stats")
    parser.add_argument("--quick", action="store_true", help="one scene of two frames at 24x32")
    parser.add_argument("--timing", action="store_true", help="time rendering the demo's dataset instead")
    args = parser.parse_args(argv)
    plan = [(24, 32, 1, 2)] if args.quick else [(96, 128, SCENES_SMALL, FRAMES), (240, 320, SCENES_LARGE, FRAMES)]
    machine = machine_info(("cv2",))
    if args.timing:
        timing = render_timing()
        markdown = timing_markdown(timing, machine)
        save_results({"machine": machine, "timing": timing}, markdown, args.out, "render_time")
    else:
        results = [style_statistics(style, h, w, scenes, frames) for h, w, scenes, frames in plan for style in STYLES]
        markdown = stats_markdown(results)
        save_results({"machine": machine, "results": results}, markdown, args.out, "stats")
    print(markdown)
    return 0


if __name__ == "__main__":
    sys.exit(main())
