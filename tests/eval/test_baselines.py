import numpy as np
import pytest

from jaxdc.errors import InputDataError
from jaxdc.eval.baselines import BASELINES, linear_fill, morphological_fill, nearest_fill


def _sparse_from(dense, rows, cols):
    sparse = np.zeros_like(dense)
    sparse[rows, cols] = dense[rows, cols]
    return sparse


def test_nearest_fill_takes_the_closest_sample():
    sparse = np.zeros((3, 5), np.float32)
    sparse[1, 0] = 1.0
    sparse[1, 4] = 3.0
    dense = nearest_fill(sparse)
    np.testing.assert_array_equal(dense[:, :2], 1.0)
    np.testing.assert_array_equal(dense[:, 3:], 3.0)


def test_linear_fill_is_exact_on_a_plane_inside_the_hull():
    v, u = np.mgrid[0:20, 0:24].astype(np.float32)
    plane = 2.0 + 0.05 * u + 0.03 * v
    rows = np.array([0, 0, 19, 19, 7, 12])
    cols = np.array([0, 23, 0, 23, 5, 17])
    dense = linear_fill(_sparse_from(plane, rows, cols)[..., None])
    np.testing.assert_allclose(dense, plane, rtol=1e-5)  # corners sampled: whole image inside the hull


def test_linear_fill_uses_nearest_outside_the_hull():
    sparse = np.zeros((10, 10), np.float32)
    sparse[4, 4], sparse[4, 6], sparse[6, 5] = 1.0, 2.0, 3.0
    dense = linear_fill(sparse)
    np.testing.assert_allclose(dense[0, 0], 1.0)  # corner: nearest sample is (4, 4)
    np.testing.assert_allclose(dense[4, 5], 1.5, rtol=1e-6)  # midway on the edge of the triangle


def test_morphological_fill_keeps_constant_depth_and_fills_everything():
    rng = np.random.default_rng(0)
    sparse = np.zeros((48, 64), np.float32)
    idx = rng.choice(sparse.size, 40, replace=False)
    sparse.ravel()[idx] = 2.5
    dense = morphological_fill(sparse)
    np.testing.assert_allclose(dense, 2.5, rtol=1e-5)  # every step preserves a constant map


def test_morphological_fill_prefers_the_near_surface_at_edges():
    # A near point (1 m) beside a far one (4 m): the inverted dilation grows the near surface,
    # so the pixel between them is near, not far and not an average.
    sparse = np.zeros((16, 16), np.float32)
    sparse[8, 6], sparse[8, 9] = 1.0, 4.0
    dense = morphological_fill(sparse)
    assert dense[8, 7] < 2.0, dense[8, 7]


def test_baselines_on_a_tilted_plane():
    # 150 samples of a plane (2 m to 3.7 m): a constant fill has RMSE 0.41 m. Measured: nearest
    # 0.042, morphological 0.036, linear 0.014 (exact but for the pixels outside the hull).
    v, u = np.mgrid[0:48, 0:64].astype(np.float32)
    gt = 2.0 + 0.02 * u + 0.01 * v
    rng = np.random.default_rng(1)
    idx = rng.choice(gt.size, 150, replace=False)
    sparse = _sparse_from(gt, *np.unravel_index(idx, gt.shape))
    rmse = {}
    for name, fill in BASELINES.items():
        dense = fill(sparse, np.zeros((48, 64, 3), np.float32))
        assert dense.shape == gt.shape and dense.dtype == np.float32
        rmse[name] = float(np.sqrt(np.mean((dense - gt) ** 2)))
    assert max(rmse.values()) < 0.06, rmse
    assert rmse["linear"] < 0.5 * rmse["nearest"], rmse


def test_empty_or_bad_sparse_raises():
    with pytest.raises(InputDataError, match="no valid"):
        nearest_fill(np.zeros((4, 4)))
    with pytest.raises(InputDataError, match="NaN"):
        linear_fill(np.full((4, 4), np.nan))
    with pytest.raises(InputDataError, match="shape"):
        morphological_fill(np.ones((2, 4, 4)))
