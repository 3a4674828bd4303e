"""Window-mode neighbour search: time per call and recall against an exact KD-tree, per window radius.

For every image size and radius r it measures, on rendered synthetic frames (room + boxes, exact depth):
- compile time of `jit(topk_neighbours_3d)` (lower + compile, once; index and valid, the fields the propagation
  uses) and the median wall time per call;
- the same for a baseline that picks the k candidates with `lax.top_k` over all M exact squared distances
  per pixel (`_top_k_search`: what `topk_neighbours_3d` did before its sorting network; same candidates and
  the same answer up to near-ties), timed alternately with it;
- recall against the exact k-NN of the whole back-projected cloud (scipy cKDTree, float64), on a random
  subsample of pixels at least `--margin` px from the borders (the same pixels for every r):
  `neighbour recall` = fraction of found neighbours that belong to a correct k-NN set (ties on the pixel
  grid make several sets correct), `pixel exact` = fraction of pixels whose k neighbours all do.

Usage (a few minutes on 2 CPU cores with the defaults):

    python benchmarks/bench_neighbours.py [--sizes 228x304 480x640] [--radii 2 3 4 5] [--out benchmarks/results]

Writes `<out>/bench_neighbours.json` and `<out>/bench_neighbours.md` (machine, versions, date, table).
"""

from __future__ import annotations

import argparse
import functools
import os
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from scipy.spatial import cKDTree

from jaxdc.bench import measure, report
from jaxdc.data.synth import render_sequence
from jaxdc.geometry import backproject, topk_neighbours_3d, window_offsets
from jaxdc.model.config import ModelConfig


def _size(text: str) -> tuple[int, int]:
    height, width = text.lower().split("x")
    return int(height), int(width)


def _parse(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", nargs="+", type=_size, default=[(228, 304), (480, 640)], help="HxW")
    parser.add_argument("--radii", nargs="+", type=int, default=[2, 3, 4, 5])
    parser.add_argument("--k", type=int, default=ModelConfig().num_neighbours, help="neighbours per pixel")
    parser.add_argument("--repeats", type=int, default=5, help="timed calls per configuration (median reported)")
    parser.add_argument("--samples", type=int, default=4000, help="pixels checked against the KD-tree")
    parser.add_argument("--margin", type=int, default=5, help="border band (px) excluded from the recall")
    parser.add_argument("--scenes", type=int, default=3, help="rendered scenes per size (seeds seed, seed+1, ...)")
    parser.add_argument("--seed", type=int, default=0, help="first scene seed and the pixel subsample seed")
    parser.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "results"))
    return parser.parse_args(argv)


def _scene(seed: int, height: int, width: int) -> tuple[jnp.ndarray, np.ndarray]:
    """Back-projected points (1, H, W, 3) of one rendered frame (every pixel valid) and its float64 copy."""
    seq = render_sequence(seed=seed, frames=1, height=height, width=width)
    points = jax.jit(backproject)(jnp.asarray(seq.depth[:1, ..., None]), jnp.asarray(seq.K[None], jnp.float32))
    return points, np.asarray(points[0], np.float64).reshape(-1, 3)


def _reference(cloud: np.ndarray, queries: np.ndarray, k: int) -> tuple[np.ndarray, float]:
    """Exact k-th neighbour distance (self excluded) of the query pixels, and the full-cloud query time (s)."""
    start = time.perf_counter()
    tree = cKDTree(cloud)
    kth_all = tree.query(cloud, k + 1)[0][:, -1]
    return kth_all[queries], time.perf_counter() - start


def _recall(cloud: np.ndarray, queries: np.ndarray, index: np.ndarray, valid: np.ndarray, kth: np.ndarray):
    """(neighbour recall, pixel exact) of the found neighbours of the query pixels (see module docstring)."""
    found = np.linalg.norm(cloud[index[queries]] - cloud[queries, None], axis=-1)
    correct = (found <= kth[:, None] * (1 + 1e-5) + 1e-7) & valid[queries]
    return float(correct.mean()), float(correct.all(axis=-1).mean())


def _search(points: jnp.ndarray, valid: jnp.ndarray, k: int, radius: int) -> tuple[jnp.ndarray, jnp.ndarray]:
    """`topk_neighbours_3d`'s index and valid (N, H, W, k): what the propagation uses of it (the distances are
    left out, as under the propagation's jit, so both sides compute the same)."""
    neighbours = topk_neighbours_3d(points, valid, k, radius)
    return neighbours.index, neighbours.valid


def _top_k_search(points: jnp.ndarray, valid: jnp.ndarray, k: int, radius: int) -> jnp.ndarray:
    """Baseline: flat indices (N, H, W, k) of the k nearest window candidates by `lax.top_k` over the (N, H, W, M)
    exact squared distances, each candidate plane sliced in a `lax.scan` over the offsets (invalid slots: -1)."""
    offsets = window_offsets(radius)
    planes = jnp.concatenate([jnp.moveaxis(points, -1, 0), jnp.moveaxis(valid.astype(points.dtype), -1, 0)])
    padded = jnp.pad(planes, ((0, 0), (0, 0), (radius, radius), (radius, radius)))

    def one_offset(_, offset):
        zero = jnp.zeros((), jnp.int32)
        shifted = lax.dynamic_slice(padded, (zero, zero, radius + offset[0], radius + offset[1]), planes.shape)
        diff = shifted[:3] - planes[:3]
        d2 = diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]
        return None, jnp.where((shifted[3] > 0) & (planes[3] > 0), d2, jnp.inf)

    d2 = jnp.moveaxis(lax.scan(one_offset, None, jnp.asarray(offsets))[1], 0, -1)
    negative, slot = lax.top_k(-d2, k)
    width = points.shape[2]
    query = jnp.arange(points.shape[1] * width, dtype=jnp.int32).reshape(1, -1, width, 1)
    flat_offsets = jnp.asarray(offsets[:, 0] * width + offsets[:, 1], jnp.int32)
    return jnp.where(jnp.isfinite(negative), query + flat_offsets[slot], -1)


def _compile(fn, args) -> tuple[float, object]:
    """(compile seconds, the compiled function) of jit(fn) at these arguments."""
    start = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    return time.perf_counter() - start, compiled


def _time_alternated(calls: list, repeats: int) -> list[float]:
    """Median seconds per call of each function in `calls`, timed in alternated rounds after a warm-up each."""
    times = [[] for _ in calls]
    for _ in range(repeats):
        for fn, bucket in zip(calls, times):
            bucket += measure.timed(lambda: jax.block_until_ready(fn()), 1, warmup=0 if bucket else 1)
    return [statistics.median(bucket) for bucket in times]


def _markdown(env: dict, args: argparse.Namespace, rows: list[dict]) -> str:
    lines = [
        "# Window-mode neighbour search: radius vs time and recall, against lax.top_k",
        "",
        f"{env['date']} · {env['cpu']} · {env['cores']} CPUs (load average {env['load_average_at_start'][0]:.1f} "
        f"at the start) · device {env['jax_device']} · "
        f"python {env['python']}, jax {env['jax']}, numpy {env['numpy']}, scipy {env['scipy']}",
        "",
        f"k = {args.k}, dilation 1, batch 1, rendered synthetic frames (`render_sequence`, seeds {args.seed}.."
        f"{args.seed + args.scenes - 1}, every pixel valid); recall (mean over scenes) on up to {args.samples} random "
        f"pixels per scene >= {args.margin} px from the borders vs scipy cKDTree (exact, float64); time: median of "
        f"{args.repeats} alternated calls of each search on the first scene.",
        "",
        "| size | r | candidates | compile s | ms / call | lax.top_k ms / call | speed-up | neighbour recall "
        "| pixel exact | same sets as lax.top_k | cKDTree s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in rows:
        lines.append(
            f"| {row['height']}x{row['width']} | {row['radius']} | {row['candidates']} | {row['compile_s']:.2f} | "
            f"{row['ms_per_call']:.1f} | {row['top_k_ms_per_call']:.1f} | "
            f"{row['top_k_ms_per_call'] / row['ms_per_call']:.2f}x | {row['neighbour_recall']:.4f} | "
            f"{row['pixel_exact']:.4f} | {row['same_sets_as_top_k']:.5f} | {row['kdtree_s']:.2f} |")
    lines += ["", "ms / call: `topk_neighbours_3d` (sort keys and a sorting network); lax.top_k: the baseline above "
              "(`_top_k_search`). same sets: fraction of all pixels of the first scene whose neighbour sets agree. "
              "cKDTree s: scipy build + query of all pixels of the last scene (single-threaded), for scale.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    args = _parse(argv)
    env = measure.machine_info(extra_modules=("scipy",))
    rng = np.random.default_rng(args.seed)
    rows = []
    for height, width in args.sizes:
        v, u = np.mgrid[args.margin:height - args.margin, args.margin:width - args.margin]
        interior = (v * width + u).ravel()
        scenes = []  # (points, cloud, queries, exact k-th distances) per rendered scene
        for scene in range(args.scenes):
            points, cloud = _scene(args.seed + scene, height, width)
            queries = rng.choice(interior, min(args.samples, interior.size), replace=False)
            kth, kdtree_s = _reference(cloud, queries, args.k)
            scenes.append((points, cloud, queries, kth))
        valid = jnp.ones(points.shape[:3] + (1,), bool)
        for radius in args.radii:
            compile_s, compiled = _compile(functools.partial(_search, k=args.k, radius=radius), (points, valid))
            baseline = _compile(functools.partial(_top_k_search, k=args.k, radius=radius), (points, valid))[1]
            first = scenes[0][0]
            per_call, top_k_per_call = _time_alternated([lambda: compiled(first, valid), lambda: baseline(first, valid)],
                                                        args.repeats)
            index, found = compiled(first, valid)
            ours = np.where(np.asarray(found), np.asarray(index), -1)
            same = (np.sort(ours, -1) == np.sort(np.asarray(baseline(first, valid)), -1)).all(-1).mean()
            scores = []
            for points, cloud, queries, kth in scenes:
                index, found = compiled(points, valid)
                scores.append(_recall(cloud, queries, np.asarray(index[0]).reshape(-1, args.k),
                                      np.asarray(found[0]).reshape(-1, args.k), kth))
            recall, exact = np.mean(scores, axis=0)
            row = {"height": height, "width": width, "radius": radius, "candidates": (2 * radius + 1) ** 2 - 1,
                   "compile_s": compile_s, "ms_per_call": per_call * 1e3, "top_k_ms_per_call": top_k_per_call * 1e3,
                   "same_sets_as_top_k": float(same), "neighbour_recall": float(recall),
                   "pixel_exact": float(exact), "pixels_checked": int(sum(len(sc[2]) for sc in scenes)),
                   "kdtree_s": kdtree_s}
            rows.append(row)
            print(f"{height}x{width} r={radius}: compile {compile_s:.2f} s, {per_call * 1e3:.1f} ms/call "
                  f"(lax.top_k {top_k_per_call * 1e3:.1f}), "
                  f"recall {recall:.4f}, pixel exact {exact:.4f}", flush=True)
    settings = {key: value for key, value in vars(args).items() if key != "out"}
    markdown = _markdown(env, args, rows)
    print(markdown)
    report.save_results({"environment": env, "settings": settings, "rows": rows}, markdown, args.out,
                       "bench_neighbours")
    return 0


if __name__ == "__main__":
    sys.exit(main())
