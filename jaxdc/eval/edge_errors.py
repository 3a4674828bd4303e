"""Kinds of depth error, judged against the true depths around each pixel (the second table of `jaxdc reach`).

For a pixel i with depth d_i, true depth g_i and the true depths g_j of its window W(i) (the propagation's
candidates: the (2r+1)^2 pixels `dilation` apart around i, i included; pixels without valid ground truth left out),
with a relative tolerance tau, the error of d_i is of one kind:

  right surface   |d_i - g_i| <= tau g_i;
  other surface   not right, but |d_i - g_j| <= tau g_j for some j in W(i): d_i lies on a surface of the window
                  that is not i's own, as where an edge is drawn in the wrong place. The k nearest in 3-D are
                  chosen on the depth map, so for such a pixel they lie on the same wrong surface and a convex
                  step over them cannot leave it (benchmarks/propagation_learnability.py); the 2-D set reaches
                  across the edge;
  between         neither, but min_W g <= d_i <= max_W g: a depth between the window's surfaces (mixed depth,
                  blur), which a convex step can pull back onto one;
  beyond          d_i outside every true depth of the window: an error wider than the window.

Away from depth jumps a window's truths vary only along slanted surfaces, where every depth within their range is
within tau of one of them: there "other surface" means a depth of the same surface a few pixels off, and
"between" is (nearly) empty.

`ErrorKinds` sorts the pixels of each image's edge band (`jaxdc.eval.metrics.EdgeBand`) and of its rest into these
kinds by the propagation's input depth, and for each (region, kind) pools over images the pixel count and the
squared error of several depth maps of the same images (the input itself, the prediction, ideal steps), so the
table says where the input's error lies and how much of each kind each depth map repairs. Pooled: an RMSE here is
over all pixels of that kind in all images, not the per-image mean of `jaxdc.eval.metrics`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxdc.eval.metrics import EdgeBand, Protocol, depth_edge_band

KINDS = ("right surface", "other surface", "between", "beyond")
REGIONS = ("edge band", "rest")


def window_true_depths(gt: np.ndarray, valid: np.ndarray, radius: int, dilation: int = 1):
    """Yields, for every offset of the (2r+1)^2 window (self included), the shifted truth and its validity.

    gt, valid: (H, W) metres and bool. Each yield is (g_j, valid_j), both (H, W): the truth of the pixel
    (v + dv, u + du) at (v, u); pixels whose window slot falls outside the image are not valid.
    """
    pad = radius * dilation
    padded_gt = np.pad(np.where(valid, gt, 0.0), pad)
    padded_valid = np.pad(valid, pad)
    height, width = gt.shape
    for dv in range(-pad, pad + 1, dilation):
        for du in range(-pad, pad + 1, dilation):
            rows, cols = slice(pad + dv, pad + dv + height), slice(pad + du, pad + du + width)
            yield padded_gt[rows, cols], padded_valid[rows, cols]


def error_kinds(depth: np.ndarray, gt: np.ndarray, valid: np.ndarray, radius: int, dilation: int = 1,
                tolerance: float = 0.05) -> np.ndarray:
    """The kind of each pixel's error (module docstring): (H, W) int8, the index into KINDS (-1 where not valid).

    depth, gt: (H, W) metres; valid: (H, W) bool, the pixels with valid ground truth; tolerance: tau (relative).
    """
    right = np.abs(depth - gt) <= tolerance * gt
    near_other = np.zeros(gt.shape, bool)
    lowest = np.full(gt.shape, np.inf)
    highest = np.full(gt.shape, -np.inf)
    for g_j, valid_j in window_true_depths(gt, valid, radius, dilation):
        near_other |= valid_j & (np.abs(depth - g_j) <= tolerance * g_j)
        lowest = np.where(valid_j, np.minimum(lowest, g_j), lowest)
        highest = np.where(valid_j, np.maximum(highest, g_j), highest)
    between = (depth >= lowest) & (depth <= highest)
    kinds = np.select([right, near_other, between], [0, 1, 2], default=3).astype(np.int8)
    return np.where(valid, kinds, -1).astype(np.int8)


class ErrorKinds:
    """Pooled counts and squared errors per (region, kind) over images (module docstring)."""

    def __init__(self, protocol: Protocol, band: EdgeBand, radius: int, dilation: int, tolerance: float,
                 labels: list[str]):
        """labels: the depth maps scored per kind, the first being the one the kinds are judged on."""
        self.protocol, self.band = protocol, band
        self.radius, self.dilation, self.tolerance = radius, dilation, tolerance
        self.labels = list(labels)
        self.count = np.zeros((len(REGIONS), len(KINDS)), np.int64)
        self.squared = np.zeros((len(self.labels), len(REGIONS), len(KINDS)))

    def add(self, depths: dict[str, np.ndarray], gt: np.ndarray) -> None:
        """One image: depths {label: (H, W) or (H, W, 1) metres} for every label, gt the same shape."""
        gt = np.asarray(gt, np.float64).reshape(np.shape(gt)[:2])
        valid = (gt > self.protocol.min_depth) & (gt < self.protocol.max_depth)
        maps = {label: np.asarray(depths[label], np.float64).reshape(gt.shape) for label in self.labels}
        kinds = error_kinds(maps[self.labels[0]], gt, valid, self.radius, self.dilation, self.tolerance)
        in_band = depth_edge_band(gt, valid, self.band)
        for r, region in enumerate((in_band, valid & ~in_band)):
            for k in range(len(KINDS)):
                mask = region & (kinds == k)
                self.count[r, k] += int(mask.sum())
                for l, label in enumerate(self.labels):
                    self.squared[l, r, k] += float(np.sum((maps[label][mask] - gt[mask]) ** 2))

    def add_batch(self, depths: dict[str, np.ndarray], gt: np.ndarray) -> None:
        """Images of a batch: depths {label: (N, H, W, 1)}, gt (N, H, W, 1)."""
        for n in range(len(gt)):
            self.add({label: depth[n] for label, depth in depths.items()}, gt[n])

    def record(self) -> dict[str, Any]:
        """{settings, rows}: one row per region and kind, then the region's total ("all"), with the pixel share
        and the share of the first label's squared error within the region, and each label's pooled RMSE in the
        protocol's unit (None where the row has no pixel)."""
        rows = []
        for r, region in enumerate(REGIONS):
            total_count, total_squared = self.count[r].sum(), self.squared[0, r].sum()
            for k, kind in enumerate(KINDS + ("all",)):
                count = self.count[r, k] if k < len(KINDS) else total_count
                squared = self.squared[:, r, k] if k < len(KINDS) else self.squared[:, r].sum(axis=-1)
                rmse = {label: (float(np.sqrt(squared[l] / count)) * self.protocol.depth_scale if count else None)
                        for l, label in enumerate(self.labels)}
                rows.append({"region": region, "kind": kind, "pixels": int(count),
                             "pixel_share": float(count / total_count) if total_count else None,
                             "error_share": float(squared[0] / total_squared) if total_squared else None,
                             "rmse": rmse})
        return {"tolerance": self.tolerance, "window_radius": self.radius, "window_dilation": self.dilation,
                "labels": self.labels, "rows": rows}


def error_kinds_markdown(record: dict[str, Any], unit: str) -> str:
    """The error-kinds part of a reach record as a Markdown table with its caption."""
    labels = record["labels"]
    header = ["Region", "Kind of input error", "pixels", "share of its squared error"] + \
             [f"RMSE [{unit}], {label}" for label in labels]
    size = 2 * record["window_radius"] + 1
    lines = [f"### Kinds of error of the propagation's input, against the true depths of its {size}x{size} window",
             "", f"Tolerance {100 * record['tolerance']:g} % of the true depth (jaxdc/eval/edge_errors.py): 'right "
             "surface' within it of the pixel's own truth; 'other surface' within it of another window pixel's "
             "truth (a misplaced edge: its 3-D neighbours lie on that wrong surface); 'between' inside the window's "
             "range of true depths (mixed depth); 'beyond' outside it. RMSE pooled over the kind's pixels of all "
             "images.", "",
             "| " + " | ".join(header) + " |", "| --- | --- |" + " ---: |" * (len(header) - 2)]
    for row in record["rows"]:
        share = lambda value: "–" if value is None else f"{100 * value:.1f} %"  # noqa: E731
        cells = [row["region"], row["kind"], f"{row['pixels']} ({share(row['pixel_share'])})",
                 share(row["error_share"])]
        cells += ["–" if row["rmse"][label] is None else f"{row['rmse'][label]:.4f}" for label in labels]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
