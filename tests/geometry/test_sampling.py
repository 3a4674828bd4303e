"""Bilinear sampling and inverse warping against PyTorch grid_sample, a rendered pair, and finite differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxdc.data.synth import render_sequence
from jaxdc.errors import InputDataError
from jaxdc.geometry import DEPTH_EPS, backproject, bilinear_sample, inverse_warp, project, transform

# Jitted once per shape: eager op-by-op dispatch is several times slower on the shared CI cores.
_sample = jax.jit(bilinear_sample)
_warp = jax.jit(inverse_warp)
_project_to_j = jax.jit(lambda depth, K, T: project(transform(backproject(depth, K), T), K))


def _torch_sample(torch, image: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Independent reference: grid_sample with pixel centres at integers (align_corners=True), zero padding."""
    _, h, w, _ = image.shape
    grid = np.stack([2 * uv[..., 0] / (w - 1) - 1, 2 * uv[..., 1] / (h - 1) - 1], axis=-1)
    out = torch.nn.functional.grid_sample(
        torch.from_numpy(image).permute(0, 3, 1, 2).double(), torch.from_numpy(grid).double(),
        mode="bilinear", padding_mode="zeros", align_corners=True)
    return out.permute(0, 2, 3, 1).numpy()


def _torch_warp(torch, image_j, depth_i, K, T_ij):
    """Independent reference warp in torch float64: K^-1 rays, homogeneous 4x4 motion, K projection, grid_sample."""
    n, h, w, _ = depth_i.shape
    v, u = torch.meshgrid(torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij")
    pixels = torch.stack([u, v, torch.ones_like(u)], dim=-1).reshape(1, -1, 3, 1)  # (1, HW, 3, 1)
    Kt = torch.from_numpy(K).double()[:, None]
    points = torch.linalg.inv(Kt) @ pixels * torch.from_numpy(depth_i).double().reshape(n, -1, 1, 1)
    homogeneous = torch.cat([points, torch.ones_like(points[:, :, :1])], dim=2)
    moved = (torch.from_numpy(T_ij).double()[:, None] @ homogeneous)[:, :, :3]
    pixels_j = Kt @ moved
    z = pixels_j[:, :, 2, 0]
    uv = (pixels_j[:, :, :2, 0] / z[..., None]).reshape(n, h, w, 2).numpy()
    valid = (z.reshape(n, h, w).numpy() > DEPTH_EPS) & (depth_i[..., 0] > 0)
    valid &= (uv[..., 0] >= 0) & (uv[..., 0] <= w - 1) & (uv[..., 1] >= 0) & (uv[..., 1] <= h - 1)
    return _torch_sample(torch, image_j.astype(np.float64), uv), valid[..., None]


def test_integer_coordinates_return_pixel_centres():
    image = np.random.default_rng(0).uniform(size=(1, 4, 5, 2)).astype(np.float32)
    uv = jnp.asarray([[[[3.0, 2.0], [0.0, 0.0], [4.0, 3.0], [4.0, 0.0]]]])
    values, valid = _sample(jnp.asarray(image), uv)
    np.testing.assert_array_equal(values[0, 0], image[0, [2, 0, 3, 0], [3, 0, 4, 4]])
    np.testing.assert_array_equal(valid, 1.0)


def test_bilinear_matches_torch_grid_sample(torch):
    rng = np.random.default_rng(1)
    image = rng.uniform(size=(2, 5, 7, 3)).astype(np.float32)
    uv = np.stack([rng.uniform(-1.5, 7.5, (2, 6, 9)), rng.uniform(-1.5, 5.5, (2, 6, 9))], axis=-1).astype(np.float32)
    uv[0, 0, :4] = [[0, 0], [6, 4], [6, 2.5], [3.25, 4]]  # exact borders are inside
    uv[0, 1, :3] = [[-1e-3, 2], [6.001, 2], [np.nan, 1]]  # just outside, and NaN
    values, valid = _sample(jnp.asarray(image), jnp.asarray(uv))
    inside = (uv[..., 0] >= 0) & (uv[..., 0] <= 6) & (uv[..., 1] >= 0) & (uv[..., 1] <= 4)
    np.testing.assert_array_equal(valid[..., 0], inside.astype(np.float32))
    assert inside.sum() > 30 and (~inside).sum() > 20
    expected = _torch_sample(torch, image, uv)
    assert np.abs(np.asarray(values)[inside] - expected[inside]).max() <= 1e-5
    np.testing.assert_array_equal(np.asarray(values)[~inside], 0.0)  # torch would blend in zero padding here


def test_bilinear_rejects_bad_shapes():
    with pytest.raises(InputDataError):
        bilinear_sample(jnp.zeros((1, 1, 5, 1)), jnp.zeros((1, 2, 2, 2)))
    with pytest.raises(InputDataError):
        bilinear_sample(jnp.zeros((1, 4, 5, 1)), jnp.zeros((1, 2, 2, 3)))


def test_inverse_warp_matches_torch_reference(torch, make_intrinsics, make_pose):
    rng = np.random.default_rng(2)
    n, h, w = 2, 6, 8
    image_j = rng.uniform(size=(n, h, w, 3)).astype(np.float32)
    depth_i = rng.uniform(1.0, 3.0, (n, h, w, 1)).astype(np.float32)
    depth_i[0, 1, 2] = 0.0  # no depth -> invalid
    K = make_intrinsics(rng, n, h, w)
    T_ij = np.stack([make_pose(rng, 0.05, 0.2) for _ in range(n)]).astype(np.float32)
    warped, valid = _warp(jnp.asarray(image_j), jnp.asarray(depth_i), jnp.asarray(K), jnp.asarray(T_ij))
    expected, expected_valid = _torch_warp(torch, image_j, depth_i, K, T_ij)
    np.testing.assert_array_equal(np.asarray(valid) > 0, expected_valid)
    inside = expected_valid[..., 0]
    assert 0.3 < inside.mean() < 1.0 and not inside[0, 1, 2]
    assert np.abs(np.asarray(warped)[inside] - expected[inside]).max() <= 1e-5
    np.testing.assert_array_equal(np.asarray(warped)[~inside], 0.0)


def test_points_behind_camera_j_are_invalid(make_intrinsics):
    K = jnp.asarray(make_intrinsics(np.random.default_rng(3), 1, 6, 8))
    T_ij = jnp.eye(4).at[2, 3].set(-2.5)[None]  # camera j 2.5 m in front: points at 2 m are behind it
    warped, valid = _warp(jnp.ones((1, 6, 8, 3)), jnp.full((1, 6, 8, 1), 2.0), K, T_ij)
    np.testing.assert_array_equal(valid, 0.0)
    np.testing.assert_array_equal(warped, 0.0)


def _photometric_error(seq, i: int, j: int, T_ij: np.ndarray) -> tuple[float, float]:
    """Mean |warp(rgb_j) - rgb_i| over pixels co-visible under the true geometry, and their fraction."""
    K = jnp.asarray(seq.K[None], jnp.float32)
    depth_i = jnp.asarray(seq.depth[i][None, ..., None])
    true_T = np.linalg.inv(seq.cam_to_world[j]) @ seq.cam_to_world[i]
    # Co-visible: valid under the true pose and not occluded in j (depth_j at the projection agrees with z_j).
    uv, z_j = _project_to_j(depth_i, K, jnp.asarray(true_T[None], jnp.float32))
    depth_j_at, in_j = _sample(jnp.asarray(seq.depth[j][None, ..., None]), uv)
    covisible = np.asarray((in_j > 0) & (z_j > 0) & (jnp.abs(depth_j_at - z_j) < 0.02 * z_j))[0, ..., 0]
    warped, valid = _warp(jnp.asarray(seq.rgb[j][None]), depth_i, K, jnp.asarray(T_ij[None], jnp.float32))
    covisible = covisible & (np.asarray(valid)[0, ..., 0] > 0)
    error = np.abs(np.asarray(warped)[0] - seq.rgb[i])[covisible].mean()
    return float(error), float(covisible.mean())


def test_warp_with_true_geometry_reproduces_frame_and_pose_error_hurts():
    # 96x128: at smaller sizes the renderer's near-pixel-scale texture makes resampling error dominate.
    seq = render_sequence(seed=3, frames=4, height=96, width=128)
    true_T = np.linalg.inv(seq.cam_to_world[3]) @ seq.cam_to_world[0]
    error, covisible = _photometric_error(seq, 0, 3, true_T)
    shifted = true_T.copy()
    shifted[0, 3] += 0.05  # 5 cm along x
    error_shifted, _ = _photometric_error(seq, 0, 3, shifted)
    identity_error, _ = _photometric_error(seq, 0, 3, np.eye(4))
    assert covisible > 0.5
    assert error < 0.035, error
    assert error_shifted > 2.0 * error, (error, error_shifted)
    assert identity_error > 2.0 * error, (error, identity_error)


def _kink_free_pixels(uv: np.ndarray, margin: float = 0.1) -> np.ndarray:
    """Pixels whose sample point is at least `margin` px from every grid line (where bilinear has kinks)."""
    fraction = uv - np.floor(uv)
    return ((fraction > margin) & (fraction < 1 - margin)).all(axis=-1)


def test_bilinear_gradients_match_finite_differences():
    with jax.enable_x64(True):
        rng = np.random.default_rng(4)
        image = jnp.asarray(rng.uniform(size=(1, 5, 6, 2)))
        uv = np.stack([rng.uniform(0, 5, (1, 3, 4)), rng.uniform(0, 4, (1, 3, 4))], axis=-1)
        uv = jnp.asarray(np.floor(uv) + rng.uniform(0.2, 0.8, uv.shape))  # away from the kinks
        check_grads(jax.jit(lambda im, c: bilinear_sample(im, c)[0]), (image, uv), order=1, eps=1e-4)


def test_warp_gradients_wrt_image_depth_and_pose(make_intrinsics, make_pose):
    with jax.enable_x64(True):
        rng = np.random.default_rng(5)
        n, h, w = 1, 6, 8
        image_j = jnp.asarray(rng.uniform(size=(n, h, w, 3)))
        depth_i = jnp.asarray(rng.uniform(1.5, 2.5, (n, h, w, 1)))
        K = jnp.asarray(make_intrinsics(rng, n, h, w), jnp.float64)
        T_ij = jnp.asarray(make_pose(rng, 0.03, 0.1)[None])
        uv, _ = _project_to_j(depth_i, K, T_ij)
        _, valid = _warp(image_j, depth_i, K, T_ij)
        # Only pixels whose sample is well inside and away from grid lines enter the checked output.
        keep = _kink_free_pixels(np.asarray(uv)) & (np.asarray(valid)[..., 0] > 0)
        keep = jnp.asarray(keep[..., None], jnp.float64)
        assert float(keep.mean()) > 0.2
        warp_kept = jax.jit(lambda im, d, T: inverse_warp(im, d, K, T)[0] * keep)
        check_grads(warp_kept, (image_j, depth_i, T_ij), order=1, eps=1e-5)


def test_invalid_samples_have_zero_gradient():
    image = jnp.ones((1, 4, 4, 1))
    uv = jnp.asarray([[[[1.5, 1.5], [5.0, 1.0], [jnp.nan, 1.0]]]])
    grad_uv = jax.jit(jax.grad(lambda c: bilinear_sample(image * 2.0, c)[0].sum()))(uv)
    assert np.isfinite(np.asarray(grad_uv)).all()
    np.testing.assert_array_equal(grad_uv[0, 0, 1:], 0.0)


def test_sampling_compiles_once(assert_compiles_once, make_intrinsics, make_pose):
    rng = np.random.default_rng(6)
    args = [(jnp.asarray(rng.uniform(size=(1, 4, 6, 3)), jnp.float32),
             jnp.asarray(rng.uniform(1, 2, (1, 4, 6, 1)), jnp.float32),
             jnp.asarray(make_intrinsics(rng, 1, 4, 6)),
             jnp.asarray(make_pose(rng, 0.1, 0.1)[None], jnp.float32)) for _ in range(2)]
    assert_compiles_once(inverse_warp, *args)
    uv_args = [(a[0], jnp.asarray(rng.uniform(0, 3, (1, 2, 3, 2)), jnp.float32)) for a in args]
    assert_compiles_once(bilinear_sample, *uv_args)
