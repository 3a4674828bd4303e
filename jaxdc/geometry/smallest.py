"""Sorting networks of elementwise min / max over the leading axis of integer key arrays.

The window neighbour search (`jaxdc.geometry.neighbours`) keeps, for every pixel at once, the k smallest of
M candidate keys: it sorts the keys of n candidates at a time (`sort_keys`) and merges them into the n
smallest so far (`merge_smallest`). Every step is a min or max of whole arrays, so it vectorises across
pixels, where `lax.top_k` on XLA's CPU backend sorts each pixel's row on its own (timings in
benchmarks/README.md). Keys are unique per element in that use (each holds its candidate's slot), so min / max
carry everything; equal keys would be returned as copies.

Both networks are bitonic: a stage compare-exchanges rows i and i + stride within blocks of 2 * stride rows,
ascending or descending by block; n must be a power of two.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np


def _stage(x: jnp.ndarray, stride: int, size: int) -> jnp.ndarray:
    """One bitonic stage on x (n, ...): rows i, i + stride exchanged within blocks of 2 * stride rows, ascending
    where the block's first row has bit `size` clear (all ascending when size >= n), descending elsewhere."""
    n = x.shape[0]
    pairs = x.reshape((n // (2 * stride), 2, stride) + x.shape[1:])
    low, high = jnp.minimum(pairs[:, 0], pairs[:, 1]), jnp.maximum(pairs[:, 0], pairs[:, 1])
    ascending = np.array([(block * 2 * stride) & size == 0 for block in range(n // (2 * stride))])
    ascending = jnp.asarray(ascending).reshape((-1,) + (1,) * (low.ndim - 1))
    first, second = jnp.where(ascending, low, high), jnp.where(ascending, high, low)
    return jnp.stack([first, second], axis=1).reshape(x.shape)


def _check_rows(n: int) -> None:
    if n < 1 or n & (n - 1):
        raise ValueError(f"a bitonic network needs a power-of-two number of rows, got {n}")


def sort_keys(x: jnp.ndarray) -> jnp.ndarray:
    """x (n, ...) sorted along the leading axis, ascending (n a power of two)."""
    n, size = x.shape[0], 2
    _check_rows(n)
    while size <= n:
        stride = size // 2
        while stride >= 1:
            x = _stage(x, stride, size)
            stride //= 2
        size *= 2
    return x


def merge_smallest(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """The n smallest of a and b (each (n, ...), ascending along the leading axis), ascending: (n, ...).

    min(a_i, b_{n-1-i}) holds the n smallest of both as a bitonic sequence, which a cleaner (stages of
    strides n/2 .. 1, all ascending) sorts.
    """
    n = a.shape[0]
    _check_rows(n)
    x, stride = jnp.minimum(a, b[::-1]), n // 2
    while stride >= 1:
        x = _stage(x, stride, 2 * n)
        stride //= 2
    return x
