"""Pictures of results: colour-mapped depth (OpenCV), and matplotlib figures for reports.

matplotlib is the optional `figures` extra: it is imported inside the functions that need it, with
the non-interactive Agg backend, so the rest of jaxdc works without it.
"""

from __future__ import annotations

import json
import math
import os

import cv2
import numpy as np

from jaxdc.errors import InputDataError


def depth_range(*depths) -> tuple[float, float]:
    """(lo, hi) metres spanning the positive values of the given depth maps (2nd and 98th percentile)."""
    values = np.concatenate([np.asarray(d, np.float32).ravel() for d in depths])
    values = values[values > 0]
    if values.size == 0:
        return 0.0, 1.0
    lo, hi = np.percentile(values, [2, 98])
    return float(lo), float(max(hi, lo + 1e-3))


def colourise_depth(depth, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """Depth (H,W[,1]) metres -> (H,W,3) uint8 RGB, near = bright (OpenCV turbo map); 0 -> black."""
    depth = np.asarray(depth, np.float32).reshape(np.shape(depth)[:2])
    if lo is None or hi is None:
        lo, hi = depth_range(depth)
    scaled = np.clip((hi - depth) / (hi - lo), 0.0, 1.0)  # near surfaces at the warm end
    bgr = cv2.applyColorMap(np.round(scaled * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    rgb = bgr[..., ::-1].copy()
    rgb[depth <= 0] = 0
    return rgb


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only; never open a window
    import matplotlib.pyplot as plt

    return plt


def qualitative_grid(samples: list[dict], path: str | os.PathLike, title: str | None = None) -> str:
    """One row per sample: RGB | sparse | prediction | ground truth | |error| map; saves a PNG.

    Args:
      samples: dicts with rgb (H,W,3) in [0,1], sparse, pred, gt ((H,W) or (H,W,1) metres, 0 = none),
        optionally `label` (row title).
      path: output PNG.
    Returns: the path.
    """
    if not samples:
        raise InputDataError("figure", "qualitative grid needs at least one sample")
    plt = _pyplot()
    cols = ("RGB", "sparse", "prediction", "ground truth", "|error| (m)")
    fig, axes = plt.subplots(len(samples), len(cols), figsize=(3.0 * len(cols), 2.4 * len(samples)), squeeze=False)
    for row, sample in enumerate(samples):
        gt = np.asarray(sample["gt"], np.float32).reshape(np.shape(sample["gt"])[:2])
        pred = np.asarray(sample["pred"], np.float32).reshape(gt.shape)
        sparse = np.asarray(sample["sparse"], np.float32).reshape(gt.shape)
        lo, hi = depth_range(gt, pred)
        # Enlarge sparse points so a few hundred pixels are visible at figure size.
        sparse_shown = cv2.dilate(sparse, np.ones((3, 3), np.uint8))
        error = np.where(gt > 0, np.abs(pred - gt), np.nan)
        images = (sample["rgb"], colourise_depth(sparse_shown, lo, hi), colourise_depth(pred, lo, hi),
                  colourise_depth(gt, lo, hi))
        for col, image in enumerate(images):
            axes[row, col].imshow(image if image.dtype == np.uint8 else np.clip(image, 0, 1))
        shown = axes[row, 4].imshow(error, cmap="magma", vmin=0.0, vmax=max(float(np.nanpercentile(error, 99)), 1e-3))
        fig.colorbar(shown, ax=axes[row, 4], fraction=0.046, pad=0.02)
        if "label" in sample:
            axes[row, 0].set_ylabel(sample["label"], fontsize=8)
    for col, name in enumerate(cols):
        axes[0, col].set_title(name, fontsize=10)
    for ax in axes.ravel():
        ax.set_xticks([])
        ax.set_yticks([])
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return os.fspath(path)


def read_metrics_jsonl(path: str | os.PathLike) -> list[dict]:
    """The JSON lines of a training metrics file (one object per logged step)."""
    records = []
    with open(path) as f:
        for number, line in enumerate(f, 1):
            if line.strip():
                try:
                    records.append(json.loads(line))
                except json.JSONDecodeError as e:
                    raise InputDataError(path, f"line {number}: not JSON ({e.msg})") from None
    return records


def training_curves(metrics_path: str | os.PathLike, path: str | os.PathLike, keys: tuple[str, ...] | None = None) -> str:
    """Plots every numeric field (or `keys`) of a metrics.jsonl against `step`, one panel each; saves a PNG."""
    records = [r for r in read_metrics_jsonl(metrics_path) if "step" in r]
    if not records:
        raise InputDataError(metrics_path, "no records with a 'step' field")
    if keys is None:
        keys = tuple(sorted({k for r in records for k, v in r.items()
                             if k != "step" and isinstance(v, (int, float)) and not isinstance(v, bool)}))
    plt = _pyplot()
    ncols = min(3, max(len(keys), 1))
    nrows = max(math.ceil(len(keys) / ncols), 1)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.0 * ncols, 2.8 * nrows), squeeze=False)
    for ax, key in zip(axes.ravel(), keys):
        points = [(r["step"], r[key]) for r in records if isinstance(r.get(key), (int, float))]
        if points:
            steps, values = zip(*points)
            ax.plot(steps, values)
        ax.set_title(key, fontsize=9)
        ax.set_xlabel("step", fontsize=8)
    for ax in axes.ravel()[len(keys):]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return os.fspath(path)
