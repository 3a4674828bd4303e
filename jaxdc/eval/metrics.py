"""Depth-completion error and accuracy metrics, computed per image and averaged over images.

Metrics (p = prediction, g = ground truth, over the valid pixels of one image):

    MAE    = mean |p - g|                          x depth_scale   (m or mm)
    RMSE   = sqrt(mean (p - g)^2)                  x depth_scale
    iMAE   = mean |1/p - 1/g|                      x inverse_scale (1/m or 1/km)
    iRMSE  = sqrt(mean (1/p - 1/g)^2)              x inverse_scale
    AbsREL = mean |p - g| / g                      (unitless)
    delta_t = fraction of pixels with max(p/g, g/p) < t, t in {1.25, 1.25^2, 1.25^3}

A dataset score is the mean of the per-image scores (images without a valid pixel are skipped and
counted), as in the NYU-Depth-v2 and VOID reference evaluations.

Protocols fix which ground-truth pixels count and the reporting units:

- ``nyu``: gt > 1e-4 m; metres and 1/m (sparse-to-dense, NLSPN, GraphCSPN).
- ``void``: 0.2 < gt < 5.0 m; MAE/RMSE in millimetres, iMAE/iRMSE in 1/km (VOICED, KBNet).
  1/km: an inverse depth in 1/m times 1000.
- ``synthetic`` (our default for the rendered scenes): 0.1 < gt < 10.0 m; metres and 1/m, so its
  numbers read like NYU's. The renderer's rooms lie inside this range; the bounds only drop
  pixels the renderer marks as background or degenerate.

Predictions are clamped below at ``PRED_FLOOR_M`` (1 mm) before scoring, so a method that leaves a
hole (depth 0) gets a large but finite inverse error instead of infinity.

Edge band (`EdgeBand`, where propagation and 3-D neighbours should matter): a valid pixel is a depth
discontinuity when the ground truth of one of its 4-neighbours (also valid) differs from its own by more
than `threshold` relative to the nearer of the two, |g_p - g_q| > threshold * min(g_p, g_q); both pixels of
such a pair are discontinuity pixels. The band is every valid pixel within `radius` pixels (Chebyshev
distance: a (2 radius + 1)^2 square) of a discontinuity pixel; "rest" is every other valid pixel.
edge_mae / edge_rmse and rest_mae / rest_rmse are MAE / RMSE over those two sets (same units). An image
without a band pixel (or without a rest pixel) gives no value for that pair; their dataset score is the
mean over the images that have one (absent when none has).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import ndimage

from jaxdc.errors import InputDataError

PRED_FLOOR_M = 1e-3  # predictions below this (holes, negative values) are scored as this depth

METRIC_NAMES = ("mae", "rmse", "imae", "irmse", "absrel", "delta1", "delta2", "delta3")
# Headers as the paper's tables print them; lower is better for the first five.
METRIC_LABELS = {"mae": "MAE", "rmse": "RMSE", "imae": "iMAE", "irmse": "iRMSE", "absrel": "AbsREL",
                 "delta1": "δ<1.25", "delta2": "δ<1.25²", "delta3": "δ<1.25³"}
EDGE_METRIC_NAMES = ("edge_mae", "edge_rmse", "rest_mae", "rest_rmse")  # MAE / RMSE in and off the edge band
TABLE_METRIC_NAMES = METRIC_NAMES + EDGE_METRIC_NAMES  # every eval table's metric columns, in this order
METRIC_LABELS.update({"edge_mae": "Edge MAE", "edge_rmse": "Edge RMSE", "rest_mae": "Rest MAE",
                      "rest_rmse": "Rest RMSE"})
LOWER_IS_BETTER = ("mae", "rmse", "imae", "irmse", "absrel") + EDGE_METRIC_NAMES
DEPTH_UNIT_METRICS = ("mae", "rmse") + EDGE_METRIC_NAMES  # reported in the protocol's depth unit


@dataclasses.dataclass(frozen=True)
class Protocol:
    """Valid ground-truth range (exclusive bounds, metres) and reporting units of one benchmark."""

    name: str
    min_depth: float  # a gt pixel counts only if gt > min_depth (m)
    max_depth: float  # ... and gt < max_depth (m); math.inf = no upper bound
    depth_scale: float  # MAE/RMSE are reported in metres times this (1 = m, 1000 = mm)
    inverse_scale: float  # iMAE/iRMSE are reported in 1/m times this (1 = 1/m, 1000 = 1/km)
    depth_unit: str  # label of the MAE/RMSE unit
    inverse_unit: str  # label of the iMAE/iRMSE unit

    def describe(self) -> str:
        """One line for table captions: the valid range and the units."""
        upper = "" if math.isinf(self.max_depth) else f" < {self.max_depth:g} m"
        return (f"protocol `{self.name}`: valid pixels {self.min_depth:g} m < gt{upper}; "
                f"MAE/RMSE in {self.depth_unit}, iMAE/iRMSE in {self.inverse_unit}; "
                "metrics per image, then the mean over images")


PROTOCOLS = {
    "nyu": Protocol("nyu", 1e-4, math.inf, 1.0, 1.0, "m", "1/m"),
    "void": Protocol("void", 0.2, 5.0, 1000.0, 1000.0, "mm", "1/km"),
    "synthetic": Protocol("synthetic", 0.1, 10.0, 1.0, 1.0, "m", "1/m"),
}


def get_protocol(name: str) -> Protocol:
    """The preset of that name (nyu, void, synthetic)."""
    if name not in PROTOCOLS:
        raise InputDataError("protocol", f"unknown protocol {name!r} (known: {', '.join(PROTOCOLS)})")
    return PROTOCOLS[name]


@dataclasses.dataclass(frozen=True)
class EdgeBand:
    """Which pixels lie at a ground-truth depth discontinuity (module docstring)."""

    threshold: float = 0.1  # relative depth jump between 4-neighbours that makes a discontinuity
    radius: int = 3  # pixels (Chebyshev distance) around a discontinuity pixel that belong to the band

    def describe(self) -> str:
        """One line for table captions."""
        return (f"edge band: pixels within {self.radius} px of a ground-truth depth jump of more than "
                f"{100 * self.threshold:g} % between 4-neighbours; rest: the other valid pixels")


def depth_edge_band(gt: np.ndarray, valid: np.ndarray, band: EdgeBand) -> np.ndarray:
    """Edge-band mask (H, W) bool of a ground-truth map gt (H, W) metres with valid (H, W) bool (module docstring)."""
    gt = np.where(valid, gt, 0.0)
    edges = np.zeros(gt.shape, bool)
    for axis in (0, 1):  # vertical, then horizontal neighbour pairs
        first = (slice(None, -1), slice(None)) if axis == 0 else (slice(None), slice(None, -1))
        second = (slice(1, None), slice(None)) if axis == 0 else (slice(None), slice(1, None))
        a, b = gt[first], gt[second]
        jump = valid[first] & valid[second] & (np.abs(a - b) > band.threshold * np.minimum(a, b))
        edges[first] |= jump
        edges[second] |= jump
    size = 2 * band.radius + 1
    edges = ndimage.binary_dilation(edges, structure=np.ones((size, size), bool))
    return edges & valid


def _as_map(x, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    if x.ndim == 3 and x.shape[-1] == 1:
        x = x[..., 0]
    if x.ndim != 2:
        raise InputDataError(name, f"expected a depth map (H,W) or (H,W,1), got shape {x.shape}")
    return x


def image_metrics(pred, gt, protocol: Protocol, band: EdgeBand | None = None) -> dict[str, float] | None:
    """Metrics of one image.

    Args:
      pred: predicted depth (H,W) or (H,W,1), metres.
      gt: ground-truth depth, same shape, metres, 0 = no value.
      protocol: valid range and units.
      band: with it, also the EDGE_METRIC_NAMES that the image has pixels for (module docstring).
    Returns:
      {name: value} for every name in METRIC_NAMES (and the edge metrics), in the protocol's units;
      None if the image has no valid ground-truth pixel.
    """
    pred, gt = _as_map(pred, "prediction"), _as_map(gt, "ground truth")
    if pred.shape != gt.shape:
        raise InputDataError("prediction", f"shape {pred.shape} differs from ground truth {gt.shape}")
    if not np.all(np.isfinite(pred)):
        raise InputDataError("prediction", "contains NaN or infinite depth")
    valid = (gt > protocol.min_depth) & (gt < protocol.max_depth)
    if not valid.any():
        return None
    p = np.maximum(pred[valid], PRED_FLOOR_M)
    g = gt[valid]
    err = p - g
    inv_err = 1.0 / p - 1.0 / g
    ratio = np.maximum(p / g, g / p)
    scores = {
        "mae": float(np.mean(np.abs(err)) * protocol.depth_scale),
        "rmse": float(np.sqrt(np.mean(err ** 2)) * protocol.depth_scale),
        "imae": float(np.mean(np.abs(inv_err)) * protocol.inverse_scale),
        "irmse": float(np.sqrt(np.mean(inv_err ** 2)) * protocol.inverse_scale),
        "absrel": float(np.mean(np.abs(err) / g)),
        "delta1": float(np.mean(ratio < 1.25)),
        "delta2": float(np.mean(ratio < 1.25 ** 2)),
        "delta3": float(np.mean(ratio < 1.25 ** 3)),
    }
    if band is not None:
        in_band = depth_edge_band(gt, valid, band)[valid]
        for prefix, chosen in (("edge", in_band), ("rest", ~in_band)):
            if chosen.any():
                scores[f"{prefix}_mae"] = float(np.mean(np.abs(err[chosen])) * protocol.depth_scale)
                scores[f"{prefix}_rmse"] = float(np.sqrt(np.mean(err[chosen] ** 2)) * protocol.depth_scale)
    return scores


class MetricAccumulator:
    """Collects per-image metrics of one method and averages them over images (edge metrics with `band`)."""

    def __init__(self, protocol: Protocol, band: EdgeBand | None = None):
        self.protocol = protocol
        self.band = band
        self.per_image: list[dict[str, float]] = []
        self.skipped = 0  # images without a valid ground-truth pixel

    def add(self, pred, gt) -> None:
        """Adds one image: pred, gt (H,W) or (H,W,1), metres."""
        scores = image_metrics(pred, gt, self.protocol, self.band)
        if scores is None:
            self.skipped += 1
        else:
            self.per_image.append(scores)

    def add_batch(self, pred, gt) -> None:
        """Adds a batch: pred, gt (N,H,W,1) or (N,H,W), metres."""
        for p, g in zip(np.asarray(pred), np.asarray(gt)):
            self.add(p, g)

    @property
    def count(self) -> int:
        """Number of images scored."""
        return len(self.per_image)

    def mean(self) -> dict[str, float]:
        """{name: mean over images} for every name in METRIC_NAMES, and for each edge metric the mean over
        the images that have it (left out when none has)."""
        if not self.per_image:
            raise InputDataError("evaluation", "no image had a valid ground-truth pixel")
        means = {}
        for name in TABLE_METRIC_NAMES:
            values = [s[name] for s in self.per_image if name in s]
            if values:
                means[name] = float(np.mean(values))
        return means
