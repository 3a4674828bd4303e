"""Geometry layer: pure, jit-able JAX camera maths, bilinear sampling, inverse warping, pyramids, neighbours.

Conventions: u = column, v = row, pixel centres at integer coordinates; depth in metres (0 = no value);
K per sample (N, 3, 3); T_ij maps camera-i coordinates to camera-j coordinates.
"""

from jaxdc.geometry.camera import (
    DEPTH_EPS,
    backproject,
    invert_pose,
    pixel_grid,
    project,
    scale_intrinsics,
    transform,
)
from jaxdc.geometry.neighbours import (
    Neighbours,
    gather_neighbours,
    topk_neighbours_2d,
    topk_neighbours_3d,
    topk_neighbours_exact,
    window_offsets,
)
from jaxdc.geometry.pyramid import avg_pool2, empty_mask_pyramid, pyramid
from jaxdc.geometry.sampling import bilinear_sample, inverse_warp

__all__ = [
    "DEPTH_EPS",
    "Neighbours",
    "avg_pool2",
    "backproject",
    "bilinear_sample",
    "empty_mask_pyramid",
    "gather_neighbours",
    "inverse_warp",
    "invert_pose",
    "pixel_grid",
    "project",
    "pyramid",
    "scale_intrinsics",
    "topk_neighbours_2d",
    "topk_neighbours_3d",
    "topk_neighbours_exact",
    "transform",
    "window_offsets",
]
