"""Bilinear sampling at real-valued pixel coordinates and inverse warping of an adjacent frame.

Coordinate convention: u = column, v = row, pixel centres at integer coordinates, so sampling at
(u, v) = (3.0, 2.0) returns image[:, 2, 3] exactly (PyTorch `grid_sample(align_corners=True)` with
normalised coordinates 2u/(W-1) - 1, 2v/(H-1) - 1). A sample is valid iff 0 <= u <= W-1 and
0 <= v <= H-1 (all four taps then lie inside the image); an invalid sample has value 0 and no
gradient. There is no border padding: the photometric loss must ignore invalid pixels anyway.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxdc.errors import InputDataError
from jaxdc.geometry.camera import DEPTH_EPS, backproject, project, transform


def bilinear_sample(image: jnp.ndarray, uv: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Sample `image` bilinearly at pixel coordinates `uv`.

    Differentiable w.r.t. image and uv (piecewise linear in uv; kinks at integer coordinates).

    Args:
      image: (N, H, W, C) float, H >= 2 and W >= 2.
      uv: (N, Ho, Wo, 2) float32 [u, v] in pixels (centre convention, see module docstring). NaN = invalid.
    Returns:
      values: (N, Ho, Wo, C), 0 where invalid.
      valid: (N, Ho, Wo, 1) float32, 1 iff 0 <= u <= W-1 and 0 <= v <= H-1.
    """
    n, height, width, channels = image.shape
    if height < 2 or width < 2:
        raise InputDataError("bilinear_sample image", f"needs H, W >= 2, got shape {image.shape}")
    if uv.shape[0] != n or uv.shape[-1] != 2 or uv.ndim != 4:
        raise InputDataError("bilinear_sample uv", f"expected ({n}, Ho, Wo, 2), got {uv.shape}")
    u, v = uv[..., 0], uv[..., 1]
    valid = (u >= 0) & (u <= width - 1) & (v >= 0) & (v <= height - 1)
    # Replace invalid (possibly huge or NaN) coordinates before any arithmetic so neither the values nor
    # the gradients of valid samples can be polluted (the "double where" pattern).
    u = jnp.where(valid, u, 0.0)
    v = jnp.where(valid, v, 0.0)
    # Left/top tap clipped to W-2 / H-2 so u = W-1 uses taps (W-2, W-1) with weight 1 on the right one.
    u0 = jnp.clip(jnp.floor(u), 0, width - 2)
    v0 = jnp.clip(jnp.floor(v), 0, height - 2)
    wu = (u - u0)[..., None]
    wv = (v - v0)[..., None]
    flat = image.reshape(n, height * width, channels)
    base = (v0.astype(jnp.int32) * width + u0.astype(jnp.int32)).reshape(n, -1, 1)

    def tap(offset: int) -> jnp.ndarray:
        return jnp.take_along_axis(flat, base + offset, axis=1).reshape(uv.shape[:-1] + (channels,))

    top = tap(0) * (1.0 - wu) + tap(1) * wu
    bottom = tap(width) * (1.0 - wu) + tap(width + 1) * wu
    values = top * (1.0 - wv) + bottom * wv
    valid = valid[..., None]
    return jnp.where(valid, values, 0.0), valid.astype(jnp.float32)


def inverse_warp(
    image_j: jnp.ndarray, depth_i: jnp.ndarray, K: jnp.ndarray, T_ij: jnp.ndarray
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Warp frame j into view i: back-project depth_i with K, move by T_ij, project with K, sample image_j.

    Both frames share the intrinsics K (one camera). Differentiable w.r.t. image_j, depth_i and T_ij.

    Args:
      image_j: (N, H, W, C) float, the adjacent frame.
      depth_i: (N, H, W, 1) float32 metres of view i (0 = no value).
      K: (N, 3, 3) intrinsics (pixels, centre convention).
      T_ij: (N, 4, 4) maps camera-i coordinates to camera-j coordinates.
    Returns:
      warped: (N, H, W, C) image_j seen from view i, 0 where invalid.
      valid: (N, H, W, 1) float32; 0 where depth_i <= 0, the point is not in front of camera j
        (z_j <= DEPTH_EPS) or its projection falls outside image j.
    """
    points_j = transform(backproject(depth_i, K), T_ij)
    uv, z_j = project(points_j, K)
    in_front = (depth_i > 0) & (z_j > DEPTH_EPS)
    # Push masked pixels out of bounds so bilinear_sample gives them value 0, validity 0 and no gradient.
    uv = jnp.where(in_front, uv, -1.0)
    return bilinear_sample(image_j, uv)
