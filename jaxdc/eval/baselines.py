"""Classical (non-learned) depth completion baselines, run in the same harness as the network.

Every baseline maps (sparse (H,W) metres with 0 = no value, rgb (H,W,3) in [0,1]) to a dense
(H,W) float32 depth in metres. None of them looks at the colour image; it is part of the signature
so that all methods are called alike.

- `nearest_fill`: each pixel takes the depth of the nearest sparse pixel (Euclidean image distance).
- `linear_fill`: linear interpolation over the Delaunay triangulation of the sparse pixels; pixels
  outside their convex hull take the nearest sparse depth.
- `morphological_fill`: Ku, Harakeh and Waslander, "In Defense of Classical Image Processing: Fast
  Depth Completion on the CPU" (CRV 2018), the fast variant: invert, diamond dilation, closing,
  small and large hole fills, extension to the top, median and Gaussian blur, re-invert.
"""

from __future__ import annotations

from typing import Callable

import cv2
import numpy as np
from scipy import interpolate, ndimage

from jaxdc.errors import InputDataError


def _check_sparse(sparse) -> np.ndarray:
    sparse = np.asarray(sparse, dtype=np.float32)
    if sparse.ndim == 3 and sparse.shape[-1] == 1:
        sparse = sparse[..., 0]
    if sparse.ndim != 2:
        raise InputDataError("sparse depth", f"expected (H,W) or (H,W,1), got shape {sparse.shape}")
    if not np.all(np.isfinite(sparse)):
        raise InputDataError("sparse depth", "contains NaN or infinite values")
    if not (sparse > 0).any():
        raise InputDataError("sparse depth", "has no valid (> 0) pixel to fill from")
    return sparse


def nearest_fill(sparse, rgb=None) -> np.ndarray:
    """Nearest-neighbour fill. sparse (H,W[,1]) metres, 0 = none -> dense (H,W) float32 metres."""
    sparse = _check_sparse(sparse)
    # The EDT of the "empty" mask returns, for every pixel, the coordinates of the closest zero of
    # that mask, i.e. of the closest valid sparse pixel.
    _, (rows, cols) = ndimage.distance_transform_edt(sparse <= 0, return_indices=True)
    return sparse[rows, cols].astype(np.float32)


def linear_fill(sparse, rgb=None) -> np.ndarray:
    """Linear interpolation (Delaunay) with nearest fill outside the hull. (H,W[,1]) -> (H,W) metres."""
    sparse = _check_sparse(sparse)
    rows, cols = np.nonzero(sparse > 0)
    dense = nearest_fill(sparse)
    if rows.size < 3:
        return dense  # no triangle: nearest is the only interpolant
    grid_r, grid_c = np.mgrid[0:sparse.shape[0], 0:sparse.shape[1]]
    try:
        lin = interpolate.griddata((rows, cols), sparse[rows, cols], (grid_r, grid_c), method="linear")
    except Exception:  # Qhull fails on collinear points: there is no triangulation to interpolate on
        return dense
    inside = np.isfinite(lin)
    dense[inside] = lin[inside]
    return dense


# Ku et al.'s 5x5 diamond kernel (their Fig. 3): dilation with it joins nearby points without
# the blocky look of a full square.
DIAMOND_KERNEL_5 = np.array([[0, 0, 1, 0, 0],
                             [0, 1, 1, 1, 0],
                             [1, 1, 1, 1, 1],
                             [0, 1, 1, 1, 0],
                             [0, 0, 1, 0, 0]], dtype=np.uint8)


def morphological_fill(sparse, rgb=None, max_depth: float | None = None, large_kernel: int = 31) -> np.ndarray:
    """Ku et al.'s fast morphological depth completion. (H,W[,1]) metres -> (H,W) float32 metres.

    Args:
      sparse: sparse depth, metres, 0 = no value.
      rgb: unused.
      max_depth: inversion constant (m). Ku et al. use 100 m for KITTI; default: 1.1 x the largest
        sparse depth, so inverted values stay positive and near surfaces stay the largest values.
      large_kernel: side of the square kernel of the large-hole fill (31 in the paper).
    """
    sparse = _check_sparse(sparse)
    if max_depth is None:
        max_depth = 1.1 * float(sparse.max())
    # 1. Inversion: dilation takes the maximum, which then means the *nearest* surface, so
    #    foreground edges are kept rather than bled over by the background.
    valid = sparse > 0
    depth = np.where(valid, max_depth - sparse, 0.0).astype(np.float32)
    floor = 1e-3 * max_depth  # inverted values above this are "filled"; 0 marks a hole

    # 2. Dilation with the diamond kernel.
    depth = cv2.dilate(depth, DIAMOND_KERNEL_5)
    # 3. Small hole closure: a 5x5 closing joins the dilated blobs.
    depth = cv2.morphologyEx(depth, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    # 4. Small hole fill: empty pixels take a 7x7 dilation.
    empty = depth < floor
    depth[empty] = cv2.dilate(depth, np.ones((7, 7), np.uint8))[empty]
    # 5. Extension to the top: above the highest filled pixel of each column, repeat its value
    #    (sensors rarely see the ceiling / sky region).
    height = depth.shape[0]
    filled = depth > floor
    top = np.where(filled.any(axis=0), filled.argmax(axis=0), height)
    for col in np.nonzero(top < height)[0]:
        depth[:top[col], col] = depth[top[col], col]
    # 6. Large hole fill with a large square dilation, repeated until nothing is left empty (one
    #    pass suffices for the paper's densities; very sparse inputs on big images need more).
    empty = depth < floor
    kernel = np.ones((large_kernel, large_kernel), np.uint8)
    while empty.any():
        depth[empty] = cv2.dilate(depth, kernel)[empty]
        empty = depth < floor
    # 7. Median blur against outliers, then Gaussian blur; blurred values replace filled pixels
    #    only (all pixels are filled by now, so the whole map).
    depth = cv2.medianBlur(depth, 5)
    depth = cv2.GaussianBlur(depth, (5, 5), 0)
    # 8. Re-inversion back to metres.
    return (max_depth - depth).astype(np.float32)


BASELINES: dict[str, Callable[..., np.ndarray]] = {
    "nearest": nearest_fill,
    "linear": linear_fill,
    "morphological": morphological_fill,
}

# Names as the tables print them.
BASELINE_LABELS = {"nearest": "Nearest fill", "linear": "Linear interpolation",
                   "morphological": "Morphological fill (Ku et al.)"}
