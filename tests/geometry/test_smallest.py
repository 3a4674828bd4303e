"""Sorting networks on key arrays: against numpy's sort, jitted and not, and the power-of-two rule."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from jaxdc.geometry.smallest import merge_smallest, sort_keys


def _unique_keys(rng, rows: int, shape=(3, 5)) -> np.ndarray:
    """(rows, *shape) int32 keys, unique along the leading axis at every element (as the window search's are)."""
    return np.stack([rng.permutation(10 * rows)[:rows] for _ in range(int(np.prod(shape)))], -1).reshape(
        (rows,) + shape).astype(np.int32)


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.parametrize("rows", [1, 2, 4, 8, 16])
def test_sort_keys_equals_numpy_sort(rows, jit):
    keys = _unique_keys(np.random.default_rng(rows), rows)
    fn = jax.jit(sort_keys) if jit else sort_keys
    np.testing.assert_array_equal(fn(keys), np.sort(keys, axis=0))


@pytest.mark.parametrize("jit", [False, True])
@pytest.mark.parametrize("rows", [1, 2, 8, 16])
def test_merge_keeps_the_smallest_of_both(rows, jit):
    both = _unique_keys(np.random.default_rng(10 + rows), 2 * rows)
    a, b = np.sort(both[:rows], axis=0), np.sort(both[rows:], axis=0)
    fn = jax.jit(merge_smallest) if jit else merge_smallest
    np.testing.assert_array_equal(fn(a, b), np.sort(both, axis=0)[:rows])
    if rows > 1:  # the merge relies on sorted inputs: unsorted ones give a wrong answer
        assert not np.array_equal(fn(a[::-1], b), np.sort(both, axis=0)[:rows])


def test_networks_need_a_power_of_two_rows():
    keys = np.zeros((6, 2), np.int32)
    with pytest.raises(ValueError, match="power-of-two"):
        sort_keys(keys)
    with pytest.raises(ValueError, match="power-of-two"):
        merge_smallest(keys, keys)
