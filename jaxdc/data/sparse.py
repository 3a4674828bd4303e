"""Sparse depth sampling from dense depth: uniform random pixels, or image corners like VIO points.

Both samplers return a sparse map of the depth's shape ((H,W) or (H,W,1), float32 metres, 0 = no
sample) holding the depth at the chosen pixels, and are deterministic given the numpy Generator.
"""

from __future__ import annotations

import cv2
import numpy as np

from jaxdc.data.io import check_depth
from jaxdc.errors import InputDataError


def _valid_depth(depth: np.ndarray, source: str) -> np.ndarray:
    """Check a depth map ((H,W) or (H,W,1), metres, 0 = no value) and return it as float32 (H,W)."""
    depth = np.asarray(depth)
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2 or depth.size == 0:
        raise InputDataError(source, f"depth must have shape (H,W) or (H,W,1), got {depth.shape}")
    return check_depth(depth, source)


def _check_count(n: int, source: str) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputDataError(source, f"number of samples must be a positive integer, got {n!r}")
    return int(n)


def _scatter(depth: np.ndarray, flat_index: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """Sparse map of `shape` holding depth at the given flat pixel indices, 0 elsewhere."""
    out = np.zeros(depth.size, np.float32)
    out[flat_index] = depth.ravel()[flat_index]
    return out.reshape(shape)


def sample_uniform(depth: np.ndarray, n: int, rng: np.random.Generator, source: str = "depth") -> np.ndarray:
    """Exactly min(n, #valid) pixels drawn uniformly without replacement from pixels with depth > 0.

    depth: (H,W) or (H,W,1) metres, 0 = no value. Returns float32 of the same shape.
    Raises InputDataError for a bad shape, NaN/negative depth, n < 1, or no valid pixel.
    """
    n = _check_count(n, source)
    shape = np.shape(depth)
    dense = _valid_depth(depth, source)
    valid = np.flatnonzero(dense > 0)
    if valid.size == 0:
        raise InputDataError(source, "no pixel with depth > 0 to sample from")
    chosen = rng.choice(valid, size=min(n, valid.size), replace=False)
    return _scatter(dense, chosen, shape)


def sample_features(rgb: np.ndarray, depth: np.ndarray, n: int, rng: np.random.Generator,
                    source: str = "depth") -> np.ndarray:
    """About n samples at image corners with depth > 0, like points tracked by visual-inertial odometry.

    Shi-Tomasi corners (cv2.goodFeaturesToTrack) on the grey image, spaced by a minimum distance that
    shrinks with n; n of the 2n strongest valid corners are drawn at random (so the Generator matters,
    as VIO keeps a changing subset of tracks). Where the image has fewer valid corners than n, the rest
    are drawn uniformly from the remaining valid pixels, so the count is exactly min(n, #valid).

    rgb: (H,W,3) float in [0,1] or uint8; depth: (H,W) or (H,W,1) metres. Returns float32 of depth's shape.
    """
    n = _check_count(n, source)
    shape = np.shape(depth)
    dense = _valid_depth(depth, source)
    rgb = np.asarray(rgb)
    if rgb.shape != dense.shape + (3,):
        raise InputDataError("rgb", f"rgb must have shape {dense.shape + (3,)} to match the depth, got {rgb.shape}")
    if rgb.dtype != np.uint8:
        if not np.all(np.isfinite(rgb)):
            raise InputDataError("rgb", "rgb contains NaN or infinite values")
        rgb = np.clip(np.round(rgb.astype(np.float64) * 255.0), 0, 255).astype(np.uint8)
    valid_mask = dense > 0
    num_valid = int(valid_mask.sum())
    if num_valid == 0:
        raise InputDataError(source, "no pixel with depth > 0 to sample from")
    n = min(n, num_valid)
    height, width = dense.shape
    grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    min_distance = max(1.0, 0.25 * float(np.sqrt(height * width / n)))
    corners = cv2.goodFeaturesToTrack(grey, maxCorners=4 * n, qualityLevel=1e-3, minDistance=min_distance,
                                      mask=valid_mask.astype(np.uint8))
    if corners is None:
        corner_index = np.zeros(0, np.int64)
    else:
        uv = np.round(corners.reshape(-1, 2)).astype(np.int64)  # (u, v), sub-pixel corners -> nearest pixel
        u, v = np.clip(uv[:, 0], 0, width - 1), np.clip(uv[:, 1], 0, height - 1)
        corner_index = v * width + u
        _, first = np.unique(corner_index, return_index=True)
        corner_index = corner_index[np.sort(first)]  # distinct pixels, strongest first
        # rounding can move a sub-pixel corner next to the mask onto an invalid pixel: drop those
        corner_index = corner_index[valid_mask.ravel()[corner_index]][: 2 * n]
    if corner_index.size >= n:
        chosen = rng.choice(corner_index, size=n, replace=False)
    else:  # too few corners: top up with uniform samples from the other valid pixels
        rest = np.setdiff1d(np.flatnonzero(valid_mask), corner_index)
        chosen = np.concatenate([corner_index, rng.choice(rest, size=n - corner_index.size, replace=False)])
    return _scatter(dense, chosen, shape)
