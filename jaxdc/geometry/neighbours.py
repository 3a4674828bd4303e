"""Fixed-k neighbour search with static output shapes: window (3-D), 2-D (image distance) and exact modes.

Window mode (the one the propagation uses): the candidates of pixel (v, u) are the (2r+1)^2 - 1 pixels
(v + dv * dilation, u + du * dilation), |dv|, |du| <= r, other than itself. Candidate points come from
fixed-size shifted slices of a zero-padded point map, so time and memory are O(H * W * (2r+1)^2) and no
data-dependent shape appears. Each candidate's squared 3-D distance becomes an integer sort key holding its
slot in the low bits (+inf for candidates outside the image, without valid depth, or of an invalid query),
and a sorting network (`jaxdc.geometry.smallest`) picks the k smallest keys of every pixel at once.

Every mode returns a `Neighbours` tuple. Unfilled slots (fewer than k admissible candidates, or a query
pixel without valid depth) have valid = False, index = the query pixel itself and distance = 0: finite
placeholders, so masked arithmetic downstream never produces NaN. Indices are integers and carry no
gradient; gradients flow through the returned distances and through values taken with
`gather_neighbours`. Pixel indices are flat: index = v * W + u (u = column, v = row).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jax import lax

from jaxdc.errors import InputDataError
from jaxdc.geometry.smallest import merge_smallest, sort_keys


class Neighbours(NamedTuple):
    """k neighbours per query; shapes (N, H, W, k) (window/2-D modes) or (N, P, k) (exact mode)."""

    index: jnp.ndarray  # int32 flat index into H*W (or P) of each neighbour; the query itself where invalid
    distance: jnp.ndarray  # float32 Euclidean distance to the query: metres (3-D), pixels (2-D); 0 where invalid
    valid: jnp.ndarray  # bool, False for unfilled slots


def window_offsets(radius: int, dilation: int = 1) -> np.ndarray:
    """Candidate offsets (M, 2) int32 [dv, du] in pixels, M = (2r+1)^2 - 1, self excluded.

    Sorted by image distance (ties in raster order), so equal 3-D distances resolve towards the
    image-nearest candidate (the window search's keys order equal distances by slot).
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
    return slot.astype(jnp.int32), _distance(-negative, valid), valid


def _distance(d2: jnp.ndarray, valid: jnp.ndarray) -> jnp.ndarray:
    """sqrt(d2) where valid, 0 elsewhere; the clamp keeps the gradient finite for (degenerate) coincident points."""
    return jnp.where(valid, jnp.sqrt(jnp.maximum(jnp.where(valid, d2, 1.0), 1e-12)), 0.0)


_INF_BITS = int(np.array(np.inf, np.float32).view(np.int32))  # above the bits of every finite float32 >= 0
_MISSING = int(np.iinfo(np.int32).max)  # the key of a padding slot: above every real key, +inf's included


def slot_bits(candidates: int) -> int:
    """Low mantissa bits of a window key that hold the candidate's slot (0 .. candidates - 1)."""
    return max(1, (candidates - 1).bit_length())


def _nearest_window_keys(points: jnp.ndarray, is_valid: jnp.ndarray, offsets: np.ndarray, slots: np.ndarray,
                         pad: int, k: int, candidates: int) -> jnp.ndarray:
    """The k smallest sort keys of the window candidates `offsets` (slots `slots`) of every pixel: (N, H, W, k).

    A key is the float32 squared 3-D distance's bit pattern (monotone in the value for values >= 0) with its
    low `slot_bits(candidates)` bits replaced by the candidate's slot, so keys order candidates by distance,
    distances within a relative 2^-(23 - slot_bits) count as equal and resolve towards the lower slot (the
    image-nearer candidate), and the slot is read back from the key. Inadmissible candidates (outside the
    image, without valid depth, or of an invalid query) get the bits of +inf, padding slots (of the last
    chunk, and the start of the scan) the int32 maximum.

    A `lax.scan` over chunks of n = 2^ceil(log2 k) offsets slices each candidate from a zero-padded
    (4, N, H, W) stack of X, Y, Z and validity, sorts the chunk's keys and merges them into the n smallest
    so far (`jaxdc.geometry.smallest`): compile time does not grow with the window, each step is dense
    elementwise passes over coordinate planes, and only n keys per pixel are ever held (the faster layout
    and loop on CPU; measurements in benchmarks/README.md).
    """
    n = 1 << max(0, (k - 1).bit_length())
    chunks = -(-len(offsets) // n)
    missing = chunks * n - len(offsets)  # padded with the query itself, never admissible
    offsets = np.concatenate([offsets, np.zeros((missing, 2), np.int32)]).reshape(chunks, n, 2)
    slots = np.concatenate([slots, np.full(missing, -1)]).astype(np.int32).reshape(chunks, n)
    planes = jnp.concatenate([jnp.moveaxis(points, -1, 0), jnp.moveaxis(is_valid.astype(points.dtype), -1, 0)])
    padded = jnp.pad(planes, ((0, 0), (0, 0), (pad, pad), (pad, pad)))
    slot_mask = (1 << slot_bits(candidates)) - 1
    zero = jnp.zeros((), jnp.int32)  # all start indices int32, also under jax_enable_x64

    def key(offset, slot):
        shifted = lax.dynamic_slice(padded, (zero, zero, pad + offset[0], pad + offset[1]), planes.shape)
        diff = shifted[:3] - planes[:3]
        # Written out rather than a reduce over the coordinate axis, which XLA's CPU backend runs far slower
        # (benchmarks/README.md).
        d2 = (diff[0] * diff[0] + diff[1] * diff[1] + diff[2] * diff[2]).astype(jnp.float32)
        bits = jnp.where((shifted[3] > 0) & (planes[3] > 0), lax.bitcast_convert_type(d2, jnp.int32), _INF_BITS)
        return jnp.where(slot >= 0, (bits & ~slot_mask) | slot, _MISSING)

    def one_chunk(nearest, chunk):
        chunk_offsets, chunk_slots = chunk
        keys = jnp.stack([key(chunk_offsets[j], chunk_slots[j]) for j in range(n)])
        return merge_smallest(nearest, sort_keys(keys)), None

    start = jnp.full((n,) + planes.shape[1:], _MISSING, jnp.int32)
    nearest, _ = lax.scan(one_chunk, start, (jnp.asarray(offsets), jnp.asarray(slots)))
    return jnp.moveaxis(nearest[:k], 0, -1)


def _window_neighbours(points: jnp.ndarray, key: jnp.ndarray, offsets: np.ndarray) -> Neighbours:
    """Neighbours of the chosen keys (N, H, W, k) of the candidates `offsets` (all M, by slot): flat pixel
    indices and the exact 3-D distances to the points (N, H, W, 3)."""
    valid = key < _INF_BITS
    slot = jnp.where(valid, key & ((1 << slot_bits(len(offsets))) - 1), 0)
    _, height, width, _ = points.shape
    query = jnp.arange(height * width, dtype=jnp.int32).reshape(1, height, width, 1)
    flat_offsets = jnp.asarray(offsets[:, 0] * width + offsets[:, 1], dtype=jnp.int32)
    index = jnp.where(valid, query + flat_offsets[slot], query)
    d2 = jnp.sum((gather_neighbours(points, index) - points[..., None, :]) ** 2, axis=-1)
    return Neighbours(index, _distance(d2, valid), valid)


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
      fixed slots and within the others); squared distances within a relative 2^-(23 - slot_bits(M)) (1.5e-5
      for M = 80 candidates) count as equal and resolve towards the image-nearer candidate. distance is the
      exact float distance to the chosen point.
    """
    if points.ndim != 4 or points.shape[-1] != 3:
        raise InputDataError("topk_neighbours_3d points", f"expected (N, H, W, 3), got {points.shape}")
    if valid.shape != points.shape[:3] + (1,):
        raise InputDataError("topk_neighbours_3d valid", f"expected {points.shape[:3] + (1,)}, got {valid.shape}")
    offsets = window_offsets(radius, dilation)
    _check_k(k, len(offsets))
    if not 0 <= fixed <= k:
        raise InputDataError("neighbour search", f"fixed = {fixed} slots must lie in 0 .. k = {k}")
    # (slots, how many of them to keep): all k from all candidates, or the fixed ones and k - fixed of the rest.
    slots = np.arange(len(offsets))
    groups = [(slots, k)] if fixed == 0 else [(slots[:fixed], fixed), (slots[fixed:], k - fixed)]
    keys = [_nearest_window_keys(points, valid > 0, offsets[group], group, radius * dilation, size, len(offsets))
            for group, size in groups if size > 0]
    return _window_neighbours(points, jnp.concatenate(keys, axis=-1), offsets)


@functools.lru_cache(maxsize=32)
def _grid_neighbours(height: int, width: int, k: int, radius: int, dilation: int) -> tuple[np.ndarray, ...]:
    """Host-side, cached result of `topk_neighbours_2d` (it depends on static ints only)."""
    offsets = window_offsets(radius, dilation)
    _check_k(k, len(offsets))
    v = np.arange(height)[:, None, None] + offsets[:, 0]
    u = np.arange(width)[None, :, None] + offsets[:, 1]
    inside = (v >= 0) & (v < height) & (u >= 0) & (u < width)  # (H, W, M)
    d2 = np.where(inside, (offsets**2).sum(axis=-1).astype(np.float32), np.inf)
    slot = np.argsort(d2, axis=-1, kind="stable")[..., :k]  # stable: ties in window_offsets order
    nearest = np.take_along_axis(d2, slot, axis=-1)
    valid = np.isfinite(nearest)
    query = np.arange(height * width, dtype=np.int32).reshape(height, width, 1)
    index = np.where(valid, query + (offsets[:, 0] * width + offsets[:, 1])[slot], query).astype(np.int32)
    distance = np.where(valid, np.sqrt(np.where(valid, nearest, 0.0)), 0.0).astype(np.float32)
    return index[None], distance[None], valid[None]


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
