"""Loss terms (Eqs. 9-12): values by hand, invariances, pose validity and the ablation switch."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxdc.data.synth import render_sequence
from jaxdc.geometry.camera import scale_intrinsics
from jaxdc.geometry.pyramid import pyramid
from jaxdc.geometry.sampling import inverse_warp
from jaxdc.losses import LossConfig, photometric_loss, smoothness_loss, sparse_mse, ssim_dissimilarity, total_loss

H, W = 32, 32
SMALL = LossConfig(photometric_scales=2)  # two scales keep the compiled loss graphs small (test time)


def _K(batch: int, f: float = 30.0) -> np.ndarray:
    K = np.array([[f, 0.0, (W - 1) / 2], [0.0, f, (H - 1) / 2], [0.0, 0.0, 1.0]], np.float32)
    return np.repeat(K[None], batch, axis=0)


def _random_batch(seed: int = 0, batch: int = 2, adjacent: int = 2) -> dict:
    rng = np.random.default_rng(seed)
    sparse = np.where(rng.random((batch, H, W, 1)) < 0.05, rng.uniform(1.0, 3.0, (batch, H, W, 1)), 0.0)
    pose = np.tile(np.eye(4, dtype=np.float32), (batch, adjacent, 1, 1))
    pose[:, :, 0, 3] = 0.05  # a small sideways motion
    return {
        "rgb": rng.random((batch, H, W, 3)).astype(np.float32),
        "rgb_adj": rng.random((batch, adjacent, H, W, 3)).astype(np.float32),
        "sparse": sparse.astype(np.float32),
        "K": _K(batch),
        "pose": pose,
        "pose_valid": np.ones((batch, adjacent), np.float32),
    }


# Jitted once per (shapes, config): eager dispatch of the warps would dominate the test time.
_photometric_jit = jax.jit(photometric_loss, static_argnames="config")
_total_jit = jax.jit(total_loss, static_argnames="config")


def _photometric(depth, batch, config=LossConfig()):
    return _photometric_jit(depth, batch["rgb"], batch["rgb_adj"], batch["sparse"], batch["K"], batch["pose"],
                            batch["pose_valid"], config=config)


def test_sparse_mse_by_hand_and_images_without_points():
    depth = np.full((2, 4, 4, 1), 2.0, np.float32)
    sparse = np.zeros_like(depth)
    sparse[0, 0, 0, 0], sparse[0, 1, 2, 0], sparse[0, 3, 3, 0] = 1.0, 2.5, 4.0  # errors 1, 0.5, 2
    expected_image0 = (1.0 + 0.25 + 4.0) / 3
    # Image 1 has no sparse pixel: it is left out of the batch mean, not counted as 0.
    np.testing.assert_allclose(sparse_mse(depth, sparse), expected_image0, rtol=1e-6)
    sparse[1, 2, 2, 0] = 3.0  # error 1 on the only point of image 1
    np.testing.assert_allclose(sparse_mse(depth, sparse), (expected_image0 + 1.0) / 2, rtol=1e-6)
    empty = sparse_mse(depth, np.zeros_like(depth))
    grad = jax.grad(lambda d: sparse_mse(d, jnp.zeros_like(d)))(jnp.asarray(depth))
    assert float(empty) == 0.0 and np.all(np.asarray(grad) == 0.0)


def test_smoothness_zero_on_plane_and_ramp_and_by_hand():
    v, u = np.meshgrid(np.arange(H, dtype=np.float32), np.arange(W, dtype=np.float32), indexing="ij")
    plane = np.full((1, H, W, 1), 2.5, np.float32)
    ramp = (1.0 + 0.03 * u + 0.02 * v)[None, ..., None].astype(np.float32)
    np.testing.assert_allclose(smoothness_loss(plane), 0.0, atol=1e-7)
    np.testing.assert_allclose(smoothness_loss(ramp), 0.0, atol=1e-6)
    spike = np.zeros((1, 3, 3, 1), np.float32)
    spike[0, 1, 1, 0] = 1.0  # the one interior pixel: |2 - 0 - 0| + |2 - 0 - 0| = 4
    np.testing.assert_allclose(smoothness_loss(spike), 4.0, rtol=1e-6)
    np.testing.assert_allclose(smoothness_loss(0.5 * u[None, ..., None] ** 2), 1.0, rtol=1e-6)  # d'' = 1


def test_edge_aware_smoothness_by_hand_and_only_at_image_edges():
    """A vertical depth step of 1 m between columns 3 and 4 costs 2 per row at the two pixels beside it
    (|2 d_c - d_l - d_r| = 1 each, rows 1..6 interior). With an image edge at the same place (a colour
    jump of 0.6 on every channel) each of those terms is weighted by exp(-alpha * 0.6 / 2); an image edge
    elsewhere leaves the step's cost as it is (the control), and alpha = 0 is the paper's plain term."""
    depth = np.ones((1, 8, 8, 1), np.float32)
    depth[:, :, 4:] = 2.0
    aligned, elsewhere = np.zeros((1, 8, 8, 3), np.float32), np.zeros((1, 8, 8, 3), np.float32)
    aligned[:, :, 4:], elsewhere[:, 4:, :] = 0.6, 0.6  # the image edge at the depth step / across it
    plain = 2.0 * 6 / 36  # 6 interior rows x 2 terms of 1, mean over the 6 x 6 interior pixels
    alpha = 5.0
    smooth_jit = jax.jit(smoothness_loss, static_argnames="edge_aware")
    for fn in (smoothness_loss, smooth_jit):
        np.testing.assert_allclose(fn(depth, aligned, edge_aware=0.0), plain, rtol=1e-6)
        np.testing.assert_allclose(fn(depth, aligned, edge_aware=alpha), plain * np.exp(-alpha * 0.3), rtol=1e-6)
        np.testing.assert_allclose(fn(depth, elsewhere, edge_aware=alpha), plain, rtol=1e-6)
    total = total_loss({"d0": jnp.asarray(depth), "depths": jnp.asarray(depth)[None]},
                       {"rgb": aligned, "sparse": np.zeros_like(depth), "pose_valid": np.ones((1, 1), np.float32)},
                       dataclasses.replace(SMALL, geometry_consistency=False, smoothness_edge_aware=alpha))[1]
    np.testing.assert_allclose(total["smoothness"], plain * np.exp(-alpha * 0.3), rtol=1e-6)


def test_robust_smoothness_by_hand_and_it_prefers_a_sharp_step_to_a_blurred_one():
    """tau log(1 + |s| / tau) per second difference: the 1 m step of the edge-aware test costs tau log(1 + 1 / tau) at
    each of its two terms per row. It is the plain term where |s| << tau (a gentle curve, and a huge tau), and it
    reverses the plain term's preference: the plain term charges the step 5x its Gaussian blur (sigma 2 px), the
    robust one charges the blur more (the blurred step: the cumulative sum of a sampled Gaussian)."""
    tau = 0.01
    depth = np.ones((1, 8, 8, 1), np.float32)
    depth[:, :, 4:] = 2.0
    smooth_jit = jax.jit(smoothness_loss, static_argnames=("edge_aware", "robust"))
    for fn in (smoothness_loss, smooth_jit):
        np.testing.assert_allclose(fn(depth, robust=tau), 2.0 * 6 * tau * np.log1p(1.0 / tau) / 36, rtol=1e-6)
        np.testing.assert_allclose(fn(depth, robust=1e4), fn(depth), rtol=1e-4)
    u = np.arange(32, dtype=np.float32)
    curve = (1e-4 * (u - 16.0) ** 2)[None, None, :, None] * np.ones((1, 6, 1, 1), np.float32)  # |s| = 2e-4 << tau
    np.testing.assert_allclose(smoothness_loss(curve, robust=tau), smoothness_loss(curve), rtol=2e-2)
    gauss = np.exp(-0.5 * ((u - 15.5) / 2.0) ** 2)
    blurred_step = 1.0 + np.cumsum(gauss) / gauss.sum()  # 1 m -> 2 m over ~8 columns around 15.5
    sharp_step = np.where(u < 16, 1.0, 2.0)
    sharp, blur = (np.broadcast_to(row[None, None, :, None], (1, 16, 32, 1)).astype(np.float32)
                   for row in (sharp_step, blurred_step))
    assert float(smoothness_loss(sharp)) > 4 * float(smoothness_loss(blur))  # the plain term: the control
    assert float(smoothness_loss(sharp, robust=tau)) < 0.7 * float(smoothness_loss(blur, robust=tau))
    total = total_loss({"d0": jnp.asarray(depth), "depths": jnp.asarray(depth)[None]},
                       {"rgb": np.zeros((1, 8, 8, 3), np.float32), "sparse": np.zeros_like(depth),
                        "pose_valid": np.ones((1, 1), np.float32)},
                       dataclasses.replace(SMALL, geometry_consistency=False, smoothness_robust=tau))[1]
    np.testing.assert_allclose(total["smoothness"], smoothness_loss(depth, robust=tau), rtol=1e-6)
    assert LossConfig(smoothness_robust=-0.01).problems() and not LossConfig(smoothness_robust=tau).problems()


def test_photometric_by_hand_with_identity_pose():
    """Identity pose: the warp samples rgb_j at (nearly) integer pixels, so each scale is a masked mean of
    |rgb_j - rgb_i| over the pixels whose footprint has no sparse depth and whose warp is valid."""
    batch = _random_batch(batch=1, adjacent=1)
    batch["pose"][:] = np.eye(4, dtype=np.float32)
    depth = np.full((1, H, W, 1), 2.0, np.float32)

    def pool(x, times):
        for _ in range(times):
            x = x.reshape(x.shape[0], x.shape[1] // 2, 2, x.shape[2] // 2, 2, x.shape[3]).mean(axis=(2, 4))
        return x

    expected = 0.0
    for level in range(2):
        rgb_i, rgb_j = pool(batch["rgb"], level), pool(batch["rgb_adj"][:, 0], level)
        empty = pool((batch["sparse"] <= 0).astype(np.float32), level) == 1.0  # whole footprint empty
        # The round trip back-project/project may put border pixels a rounding error outside the image.
        _, valid = inverse_warp(rgb_j, pool(depth, level), scale_intrinsics(batch["K"], 0.5 ** level),
                                batch["pose"][:, 0])
        used = np.broadcast_to(empty & (np.asarray(valid) > 0), rgb_i.shape)
        expected += np.abs(rgb_j - rgb_i)[used].mean() * 255.0 / 2 ** level
        np.testing.assert_allclose(_photometric(depth, batch, LossConfig(photometric_scales=level + 1)),
                                   expected, rtol=1e-5)


def test_photometric_exactly_zero_for_invalid_poses():
    batch = _random_batch()
    depth = jnp.full((2, H, W, 1), 2.0)
    batch["pose_valid"][:] = 0.0
    loss, grad = jax.jit(jax.value_and_grad(lambda d: _photometric(d, batch, SMALL)))(depth)
    assert float(loss) == 0.0 and np.all(np.asarray(grad) == 0.0)
    # Sample 0 invalid, sample 1 valid: the batch loss is that of sample 1 alone.
    batch["pose_valid"][1] = 1.0
    alone = {k: v[1:] for k, v in batch.items()}
    np.testing.assert_allclose(_photometric(depth, batch, SMALL), _photometric(depth[1:], alone, SMALL), rtol=1e-6)
    assert float(_photometric(depth, batch, SMALL)) > 1.0


def _plane_pair(height: int, width: int):
    """Analytic scene: the tilted plane Z = 2 + 0.3 X with a smooth colour texture on it, seen by camera i
    at the origin and camera j moved and turned slightly. Returns (rgb_i, rgb_j, depth_i, K, T_ij)."""
    f = 30.0
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]], np.float64)
    angle = np.deg2rad(2.0)
    cam_j = np.eye(4)
    cam_j[:3, :3] = [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
    cam_j[:3, 3] = [0.08, 0.03, 0.05]

    def render(cam_to_world):
        v, u = np.meshgrid(np.arange(height), np.arange(width), indexing="ij")
        rays = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T @ cam_to_world[:3, :3].T
        origin = cam_to_world[:3, 3]
        # (origin + t ray) on Z - 0.3 X = 2.
        t = (2.0 - origin[2] + 0.3 * origin[0]) / (rays[..., 2] - 0.3 * rays[..., 0])
        points = origin + t[..., None] * rays
        x, y = points[..., 0], points[..., 1]
        rgb = np.stack([0.5 + 0.4 * np.sin(3 * x + 1), 0.5 + 0.4 * np.cos(4 * y), 0.5 + 0.3 * np.sin(2 * x + 3 * y)],
                       -1)
        return rgb.astype(np.float32), (t * rays[..., 2]).astype(np.float32)  # z: depth for camera i

    rgb_i, depth_i = render(np.eye(4))
    rgb_j, _ = render(cam_j)
    T_ij = np.linalg.inv(cam_j)  # camera i is the world frame
    return rgb_i, rgb_j, depth_i[..., None], K.astype(np.float32), T_ij.astype(np.float32)


def _pair_loss(rgb_i, rgb_j, depth, K, T_ij, config=LossConfig()):
    return float(_photometric_jit(jnp.asarray(depth)[None], rgb_i[None], rgb_j[None, None],
                                  jnp.zeros((1,) + depth.shape), K[None], T_ij[None, None], jnp.ones((1, 1)),
                                  config=config))


def test_photometric_near_zero_for_exact_depth_and_pose_on_analytic_plane():
    rgb_i, rgb_j, depth, K, T_ij = _plane_pair(H, W)
    full_resolution = LossConfig(photometric_scales=1)
    exact = _pair_loss(rgb_i, rgb_j, depth, K, T_ij, full_resolution)
    assert exact < 0.5, exact  # intensity units (0-255): only bilinear interpolation error remains
    assert _pair_loss(rgb_i, rgb_j, depth * 1.3, K, T_ij, full_resolution) > 5 * exact
    assert _pair_loss(rgb_i, rgb_j, depth, K, np.eye(4, dtype=np.float32), full_resolution) > 20 * exact
    # The coarse scales alias the texture (4 pixels per period at 1/8): a floor, still well below wrong depth.
    assert _pair_loss(rgb_i, rgb_j, depth, K, T_ij) < 0.5 * _pair_loss(rgb_i, rgb_j, depth * 1.3, K, T_ij)


def test_photometric_lowest_for_true_depth_and_pose_on_rendered_sequence():
    """render_sequence frames 0 and 5 (2x supersampled, then pooled to 32x32 so textures are not aliased):
    occlusions and out-of-view borders leave a floor, but the true depth and pose beat wrong ones."""
    seq = render_sequence(0, frames=6, height=2 * H, width=2 * W)
    rgb = np.asarray(pyramid(jnp.asarray(seq.rgb), 2)[-1])
    depth = np.asarray(pyramid(jnp.asarray(seq.depth[..., None]), 2)[-1])
    K = np.asarray(scale_intrinsics(jnp.asarray(seq.K, jnp.float32), 0.5))
    T_05 = (np.linalg.inv(seq.cam_to_world[5]) @ seq.cam_to_world[0]).astype(np.float32)
    exact = _pair_loss(rgb[0], rgb[5], depth[0], K, T_05)
    assert exact < 0.7 * _pair_loss(rgb[0], rgb[5], depth[0] * 1.5, K, T_05)
    assert exact < 0.7 * _pair_loss(rgb[0], rgb[5], depth[0] * 0.7, K, T_05)
    assert exact < 0.3 * _pair_loss(rgb[0], rgb[5], depth[0], K, np.eye(4, dtype=np.float32))


def _outputs(batch_size: int = 2, steps: int = 2, seed: int = 1) -> dict:
    rng = np.random.default_rng(seed)
    depths = rng.uniform(1.5, 2.5, (steps, batch_size, H, W, 1)).astype(np.float32)
    return {"d0": rng.uniform(1.5, 2.5, (batch_size, H, W, 1)).astype(np.float32), "depths": depths}


def _eq12(depth, batch, config):
    gamma_1 = config.gamma_photometric if config.geometry_consistency else 0.0
    return (sparse_mse(depth, batch["sparse"]) + gamma_1 * _photometric(depth, batch, config)
            + config.gamma_smoothness * smoothness_loss(depth))


def test_total_loss_is_step_weighted_mean_of_eq12():
    batch, outputs = _random_batch(), _outputs()
    config = dataclasses.replace(SMALL, step_weights=(1.0, 3.0), d0_weight=0.0)
    loss, metrics = _total_jit(outputs, batch, config=config)
    per_step = [_eq12(outputs["depths"][t], batch, config) for t in range(2)]
    np.testing.assert_allclose(loss, (per_step[0] + 3 * per_step[1]) / 4, rtol=1e-5)
    np.testing.assert_allclose(metrics["loss"], loss, rtol=0)
    np.testing.assert_allclose(metrics["pose_valid_fraction"], 1.0)
    assert 0.0 < float(metrics["photometric_coverage"]) <= 1.0
    with_d0 = dataclasses.replace(config, d0_weight=2.0)
    expected = (2 * _eq12(outputs["d0"], batch, config) + per_step[0] + 3 * per_step[1]) / 6
    np.testing.assert_allclose(_total_jit(outputs, batch, config=with_d0)[0], expected, rtol=1e-5)


def test_geometry_consistency_switch_removes_the_photometric_term():
    batch, outputs = _random_batch(), _outputs()
    on = SMALL
    off = dataclasses.replace(on, geometry_consistency=False)
    loss_on, metrics_on = _total_jit(outputs, batch, config=on)
    loss_off, metrics_off = _total_jit(outputs, batch, config=off)
    assert float(metrics_off["photometric"]) == 0.0 and float(metrics_on["photometric"]) > 1.0
    np.testing.assert_allclose(loss_off, metrics_off["sparse_mse"] + 0.1 * metrics_off["smoothness"], rtol=1e-6)
    np.testing.assert_allclose(loss_on - loss_off, 0.1 * metrics_on["photometric"], rtol=1e-5)
    # Without the term, photometric inputs do not matter at all.
    batch["rgb_adj"] = batch["rgb_adj"][..., ::-1].copy()
    np.testing.assert_allclose(_total_jit(outputs, batch, config=off)[0], loss_off, rtol=0)


def test_total_loss_valid_pose_fraction_and_gradient_finite_without_valid_pose():
    batch, outputs = _random_batch(), _outputs()
    batch["pose_valid"][:] = [[1.0, 0.0], [0.0, 0.0]]
    _, metrics = _total_jit(outputs, batch, config=SMALL)
    np.testing.assert_allclose(metrics["pose_valid_fraction"], 0.25)
    batch["pose_valid"][:] = 0.0
    grad = jax.jit(jax.grad(lambda d: total_loss({"d0": outputs["d0"], "depths": d}, batch, SMALL)[0]))(
        jnp.asarray(outputs["depths"]))
    assert np.all(np.isfinite(np.asarray(grad)))


def test_every_loss_term_is_the_same_jitted_and_eager():
    """The train step runs the losses under jit, the by-hand tests above partly eagerly: both must agree.
    Tolerance 1e-5 relative: XLA may fuse and reorder float32 sums under jit (~1e-7 relative per term);
    a wrong term differs by O(1). Smallest shapes (one image, one adjacent frame, one scale, one step):
    eager dispatch compiles every primitive on its own, seconds for the warp."""
    batch, outputs = _random_batch(seed=2, batch=1, adjacent=1), _outputs(batch_size=1, steps=1, seed=3)
    config = dataclasses.replace(SMALL, photometric_scales=1, d0_weight=0.0)
    depth = outputs["depths"][-1]
    photometric_args = (depth, batch["rgb"], batch["rgb_adj"], batch["sparse"], batch["K"], batch["pose"],
                        batch["pose_valid"])
    eager = {"sparse_mse": sparse_mse(depth, batch["sparse"]), "smoothness": smoothness_loss(depth),
             "photometric": photometric_loss(*photometric_args, config=config)}
    jitted = {"sparse_mse": jax.jit(sparse_mse)(depth, batch["sparse"]), "smoothness": jax.jit(smoothness_loss)(depth),
              "photometric": _photometric_jit(*photometric_args, config=config)}
    for name, value in eager.items():
        assert np.isfinite(value) and float(value) > 0, name
        np.testing.assert_allclose(jitted[name], value, rtol=1e-5, err_msg=name)
    # the jitted total (vmapped over the steps) is Eq. 12 of the eager terms
    loss, metrics = _total_jit(outputs, batch, config=config)
    for name, value in eager.items():
        np.testing.assert_allclose(metrics[name], value, rtol=1e-5, err_msg=name)
    eq12 = eager["sparse_mse"] + 0.1 * eager["photometric"] + 0.1 * eager["smoothness"]
    np.testing.assert_allclose(loss, eq12, rtol=1e-5)
    # every term is far from the others, so a swapped or missing term would fail these comparisons
    values = sorted(float(v) for v in eager.values())
    assert all(b > 1.5 * a for a, b in zip(values, values[1:])), values


def test_gt_ceiling_is_the_mse_on_every_valid_ground_truth_pixel():
    batch, outputs = _random_batch(), _outputs()
    rng = np.random.default_rng(5)
    gt = rng.uniform(1.0, 3.0, (2, H, W, 1)).astype(np.float32)
    gt[:, :4] = 0.0  # no ground truth in the top rows: not scored
    batch["gt"] = gt
    config = dataclasses.replace(SMALL, supervision="gt_ceiling", step_weights=(1.0, 3.0), d0_weight=2.0)
    loss, metrics = _total_jit(outputs, batch, config=config)

    def by_hand(depth):  # per image the mean over gt > 0, then the mean over images
        depth = np.asarray(depth, np.float64)
        return np.mean([np.mean((depth[n] - gt[n])[gt[n] > 0] ** 2) for n in range(2)])

    expected = (2 * by_hand(outputs["d0"]) + by_hand(outputs["depths"][0]) + 3 * by_hand(outputs["depths"][1])) / 6
    np.testing.assert_allclose(loss, expected, rtol=1e-5)
    np.testing.assert_allclose(metrics["gt_ceiling_mse"], expected, rtol=1e-5)
    assert float(metrics["photometric"]) == 0.0
    # No photometric or smoothness term: neither the adjacent frames nor the sparse points matter.
    batch["rgb_adj"] = batch["rgb_adj"][..., ::-1].copy()
    batch["sparse"] = np.zeros_like(batch["sparse"])
    np.testing.assert_allclose(_total_jit(outputs, batch, config=config)[0], loss, rtol=0)
    # Negative control: the self-supervised loss of the same outputs is another number.
    self_loss, self_metrics = _total_jit(outputs, batch, config=dataclasses.replace(config, supervision="self"))
    assert abs(float(self_loss) - expected) > 1e-3 * expected and "gt_ceiling_mse" not in self_metrics


MIN = dataclasses.replace(SMALL, photometric_reduction="min")


def test_min_reduction_by_hand_with_identity_pose_and_same_as_mean_for_one_frame():
    """Identity pose, one scale: each used pixel's loss is the smaller channel-mean |rgb_j - rgb_i| of the
    two frames, averaged over the used pixels. With one adjacent frame (or two copies of one) min = mean."""
    batch = _random_batch(batch=1, adjacent=2)
    batch["pose"][:] = np.eye(4, dtype=np.float32)
    depth = np.full((1, H, W, 1), 2.0, np.float32)
    one_scale = dataclasses.replace(MIN, photometric_scales=1)
    error = np.abs(batch["rgb_adj"][0] - batch["rgb"][0]).mean(axis=-1) * 255.0  # (J,H,W)
    _, valid = inverse_warp(batch["rgb_adj"][:, 0], depth, batch["K"], batch["pose"][:, 0])
    used = (batch["sparse"][0, ..., 0] <= 0) & (np.asarray(valid)[0, ..., 0] > 0)
    expected = error.min(axis=0)[used].mean()
    np.testing.assert_allclose(_photometric(depth, batch, one_scale), expected, rtol=1e-5)
    assert expected < 0.8 * error.mean(axis=0)[used].mean()  # the mean of the two frames is clearly larger
    single = {**batch, "rgb_adj": batch["rgb_adj"][:, :1], "pose": batch["pose"][:, :1],
              "pose_valid": batch["pose_valid"][:, :1]}
    twice = {**single, "rgb_adj": np.repeat(single["rgb_adj"], 2, axis=1), "pose": np.repeat(single["pose"], 2, 1),
             "pose_valid": np.repeat(single["pose_valid"], 2, axis=1)}
    for case in (single, twice):
        np.testing.assert_allclose(_photometric(depth, case, MIN), _photometric(depth, case, SMALL), rtol=1e-6)


def test_min_reduction_ignores_an_occluder_that_one_frame_sees_and_still_rejects_wrong_depth():
    """The analytic plane seen by two adjacent frames, each with a different half hidden by a black occluder:
    the per-pixel minimum takes every pixel from a frame that sees it (loss as low as the clean pair's),
    the mean charges the occluder; a wrong depth is still clearly worse under the minimum."""
    rgb_i, rgb_j, depth, K, T_ij = _plane_pair(H, W)
    left, right = rgb_j.copy(), rgb_j.copy()
    left[:, : W // 2 - 2], right[:, W // 2 + 2 :] = 0.0, 0.0  # both see the middle: bilinear samples there
    full_resolution = LossConfig(photometric_scales=1)

    def loss(d, config):
        return float(_photometric_jit(jnp.asarray(d)[None], rgb_i[None], np.stack([left, right])[None],
                                      jnp.zeros((1,) + d.shape), K[None], np.stack([T_ij, T_ij])[None],
                                      jnp.ones((1, 2)), config=config))

    clean = _pair_loss(rgb_i, rgb_j, depth, K, T_ij, full_resolution)
    occluded_min = loss(depth, dataclasses.replace(full_resolution, photometric_reduction="min"))
    assert occluded_min < clean + 0.05, (occluded_min, clean)
    assert loss(depth, full_resolution) > 50 * occluded_min
    wrong = loss(depth * 1.3, dataclasses.replace(full_resolution, photometric_reduction="min"))
    assert wrong > 5 * occluded_min, (wrong, occluded_min)


def test_min_reduction_pose_validity_and_finite_gradient():
    """An invalid pair takes no part in a pixel's minimum; a sample without a valid pose, none in the batch's
    loss; no valid pose at all gives exactly zero, with a zero and finite gradient."""
    batch = _random_batch()
    depth = jnp.full((2, H, W, 1), 2.0)
    batch["pose_valid"][:] = [[1.0, 0.0], [0.0, 0.0]]
    first_frame_alone = {k: v[:1] for k, v in batch.items()}
    for key in ("rgb_adj", "pose", "pose_valid"):
        first_frame_alone[key] = first_frame_alone[key][:, :1]
    np.testing.assert_allclose(_photometric(depth, batch, MIN), _photometric(depth[:1], first_frame_alone, MIN),
                               rtol=1e-6)
    batch["pose_valid"][:] = 0.0
    loss, grad = jax.jit(jax.value_and_grad(lambda d: _photometric(d, batch, MIN)))(depth)
    assert float(loss) == 0.0 and np.all(np.asarray(grad) == 0.0)
    batch["pose_valid"][:] = 1.0
    batch["pose"][:, 1, 0, 3] = 3.0  # frame 1 moved so far that most of its warp leaves the image
    grad = jax.jit(jax.grad(lambda d: _photometric(d, batch, MIN)))(depth)
    assert np.all(np.isfinite(np.asarray(grad))) and np.any(np.asarray(grad) != 0.0)


def test_ssim_dissimilarity_by_hand_jitted_and_eager():
    """Each pixel's 3x3 window (edges reflected) by hand in numpy: SSIM from the window's means, variances and
    covariance. Tolerance 1e-5 absolute: float32 sums of nine values; windows one pixel off differ by up to 0.75,
    zero padding instead of reflected edges by up to 0.6."""
    rng = np.random.default_rng(4)
    x, y = rng.random((1, 5, 6, 2)).astype(np.float32), rng.random((1, 5, 6, 2)).astype(np.float32)
    px, py = (np.pad(a, ((0, 0), (1, 1), (1, 1), (0, 0)), mode="reflect").astype(np.float64) for a in (x, y))
    expected = np.zeros(x.shape)
    for r in range(5):
        for c in range(6):
            wx, wy = px[0, r:r + 3, c:c + 3].reshape(9, 2), py[0, r:r + 3, c:c + 3].reshape(9, 2)
            mx, my = wx.mean(0), wy.mean(0)
            vx, vy = (wx ** 2).mean(0) - mx ** 2, (wy ** 2).mean(0) - my ** 2
            cov = (wx * wy).mean(0) - mx * my
            ssim = (2 * mx * my + 1e-4) * (2 * cov + 9e-4) / ((mx ** 2 + my ** 2 + 1e-4) * (vx + vy + 9e-4))
            expected[0, r, c] = (1 - ssim) / 2
    for fn in (ssim_dissimilarity, jax.jit(ssim_dissimilarity)):
        np.testing.assert_allclose(fn(x, y), expected, atol=1e-5)
        np.testing.assert_allclose(fn(x, x), 0.0, atol=1e-6)  # an image is its own perfect match
    assert float(jnp.mean(ssim_dissimilarity(x, np.roll(x, 1, axis=2)))) > 0.1  # a shifted copy is not


def test_ssim_error_near_zero_for_exact_depth_and_pose_on_analytic_plane():
    """The photometric error with SSIM (a = 0.85) keeps what the plain L1 test proves: exact depth and pose leave
    only interpolation error, a wrong depth or an identity pose clearly more (measured: 0.05, 15x and 380x that).
    Only pixels whose whole 3x3 window has a valid warp count: without that rule the exact depth scores 8.3."""
    rgb_i, rgb_j, depth, K, T_ij = _plane_pair(H, W)
    config = LossConfig(photometric_scales=1, photometric_ssim=0.85)
    exact = _pair_loss(rgb_i, rgb_j, depth, K, T_ij, config)
    assert exact < 0.5, exact
    assert _pair_loss(rgb_i, rgb_j, depth * 1.3, K, T_ij, config) > 5 * exact
    assert _pair_loss(rgb_i, rgb_j, depth, K, np.eye(4, dtype=np.float32), config) > 20 * exact
    plain = _pair_loss(rgb_i, rgb_j, depth * 1.3, K, T_ij, LossConfig(photometric_scales=1))
    assert abs(_pair_loss(rgb_i, rgb_j, depth * 1.3, K, T_ij, config) - plain) > 0.05 * plain  # SSIM is in it
