"""Camera maths: pixel grid convention, back-projection vs K^-1, round trips, pose algebra, K scaling."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxdc.geometry import avg_pool2, backproject, invert_pose, pixel_grid, project, scale_intrinsics, transform

# Jitted: one compile per test is faster on the shared CI cores than op-by-op dispatch.
_backproject, _project, _transform = jax.jit(backproject), jax.jit(project), jax.jit(transform)
_invert_pose, _scale = jax.jit(invert_pose), jax.jit(scale_intrinsics)


def test_pixel_grid_centres_at_integers():
    grid = np.asarray(pixel_grid(3, 4))
    assert grid.shape == (3, 4, 2) and grid.dtype == np.float32
    np.testing.assert_array_equal(grid[2, 1], [1.0, 2.0])  # grid[v, u] = [u, v]
    np.testing.assert_array_equal(grid[..., 0], np.tile(np.arange(4), (3, 1)))


def test_backproject_matches_inverse_intrinsics(make_intrinsics):
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 5.0, (2, 5, 7, 1)).astype(np.float32)
    K = make_intrinsics(rng, 2, 5, 7)
    points = np.asarray(_backproject(jnp.asarray(depth), jnp.asarray(K)))
    v, u = np.mgrid[0:5, 0:7]
    rays = np.stack([u, v, np.ones_like(u)], axis=-1).astype(np.float64)  # homogeneous pixel centres
    expected = np.einsum("nij,hwj->nhwi", np.linalg.inv(K.astype(np.float64)), rays) * depth
    np.testing.assert_allclose(points, expected, rtol=1e-6, atol=1e-6)


def test_project_backproject_round_trip(make_intrinsics):
    rng = np.random.default_rng(1)
    depth = jnp.asarray(rng.uniform(0.3, 8.0, (2, 6, 8, 1)), jnp.float32)
    K = jnp.asarray(make_intrinsics(rng, 2, 6, 8))
    uv, z = _project(_backproject(depth, K), K)
    np.testing.assert_allclose(uv, np.broadcast_to(pixel_grid(6, 8), (2, 6, 8, 2)), atol=1e-4)
    np.testing.assert_allclose(z, depth, rtol=1e-6)


def test_project_arbitrary_leading_dims_and_behind_camera_stays_finite(make_intrinsics):
    K = jnp.asarray(make_intrinsics(np.random.default_rng(2), 1, 6, 8))
    points = jnp.asarray([[[[0.5, -0.2, 2.0], [0.1, 0.1, -1.0], [0.0, 0.0, 0.0]]]])  # (1, 1, 3, 3)
    uv, z = _project(points, K)
    assert uv.shape == (1, 1, 3, 2) and z.shape == (1, 1, 3, 1)
    np.testing.assert_allclose(uv[0, 0, 0], [K[0, 0, 0] * 0.25 + K[0, 0, 2], -K[0, 1, 1] * 0.1 + K[0, 1, 2]], rtol=1e-6)
    np.testing.assert_allclose(z[0, 0, :, 0], [2.0, -1.0, 0.0])
    assert np.isfinite(np.asarray(uv)).all()


def test_transform_composition_and_inverse(make_pose):
    rng = np.random.default_rng(3)
    T1 = np.stack([make_pose(rng, 0.5, 1.0) for _ in range(2)])
    T2 = np.stack([make_pose(rng, 0.5, 1.0) for _ in range(2)])
    points = jnp.asarray(rng.normal(size=(2, 4, 5, 3)), jnp.float32)
    T1j, T2j = jnp.asarray(T1, jnp.float32), jnp.asarray(T2, jnp.float32)
    composed = _transform(points, jnp.asarray(T2 @ T1, jnp.float32))
    np.testing.assert_allclose(_transform(_transform(points, T1j), T2j), composed, atol=1e-5)
    np.testing.assert_allclose(_transform(_transform(points, T1j), _invert_pose(T1j)), points, atol=1e-5)
    np.testing.assert_allclose(_invert_pose(T1j), np.linalg.inv(T1), atol=1e-6)
    expected = np.einsum("nij,nhwj->nhwi", T1[:, :3, :3], np.asarray(points)) + T1[:, None, None, :3, 3]
    np.testing.assert_allclose(_transform(points, T1j), expected, atol=1e-5)


def test_invert_pose_batched_leading_dims(make_pose):
    rng = np.random.default_rng(4)
    T = np.stack([[make_pose(rng, 1.0, 2.0) for _ in range(3)] for _ in range(2)])  # (2, 3, 4, 4)
    np.testing.assert_allclose(_invert_pose(jnp.asarray(T)) @ T, np.broadcast_to(np.eye(4), T.shape), atol=1e-5)


def test_scale_intrinsics_matches_average_pooling(make_intrinsics):
    # On a fronto-parallel plane X, Y are linear in (u, v), so the mean of a 2x2 block of points is the point of
    # the block's centre: back-projecting the pooled depth with the pooled K must give the pooled points.
    rng = np.random.default_rng(5)
    K = jnp.asarray(make_intrinsics(rng, 2, 8, 12))
    depth = jnp.full((2, 8, 12, 1), 2.5, jnp.float32)
    pooled_points = jax.jit(lambda d, k: avg_pool2(backproject(d, k)))(depth, K)
    points_of_pooled = jax.jit(lambda d, k: backproject(avg_pool2(d), scale_intrinsics(k, 0.5)))(depth, K)
    np.testing.assert_allclose(points_of_pooled, pooled_points, atol=1e-5)
    np.testing.assert_allclose(_scale(_scale(K, 0.5), 2.0), K, atol=1e-5)
    scaled = np.asarray(_scale(K, 0.25))
    np.testing.assert_allclose(scaled[:, 0, 2], (np.asarray(K)[:, 0, 2] + 0.5) * 0.25 - 0.5, rtol=1e-6)
    np.testing.assert_allclose(scaled[:, 1, 1], np.asarray(K)[:, 1, 1] * 0.25, rtol=1e-6)
    np.testing.assert_array_equal(scaled[:, 2], [[0, 0, 1]] * 2)


def test_camera_functions_compile_once(assert_compiles_once, make_intrinsics, make_pose):
    rng = np.random.default_rng(6)
    args = [(jnp.asarray(rng.uniform(1, 2, (1, 4, 6, 1)), jnp.float32), jnp.asarray(make_intrinsics(rng, 1, 4, 6)),
             jnp.asarray(make_pose(rng, 0.1, 0.1)[None], jnp.float32)) for _ in range(2)]
    assert_compiles_once(lambda d, K, T: project(transform(backproject(d, K), invert_pose(T)), K), *args)
    assert_compiles_once(lambda d, K, T: scale_intrinsics(K, 0.5), *args)
