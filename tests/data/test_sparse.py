"""Sparse depth sampling: exact counts, valid pixels only, determinism, corners, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from jaxdc.data.sparse import sample_features, sample_uniform
from jaxdc.errors import InputDataError


def _depth_with_holes(height=24, width=32):
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 4.0, (height, width)).astype(np.float32)
    depth[:, : width // 4] = 0  # a band without depth: never sampled
    return depth


def _checker_rgb(height=48, width=64, cell=8):
    v, u = np.mgrid[0:height, 0:width]
    board = ((u // cell + v // cell) % 2).astype(np.float32)
    return np.repeat(board[..., None], 3, axis=2)


@pytest.mark.parametrize("shape_suffix", [(), (1,)])
def test_uniform_exact_count_valid_only_and_shape(shape_suffix):
    depth = _depth_with_holes().reshape((24, 32) + shape_suffix)
    sparse = sample_uniform(depth, 100, np.random.default_rng(1))
    assert sparse.shape == depth.shape and sparse.dtype == np.float32
    chosen = sparse > 0
    assert chosen.sum() == 100
    np.testing.assert_array_equal(sparse[chosen], depth[chosen])
    assert not chosen.reshape(24, 32)[:, :8].any()


def test_uniform_deterministic_per_generator_and_takes_all_when_few_valid():
    depth = _depth_with_holes()
    a = sample_uniform(depth, 50, np.random.default_rng(7))
    b = sample_uniform(depth, 50, np.random.default_rng(7))
    c = sample_uniform(depth, 50, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a > 0, c > 0)
    few = np.zeros((24, 32), np.float32)
    few[3, 4], few[10, 20] = 1.5, 2.5
    np.testing.assert_array_equal(sample_uniform(few, 500, np.random.default_rng(0)), few)


@pytest.mark.parametrize("depth, n, problem", [
    (np.zeros((24, 32), np.float32), 10, "no pixel with depth > 0"),
    (np.full((24, 32), np.nan, np.float32), 10, "NaN"),
    (np.full((24, 32), -1.0, np.float32), 10, "negative"),
    (np.ones((24, 32, 2), np.float32), 10, "shape"),
    (np.ones((24, 32), np.float32), 0, "positive integer"),
])
def test_uniform_bad_input(depth, n, problem):
    with pytest.raises(InputDataError, match=problem):
        sample_uniform(depth, n, np.random.default_rng(0), source="frame_7")
    with pytest.raises(InputDataError, match="frame_7"):
        sample_uniform(depth, n, np.random.default_rng(0), source="frame_7")


def test_features_lie_on_corners_count_exact_and_deterministic():
    rgb = _checker_rgb()
    depth = np.full((48, 64, 1), 2.0, np.float32)
    sparse = sample_features(rgb, depth, 20, np.random.default_rng(3))
    assert sparse.shape == (48, 64, 1)
    v, u = np.nonzero(sparse[..., 0])
    assert len(u) == 20
    # checker corners sit between pixels 8k-1 and 8k: every sample is within one pixel of one
    def off_corner(x):
        return np.abs((x + 0.5) - 8 * np.round((x + 0.5) / 8))

    assert np.maximum(off_corner(u), off_corner(v)).max() <= 1.0
    np.testing.assert_array_equal(sparse, sample_features(rgb, depth, 20, np.random.default_rng(3)))
    assert not np.array_equal(sparse, sample_features(rgb, depth, 20, np.random.default_rng(4)))


def test_features_valid_only_and_top_up_without_corners():
    depth = np.full((48, 64), 3.0, np.float32)
    depth[:, :32] = 0
    sparse = sample_features(_checker_rgb(), depth, 30, np.random.default_rng(0))
    assert np.count_nonzero(sparse) == 30 and not sparse[:, :32].any()
    flat = np.full((48, 64, 3), 0.5, np.float32)  # no corners at all: uniform fallback keeps the count
    sparse = sample_features(flat, depth, 40, np.random.default_rng(0))
    assert np.count_nonzero(sparse) == 40 and not sparse[:, :32].any()
    np.testing.assert_array_equal(sparse[sparse > 0], 3.0)


def test_features_bad_input():
    depth = np.ones((48, 64), np.float32)
    with pytest.raises(InputDataError, match="rgb"):
        sample_features(np.zeros((48, 63, 3), np.float32), depth, 10, np.random.default_rng(0))
    with pytest.raises(InputDataError, match="NaN"):
        sample_features(np.full((48, 64, 3), np.nan, np.float32), depth, 10, np.random.default_rng(0))
    with pytest.raises(InputDataError, match="no pixel with depth > 0"):
        sample_features(_checker_rgb(), np.zeros((48, 64), np.float32), 10, np.random.default_rng(0))
