"""Scaffold interpolation: exact at measurements, exact-ish on planes, bounded, per sample, better than nearest."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import ndimage

from jaxdc.errors import InputDataError
from jaxdc.model.scaffold import EMPTY_DEPTH, scaffold_depth

H, W = 40, 52
scaffold = jax.jit(scaffold_depth)


def _sample(depth: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    mask = np.random.default_rng(seed).random(depth.shape) < fraction
    return np.where(mask, depth, 0.0).astype(np.float32)


def _plane(tilt: float) -> np.ndarray:
    """Depth of a plane seen by a pinhole camera: inverse depth is linear in (u, v)."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float32)
    return 1.0 / (0.5 + tilt * (u / W) + 0.1 * (v / H))


def test_measured_pixels_exact_and_range_bounded():
    depth = _plane(0.3) + np.random.default_rng(0).uniform(0, 0.5, (H, W)).astype(np.float32)
    sparse = _sample(depth, 0.05, 1)[None, :, :, None]
    out = np.asarray(scaffold(jnp.asarray(sparse)))
    valid = sparse > 0
    np.testing.assert_array_equal(out[valid], sparse[valid])
    assert out.min() >= sparse[valid].min() - 1e-6 and out.max() <= sparse[valid].max() + 1e-6


def test_plane_is_reproduced():
    depth = _plane(0.4)
    sparse = _sample(depth, 0.03, 2)[None, :, :, None]
    out = np.asarray(scaffold(jnp.asarray(sparse)))[0, :, :, 0]
    # The first-order fit of inverse depth is exact on planes up to the slope ridge, which damps slopes where
    # only one or two points dominate the kernel (image borders); outside the measured depth range the result
    # is clamped (as linear interpolation would be). Measured: mean 0.14 %, max 1.7 % relative error.
    inside = (depth >= sparse[sparse > 0].min()) & (depth <= sparse.max())
    assert inside.mean() > 0.9
    relative = np.abs(out - depth)[inside] / depth[inside]
    assert relative.mean() < 3e-3 and relative.max() < 3e-2, (relative.mean(), relative.max())


def test_samples_are_independent_and_empty_sample_gets_default():
    depth = _plane(0.2)
    one = _sample(depth, 0.04, 3)
    batch = jnp.asarray(np.stack([one, np.zeros_like(one)])[..., None])
    out = np.asarray(scaffold(batch))
    np.testing.assert_allclose(out[1], EMPTY_DEPTH)
    np.testing.assert_allclose(out[0], np.asarray(scaffold(batch[:1]))[0], rtol=2e-4)


def test_beats_nearest_neighbour_on_planes_with_a_box():
    v, u = np.mgrid[0:H, 0:W]
    depth = np.where((abs(u - 26) < 10) & (abs(v - 20) < 8), 1.2, _plane(0.5)).astype(np.float32)
    errors = []
    for seed in range(3):
        sparse = _sample(depth, 0.04, 10 + seed)
        out = np.asarray(scaffold(jnp.asarray(sparse[None, :, :, None])))[0, :, :, 0]
        nearest_index = ndimage.distance_transform_edt(sparse == 0, return_distances=False, return_indices=True)
        nearest = sparse[tuple(nearest_index)]
        errors.append((np.abs(out - depth).mean(), np.abs(nearest - depth).mean()))
    ours, nearest = np.mean(errors, axis=0)
    assert ours < 0.8 * nearest, (ours, nearest)


def test_bad_shape():
    with pytest.raises(InputDataError, match="sparse"):
        scaffold_depth(jnp.zeros((1, H, W)))
