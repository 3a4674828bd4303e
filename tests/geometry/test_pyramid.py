"""2x2 average pooling, pyramids and the "no sparse depth" mask pyramid against brute-force numpy."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from jaxdc.errors import InputDataError
from jaxdc.geometry import avg_pool2, empty_mask_pyramid, pyramid


def _block_mean(x: np.ndarray, size: int) -> np.ndarray:
    """Brute-force mean over size x size blocks (cropping the remainder), loops on purpose."""
    n, h, w, c = x.shape
    out = np.zeros((n, h // size, w // size, c))
    for i in range(h // size):
        for j in range(w // size):
            out[:, i, j] = x[:, i * size:(i + 1) * size, j * size:(j + 1) * size].mean(axis=(1, 2))
    return out


@pytest.mark.parametrize("shape", [(2, 6, 8, 3), (1, 7, 9, 1)])
def test_avg_pool2_is_block_mean(shape):
    x = np.random.default_rng(0).uniform(size=shape).astype(np.float32)
    np.testing.assert_allclose(avg_pool2(jnp.asarray(x)), _block_mean(x, 2), rtol=1e-6)


def test_pyramid_levels_are_nested_block_means():
    x = np.random.default_rng(1).uniform(size=(2, 16, 24, 3)).astype(np.float32)
    levels = pyramid(jnp.asarray(x), 4)
    assert [lv.shape for lv in levels] == [(2, 16, 24, 3), (2, 8, 12, 3), (2, 4, 6, 3), (2, 2, 3, 3)]
    np.testing.assert_array_equal(levels[0], x)
    for scale, level in zip((2, 4, 8), levels[1:]):
        np.testing.assert_allclose(level, _block_mean(x, scale), rtol=1e-5)


def test_empty_mask_is_one_only_where_whole_footprint_is_empty():
    rng = np.random.default_rng(2)
    sparse = np.zeros((2, 16, 16, 1), np.float32)
    flat = sparse.reshape(2, -1)
    for n in range(2):
        flat[n, rng.choice(256, 12, replace=False)] = rng.uniform(0.5, 3.0, 12)
    masks = empty_mask_pyramid(jnp.asarray(sparse), 4)
    for level, mask in enumerate(masks):
        size = 2**level
        has_depth = _block_mean((sparse > 0).astype(np.float64), size) > 0
        np.testing.assert_array_equal(mask, (~has_depth).astype(np.float32))
        assert mask.dtype == jnp.float32
    assert all(0 < float(m.mean()) < 1 for m in masks[:3])  # the draw leaves empty and non-empty blocks


def test_bad_levels_and_tiny_images_raise():
    with pytest.raises(InputDataError):
        pyramid(jnp.zeros((1, 4, 4, 1)), 0)
    with pytest.raises(InputDataError):
        empty_mask_pyramid(jnp.zeros((1, 4, 4, 1)), 0)
    with pytest.raises(InputDataError):
        avg_pool2(jnp.zeros((1, 1, 4, 1)))


def test_pyramids_compile_once(assert_compiles_once):
    rng = np.random.default_rng(3)
    args = [(jnp.asarray(rng.uniform(size=(1, 8, 8, 1)) * (rng.uniform(size=(1, 8, 8, 1)) > 0.8), jnp.float32),)
            for _ in range(2)]
    assert_compiles_once(lambda s: (pyramid(s, 3), empty_mask_pyramid(s, 3)), *args)
