"""Pinhole camera maths: pixel grid, back-projection, projection, rigid transforms, intrinsics scaling.

Conventions (docs/conventions.md): u = column, v = row, pixel centres at integer coordinates 0..W-1 and 0..H-1.
A pixel (u, v) with depth Z (metres, along the optical axis) back-projects to
X = (u - cx) / fx * Z, Y = (v - cy) / fy * Z. K is per sample, shape (N, 3, 3), of the form
[[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (a skew entry K[0, 1] is ignored). T_ij (4x4) maps camera-i
coordinates to camera-j coordinates. All functions are pure, jit-able and keep static shapes.
"""

from __future__ import annotations

import jax.numpy as jnp

# Smallest depth (metres) treated as "in front of the camera"; projection clamps z to it so uv stays finite.
DEPTH_EPS = 1e-3


def _focal_centre(K: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """fx, fy, cx, cy of K (N, 3, 3), each shaped (N,)."""
    return K[:, 0, 0], K[:, 1, 1], K[:, 0, 2], K[:, 1, 2]


def _per_sample(values: jnp.ndarray, ndim: int) -> jnp.ndarray:
    """Reshape (N,) to (N, 1, ..., 1) with `ndim` total dims, to broadcast against (N, ...) arrays."""
    return values.reshape(values.shape + (1,) * (ndim - 1))


def pixel_grid(height: int, width: int) -> jnp.ndarray:
    """Pixel-centre coordinates, shape (H, W, 2) float32, last axis [u, v] = [column, row].

    grid[v, u] == [u, v]: centres sit at integer coordinates 0..W-1 (u) and 0..H-1 (v).
    """
    v, u = jnp.meshgrid(jnp.arange(height, dtype=jnp.float32), jnp.arange(width, dtype=jnp.float32), indexing="ij")
    return jnp.stack([u, v], axis=-1)


def backproject(depth: jnp.ndarray, K: jnp.ndarray) -> jnp.ndarray:
    """3-D points in the camera frame for every pixel.

    Args:
      depth: (N, H, W, 1) float32, metres along the optical axis (0 = no value; gives the point (0, 0, 0)).
      K: (N, 3, 3) intrinsics in pixels.
    Returns:
      (N, H, W, 3) float32 points [X, Y, Z] in metres, X = (u - cx) / fx * Z, Y = (v - cy) / fy * Z.
    """
    _, height, width, _ = depth.shape
    fx, fy, cx, cy = (_per_sample(c, 3) for c in _focal_centre(K))
    grid = pixel_grid(height, width)
    z = depth[..., 0]
    x = (grid[..., 0] - cx) / fx * z
    y = (grid[..., 1] - cy) / fy * z
    return jnp.stack([x, y, z], axis=-1)


def project(points: jnp.ndarray, K: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Pixel coordinates of camera-frame points.

    Args:
      points: (N, ..., 3) float32 [X, Y, Z] in metres.
      K: (N, 3, 3) intrinsics.
    Returns:
      uv: (N, ..., 2) float32 [u, v] pixels (centre convention), u = fx X / Z + cx, v = fy Y / Z + cy.
        Z is clamped to >= DEPTH_EPS for the division so uv stays finite; callers must treat z <= DEPTH_EPS
        (behind or at the camera) as invalid.
      z: (N, ..., 1) float32 depth Z of each point (unclamped).
    """
    fx, fy, cx, cy = (_per_sample(c, points.ndim - 1) for c in _focal_centre(K))
    z = points[..., 2]
    z_safe = jnp.maximum(z, DEPTH_EPS)
    u = fx * points[..., 0] / z_safe + cx
    v = fy * points[..., 1] / z_safe + cy
    return jnp.stack([u, v], axis=-1), z[..., None]


def transform(points: jnp.ndarray, T: jnp.ndarray) -> jnp.ndarray:
    """Apply a rigid (or any affine) 4x4 transform per sample: p' = R p + t.

    Args:
      points: (N, ..., 3) float32 in the source frame (metres).
      T: (N, 4, 4); T[:, :3, :3] = R, T[:, :3, 3] = t (the last row is not used).
    Returns:
      (N, ..., 3) points in the target frame.
    """
    flat = points.reshape(points.shape[0], -1, 3)
    moved = jnp.einsum("nij,npj->npi", T[:, :3, :3], flat) + T[:, None, :3, 3]
    return moved.reshape(points.shape)


def invert_pose(T: jnp.ndarray) -> jnp.ndarray:
    """Inverse of rigid transforms (..., 4, 4): [R^T, -R^T t; 0 0 0 1] (exact for rotations, no matrix inverse)."""
    rotation_t = jnp.swapaxes(T[..., :3, :3], -1, -2)
    translation = -jnp.einsum("...ij,...j->...i", rotation_t, T[..., :3, 3])
    top = jnp.concatenate([rotation_t, translation[..., None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], dtype=T.dtype), T.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


def scale_intrinsics(K: jnp.ndarray, factor: float | jnp.ndarray) -> jnp.ndarray:
    """Intrinsics of the image resized by `factor` (0.5 = half size, e.g. one 2x2 average-pooling level).

    Pixel-centre convention: an input coordinate x maps to (x + 0.5) * factor - 0.5, so
    fx' = fx * factor, fy' = fy * factor, c' = (c + 0.5) * factor - 0.5.

    Args:
      K: (..., 3, 3) intrinsics.
      factor: scalar (or an array broadcasting against K's leading dims) size multiplier.
    Returns:
      (..., 3, 3) scaled intrinsics, same dtype as K.
    """
    factor = jnp.asarray(factor, dtype=K.dtype)[..., None, None]
    row_scale = jnp.array([[1.0], [1.0], [0.0]], dtype=K.dtype)  # rows 0 and 1 scale, row 2 is [0, 0, 1]
    shift = jnp.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]], dtype=K.dtype)
    scaled = K * (row_scale * factor + (1.0 - row_scale))
    # c' = c * s + 0.5 * s - 0.5: the affine shift applies to the centre entries only.
    return scaled + shift * (0.5 * factor - 0.5)
