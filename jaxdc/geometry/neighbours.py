"""Fixed-k neighbour search with static output shapes: window (3-D), 2-D (image distance) and exact modes.

Window mode (the one the propagation uses): the candidates of pixel (v, u) are the (2r+1)^2 - 1 pixels
(v + dv * dilation, u + du * dilation), |dv|, |du| <= r, other than itself. Candidate points come from
fixed-size shifted slices of a zero-padded point map, so time and memory are O(H * W * (2r+1)^2) and no
data-dependent shape appears. Candidates outside the image or without valid depth (and the pixel itself)
are masked with +inf before `lax.top_k` picks the k smallest squared 3-D distances.

Every mode returns a `Neighbours` tuple. Unfilled slots (fewer than k admissible candidates, or a query
pixel without valid depth) have valid = False, index = the query pixel itself and distance = 0: finite
placeholders, so masked arithmetic downstream never produces NaN. Indices are integers and carry no
gradient; gradients flow through the returned distances and through values taken with
`gather_neighbours`. Pixel indices are flat: index = v * W + u (u = column, v = row).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxdc.errors import InputDataError


class Neighbours(NamedTuple):
    """k neighbours per query; shapes (N, H, W, k) (window/2-D modes) or (N, P, k) (exact mode)."""

    index: jnp.ndarray  # int32 flat index into H*W (or P) of each neighbour; the query itself where invalid
    distance: jnp.ndarray  # float32 Euclidean distance to the query: metres (3-D), pixels (2-D); 0 where invalid
    valid: jnp.ndarray  # bool, False for unfilled slots


def window_offsets(radius: int, dilation: int = 1) -> np.ndarray:
    """Candidate offsets (M, 2) int32 [dv, du] in pixels, M = (2r+1)^2 - 1, self excluded.

    Sorted by image distance (ties in raster order), so equal 3-D distances resolve towards the
    image-nearest candidate (`lax.top_k` keeps the lower position on ties).
    """
    if radius < 1 or dilation < 1:
        raise InputDataError("window_offsets", f"radius and dilation must be >= 1, got {radius}, {dilation}")
    steps = np.arange(-radius, radius + 1) * dilation
    dv, du = np.meshgrid(steps, steps, indexing="ij")
    offsets = np.stack([dv.ravel(), du.ravel()], axis=-1)
    offsets = offsets[(offsets != 0).any(axis=-1)]
    order = np.argsort((offsets**2).sum(axis=-1), kind="stable")
    return offsets[order].astype(np.int32)


def _check_k(k: int, candidates: int) -> None:
    """Refuses k > candidates per query, before any distance is computed (or compiled)."""
    if k > candidates:
        raise InputDataError("neighbour search", f"k = {k} exceeds the {candidates} candidates per query")


def _select(d2: jnp.ndarray, admissible: jnp.ndarray, k: int) -> tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]:
    """k smallest admissible squared distances along the last axis: (slot int32, distance, valid bool)."""
    negative, slot = lax.top_k(-jnp.where(admissible, d2, jnp.inf), k)
    valid = jnp.isfinite(negative)
    # The clamp keeps the sqrt gradient finite for (degenerate) coincident points.
    distance = jnp.where(valid, jnp.sqrt(jnp.maximum(jnp.where(valid, -negative, 1.0), 1e-12)), 0.0)
    return slot.astype(jnp.int32), distance, valid


def _window_select(
    d2: jnp.ndarray, admissible: jnp.ndarray, k: int, offsets: np.ndarray, width: int
) -> Neighbours:
    """Top-k over window candidates (N, H, W, M), mapped from candidate slots to flat pixel indices."""
    slot, distance, valid = _select(d2, admissible, k)
    height = d2.shape[1]
    query = jnp.arange(height * width, dtype=jnp.int32).reshape(1, height, width, 1)
    flat_offsets = jnp.asarray(offsets[:, 0] * width + offsets[:, 1], dtype=jnp.int32)
    index = jnp.where(valid, query + flat_offsets[slot], query)
    return Neighbours(index, distance, valid)


def _window_sq_distances(points: jnp.ndarray, is_valid: jnp.ndarray, offsets: np.ndarray, pad: int):
    """Squared 3-D distances to every window candidate and their admissibility, each (N, H, W, M).

    A `lax.scan` over the offsets slices a zero-padded (4, N, H, W) stack of X, Y, Z and validity:
    compile time does not grow with the window, and the coordinate-plane layout keeps each step a
    dense elementwise pass (the faster layout on CPU; measurements in benchmarks/README.md).
    """
    planes = jnp.concatenate([jnp.moveaxis(points, -1, 0), jnp.moveaxis(is_valid.astype(points.dtype), -1, 0)])
    padded = jnp.pad(planes, ((0, 0), (0, 0), (pad, pad), (pad, pad)))

    def one_offset(_, offset):
        zero = jnp.zeros((), jnp.int32)  # all start indices int32, also under jax_enable_x64
        shifted = lax.dynamic_slice(padded, (zero, zero, pad + offset[0], pad + offset[1]), planes.shape)
        diff = shifted[:3] - planes[:3]
        # Written out rather than a reduce over the coordinate axis, which XLA's CPU backend runs far slower
        # (benchmarks/README.md).
        d2 = diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]
        return None, (d2, shifted[3] > 0)

    _, (d2, admissible) = lax.scan(one_offset, None, jnp.asarray(offsets))
    return jnp.moveaxis(d2, 0, -1), jnp.moveaxis(admissible, 0, -1) & is_valid


def topk_neighbours_3d(
    points: jnp.ndarray, valid: jnp.ndarray, k: int, radius: int, dilation: int = 1, fixed: int = 0
) -> Neighbours:
    """k nearest window candidates of every pixel by 3-D Euclidean distance (window mode).

    Args:
      points: (N, H, W, 3) float32 camera-frame points in metres (e.g. `backproject(depth, K)`).
      valid: (N, H, W, 1) bool or float (> 0 = valid depth). Invalid pixels are never chosen and get no
        neighbours themselves.
      k: neighbours per pixel (static), k <= (2r+1)^2 - 1.
      radius: window radius r in candidate steps (static).
      dilation: spacing of the candidates in pixels (static).
      fixed: the first `fixed` slots are the `fixed` image-nearest candidates (`window_offsets` order: 4 = the
        4-ring) whatever their 3-D distance, the other k - fixed the 3-D nearest of the remaining candidates
        (static, 0 <= fixed <= k; 0 = all k by 3-D distance).
    Returns:
      Neighbours with index/distance/valid of shape (N, H, W, k), sorted by increasing distance (within the
      fixed slots and within the others).
    """
    if points.ndim != 4 or points.shape[-1] != 3:
        raise InputDataError("topk_neighbours_3d points", f"expected (N, H, W, 3), got {points.shape}")
    if valid.shape != points.shape[:3] + (1,):
        raise InputDataError("topk_neighbours_3d valid", f"expected {points.shape[:3] + (1,)}, got {valid.shape}")
    offsets = window_offsets(radius, dilation)
    _check_k(k, len(offsets))
    if not 0 <= fixed <= k:
        raise InputDataError("neighbour search", f"fixed = {fixed} slots must lie in 0 .. k = {k}")
    d2, admissible = _window_sq_distances(points, valid > 0, offsets, radius * dilation)
    width = points.shape[2]
    if fixed == 0:
        return _window_select(d2, admissible, k, offsets, width)
    parts = [_window_select(d2[..., :fixed], admissible[..., :fixed], fixed, offsets[:fixed], width)]
    if k > fixed:
        parts.append(_window_select(d2[..., fixed:], admissible[..., fixed:], k - fixed, offsets[fixed:], width))
    return Neighbours(*(jnp.concatenate(fields, axis=-1) for fields in zip(*parts)))


@functools.lru_cache(maxsize=32)
def _grid_neighbours(height: int, width: int, k: int, radius: int, dilation: int) -> tuple[np.ndarray, ...]:
    """Host-side, cached result of `topk_neighbours_2d` (it depends on static ints only)."""
    offsets = window_offsets(radius, dilation)
    _check_k(k, len(offsets))
    v = np.arange(height)[:, None, None] + offsets[:, 0]
    u = np.arange(width)[None, :, None] + offsets[:, 1]
    inside = (v >= 0) & (v < height) & (u >= 0) & (u < width)  # (H, W, M)
    d2 = np.broadcast_to((offsets**2).sum(axis=-1).astype(np.float32), inside.shape)
    # Evaluated now even when called under jit (the result is a constant of the traced program); one
    # compiled call is much faster than op-by-op dispatch.
    with jax.ensure_compile_time_eval():
        select = jax.jit(lambda d, a: _window_select(d, a, k, offsets, width))
        return tuple(np.asarray(x) for x in select(d2[None], inside[None]))


def topk_neighbours_2d(height: int, width: int, k: int, radius: int, dilation: int = 1) -> Neighbours:
    """k nearest window candidates by image distance (the ablation without 3-D perception).

    Same candidate window and output type as `topk_neighbours_3d`, batch dimension 1 (broadcast it, e.g.
    via `gather_neighbours`). Candidates outside the image are not chosen, so border pixels get the k
    nearest in-image ones (or fewer, flagged invalid). Equal image distances resolve in the fixed
    order of `window_offsets`. distance is in pixels.
    """
    return Neighbours(*(jnp.asarray(x) for x in _grid_neighbours(height, width, k, radius, dilation)))


def topk_neighbours_exact(points: jnp.ndarray, valid: jnp.ndarray, k: int) -> Neighbours:
    """Exact k nearest neighbours among P points by dense all-pairs distances (small P: O(P^2) memory).

    Args:
      points: (N, P, 3) float32 points (metres).
      valid: (N, P) bool or float (> 0 = valid). Invalid points are never chosen and get no neighbours.
      k: neighbours per point (static), k <= P - 1.
    Returns:
      Neighbours with index (into P), distance, valid of shape (N, P, k), sorted by increasing distance.
    """
    if points.ndim != 3 or points.shape[-1] != 3 or valid.shape != points.shape[:2]:
        raise InputDataError("topk_neighbours_exact", f"expected points (N, P, 3), valid (N, P); got "
                             f"{points.shape}, {valid.shape}")
    count = points.shape[1]
    _check_k(k, count)
    # Coordinate-wise differences (not |a|^2 + |b|^2 - 2ab) so near distances have no cancellation error.
    d2 = sum((points[:, :, None, c] - points[:, None, :, c]) ** 2 for c in range(3))
    is_valid = valid > 0
    admissible = is_valid[:, :, None] & is_valid[:, None, :] & ~jnp.eye(count, dtype=bool)
    slot, distance, found = _select(d2, admissible, k)
    query = jnp.arange(count, dtype=jnp.int32)[None, :, None]
    return Neighbours(jnp.where(found, slot, query), distance, found)


def gather_neighbours(x: jnp.ndarray, index: jnp.ndarray) -> jnp.ndarray:
    """Values of the neighbours: out[n, ..., j, :] = x_flat[n, index[n, ..., j], :].

    Args:
      x: (N, H, W, C) (or (N, P, C)) values; gradients flow back into x.
      index: (N, H, W, k) (or (N, P, k)) int flat indices into H*W (or P); a batch dimension of 1
        broadcasts over N (the output of `topk_neighbours_2d`).
    Returns:
      (N, H, W, k, C) (or (N, P, k, C)).
    """
    n, channels = x.shape[0], x.shape[-1]
    if index.shape[0] not in (1, n) or index.shape[1:-1] != x.shape[1:-1]:
        raise InputDataError("gather_neighbours", f"index {index.shape} does not match values {x.shape}")
    flat = x.reshape(n, -1, channels)
    index = jnp.broadcast_to(index, (n,) + index.shape[1:])
    out = jnp.take_along_axis(flat, index.reshape(n, -1, 1), axis=1)
    return out.reshape(index.shape + (channels,))
