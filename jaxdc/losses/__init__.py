"""Self-supervised loss terms (paper Eqs. 9-12): sparse MSE, multi-scale photometric, smoothness.

All functions are pure and jit-able with static shapes. Depth is (N,H,W,1) in metres (0 = no value),
images (N,H,W,3) RGB in [0,1], K (N,3,3), T_ij (N,J,4,4) maps camera-i to camera-j coordinates.

Normalisations (every term is a mean, so its size does not depend on the image or batch size):
- sparse MSE: per image, the mean squared error over its pixels with sparse > 0 (m^2); then the mean
  over the images that have at least one such pixel (0 when none has).
- photometric: for every (sample, adjacent frame, scale) the L1 colour difference times
  `intensity_scale` (with `photometric_ssim` = a > 0, not the paper's: (1 - a) L1 + a (1 - SSIM) / 2,
  `photometric_error`), averaged over the used pixels and the 3 channels (used = sparse footprint empty
  and warp valid); the scales are summed with weight 1/2^s (s = 0 is full resolution); the pairs are
  averaged with weight pose_valid over the whole batch, so a pair with an invalid pose contributes
  exactly zero and a batch without any valid pose gives exactly zero. With `photometric_reduction =
  "min"` (not the paper's) each pixel instead takes the smallest error (`photometric_error`) over the
  adjacent frames whose pose and warp are valid there, the mean is over the pixels with at least one such frame, and the
  samples are averaged over those with at least one valid pose; with one adjacent frame both are the same.
- smoothness: the mean over interior pixels (and images) of the two second differences (metres).

Supervised ceiling (`supervision = "gt_ceiling"`, a DIAGNOSTIC, never the method): each depth's loss is
the masked MSE against the dense ground truth on every pixel with gt > 0 (normalised like the sparse MSE),
with no photometric and no smoothness term. It trains the same network on what self-supervision can at
best approximate, so it bounds what the network and the training budget can reach on the data.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from jaxdc.geometry.camera import scale_intrinsics
from jaxdc.geometry.pyramid import empty_mask_pyramid, pyramid
from jaxdc.geometry.sampling import inverse_warp
from jaxdc.losses.config import SUPERVISION_MODES, LossConfig  # re-exported: `from jaxdc.losses import LossConfig`

def _safe_divide(numerator: jax.Array, denominator: jax.Array) -> jax.Array:
    """numerator / denominator, and 0 where the denominator is 0 (no NaN in values or gradients)."""
    nonzero = denominator > 0
    return jnp.where(nonzero, numerator, 0.0) / jnp.where(nonzero, denominator, 1.0)


def sparse_mse(depth: jax.Array, sparse: jax.Array) -> jax.Array:
    """Eq. 9: masked MSE between the predicted depth (N,H,W,1) and the sparse depth (N,H,W,1), in m^2.

    Per image the mean over pixels with sparse > 0, then the mean over images that have any; an image
    without sparse points is left out (and a batch without any gives 0, not NaN).
    """
    mask = (sparse > 0).astype(depth.dtype)
    count = jnp.sum(mask, axis=(1, 2, 3))
    per_image = _safe_divide(jnp.sum(mask * jnp.square(depth - sparse), axis=(1, 2, 3)), count)
    has_points = (count > 0).astype(depth.dtype)
    return _safe_divide(jnp.sum(per_image * has_points), jnp.sum(has_points))


def _box3(x: jax.Array) -> jax.Array:
    """Mean over each pixel's 3x3 window, edges reflected: (N,H,W,C) -> (N,H,W,C)."""
    # Separable: a 3-tap mean along rows, then along columns (6 shifted reads instead of 9).
    height, width = x.shape[1], x.shape[2]
    rows = jnp.pad(x, ((0, 0), (1, 1), (0, 0), (0, 0)), mode="reflect")
    x = (rows[:, :height] + rows[:, 1:height + 1] + rows[:, 2:]) / 3.0
    columns = jnp.pad(x, ((0, 0), (0, 0), (1, 1), (0, 0)), mode="reflect")
    return (columns[:, :, :width] + columns[:, :, 1:width + 1] + columns[:, :, 2:]) / 3.0


def ssim_dissimilarity(x: jax.Array, y: jax.Array) -> jax.Array:
    """(1 - SSIM) / 2 per pixel and channel, in [0, 1]: means, variances and covariance over 3x3 windows
    (edges reflected), constants (0.01)^2 and (0.03)^2 for images in [0, 1]. x, y (N,H,W,C) -> (N,H,W,C)."""
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    mu_x, mu_y = _box3(x), _box3(y)
    var_x = _box3(x * x) - mu_x * mu_x
    var_y = _box3(y * y) - mu_y * mu_y
    cov = _box3(x * y) - mu_x * mu_y
    ssim = ((2 * mu_x * mu_y + c1) * (2 * cov + c2)) / ((mu_x * mu_x + mu_y * mu_y + c1) * (var_x + var_y + c2))
    return jnp.clip((1.0 - ssim) / 2.0, 0.0, 1.0)


def photometric_error(rgb: jax.Array, warped: jax.Array, valid: jax.Array,
                      config: LossConfig) -> tuple[jax.Array, jax.Array]:
    """Per-pixel photometric error of a warped adjacent frame and where it is defined.

    rgb, warped (N,H,W,3) in [0, 1]; valid (N,H,W,1) in {0, 1}, the warp's validity. Returns (error, valid),
    both (N,H,W,1): intensity_scale x the channel mean of (1 - a) |rgb - warped| + a (1 - SSIM) / 2 with
    a = photometric_ssim (0, the paper's: the L1 alone); with a > 0 valid also requires the whole 3x3 SSIM
    window to be valid, since an invalid warp is zero and would read as structure.
    """
    error = jnp.abs(warped - rgb)
    if config.photometric_ssim > 0:
        error = (1.0 - config.photometric_ssim) * error + config.photometric_ssim * ssim_dissimilarity(rgb, warped)
        valid = (_box3(valid) > 1.0 - 1e-6).astype(valid.dtype)
    return jnp.mean(error, axis=-1, keepdims=True) * config.intensity_scale, valid


def _warp_error(rgb_adj_j, rgb, depth, K, pose_j, config: LossConfig) -> tuple[jax.Array, jax.Array]:
    """`photometric_error` of one adjacent frame rgb_adj_j (N,h,w,3) warped into view i with depth (N,h,w,1),
    K (N,3,3) and T_ij = pose_j (N,4,4). Returns (error, valid), both (N,h,w,1)."""
    warped, valid = inverse_warp(rgb_adj_j, depth, K, pose_j)
    return photometric_error(rgb, warped, valid, config)


def _photometric_terms(depth, rgb, rgb_adj, sparse, K, pose, pose_valid, config: LossConfig):
    """Photometric loss (scalar) and the fraction of full-resolution pixels it used (valid pairs only).

    Shapes as in `photometric_loss`. Returns (loss, coverage).
    """
    levels = config.photometric_scales
    num_adjacent = rgb_adj.shape[1]
    rgb_levels = pyramid(rgb, levels)
    depth_levels = pyramid(depth, levels)
    empty_levels = empty_mask_pyramid(sparse, levels)
    # One pyramid for all adjacent frames: fold J into the batch axis, then back.
    adj_flat = rgb_adj.reshape((-1,) + rgb_adj.shape[2:])
    adj_levels = [a.reshape((-1, num_adjacent) + a.shape[1:]) for a in pyramid(adj_flat, levels)]
    pose_ok = (pose_valid > 0).astype(depth.dtype)  # (N, J)
    per_pixel_min = config.photometric_reduction == "min"

    def masked_mean(values, used):  # (N, ...) -> (N,)
        axes = tuple(range(1, values.ndim))
        return _safe_divide(jnp.sum(used * values, axis=axes), jnp.sum(used, axis=axes))

    # "mean": one loss per (sample, adjacent frame); "min": one per sample, over the frames' per-pixel minimum.
    term_shape = pose_ok.shape[:1] if per_pixel_min else pose_ok.shape
    term_loss = jnp.zeros(term_shape, depth.dtype)
    term_coverage = jnp.zeros(term_shape, depth.dtype)
    for s in range(levels):
        K_s = scale_intrinsics(K, 0.5 ** s)
        # vmap over the adjacent frames: one warp in the compiled step, not J unrolled copies.
        diff, valid = jax.vmap(functools.partial(_warp_error, config=config), in_axes=(1, None, None, None, 1),
                               out_axes=1)(adj_levels[s], rgb_levels[s], depth_levels[s], K_s, pose)  # (N,J,h,w,1)
        valid = valid * pose_ok[:, :, None, None, None]
        if per_pixel_min:
            # A pixel occluded or out of view in one adjacent frame is usually visible in another: the
            # smallest error over the frames is the one that sees it. where(), not a product: inf never
            # reaches a used value or a gradient.
            diff = jnp.min(jnp.where(valid > 0, diff, jnp.inf), axis=1)
            valid = jnp.max(valid, axis=1)
            diff = jnp.where(valid > 0, diff, 0.0)
            used = empty_levels[s] * valid  # (N,h,w,1)
        else:
            used = empty_levels[s][:, None] * valid  # (N,J,h,w,1)
            diff = diff.reshape((-1,) + diff.shape[2:])
            used = used.reshape(diff.shape)
        term_loss = term_loss + masked_mean(diff, used).reshape(term_shape) / (2.0 ** s)
        if s == 0:
            term_coverage = jnp.mean(used, axis=(1, 2, 3)).reshape(term_shape)
    weight = jnp.max(pose_ok, axis=1) if per_pixel_min else pose_ok
    # where() rather than a product: an invalid pair is exactly zero whatever its warp produced.
    loss = _safe_divide(jnp.sum(jnp.where(weight > 0, term_loss, 0.0)), jnp.sum(weight))
    coverage = _safe_divide(jnp.sum(weight * term_coverage), jnp.sum(weight))
    return loss, coverage


def photometric_loss(depth: jax.Array, rgb: jax.Array, rgb_adj: jax.Array, sparse: jax.Array, K: jax.Array,
                     pose: jax.Array, pose_valid: jax.Array, config: LossConfig) -> jax.Array:
    """Eq. 10: multi-scale L1 between rgb (N,H,W,3) and each adjacent frame rgb_adj (N,J,H,W,3) warped
    into view i with depth (N,H,W,1), K (N,3,3) and T_ij = pose (N,J,4,4); pose_valid (N,J) in {0,1}.

    Used pixels: the sparse map is empty over the pixel's footprint at that scale and the warp is valid.
    Scale s (s = 0 .. photometric_scales-1) pools rgb, rgb_adj and depth s times by 2x2 averages,
    scales K by 1/2^s and has weight 1/2^s. Colour differences are in units of rgb * intensity_scale.
    Normalised as in the module docstring; 0 for pairs whose pose is invalid.
    """
    return _photometric_terms(depth, rgb, rgb_adj, sparse, K, pose, pose_valid, config)[0]


def smoothness_loss(depth: jax.Array, rgb: jax.Array | None = None, edge_aware: float = 0.0,
                    robust: float = 0.0) -> jax.Array:
    """Eq. 11: mean over interior pixels of |2 d_c - d_l - d_r| + |2 d_c - d_u - d_d| (metres).

    depth: (N,H,W,1), H and W >= 3. Zero for any depth that is affine in (u, v) (a fronto-parallel
    plane, a ramp). The plain term is cheaper for a blurred depth step than for a sharp one (a step of
    height h costs 2h per image row, a ramp over w pixels 2h / w), so it pulls every occlusion edge towards
    a ramp. Two deviations from the paper, both off by default, loosen that pull:
      edge_aware = alpha > 0: each second difference is weighted by exp(-alpha * g), g the channel mean of
        |I_r - I_l| / 2 (or |I_d - I_u| / 2) of rgb (N,H,W,3) in [0, 1] over the same three pixels: an image
        edge frees the depth to jump there;
      robust = tau > 0 (metres): each second difference s costs tau log(1 + |s| / tau) instead of |s|. Where
        |s| << tau that is |s| (surfaces are held as flat as before); a step of h >> tau costs ~2 tau log(h / tau)
        per row, and spreading it over w pixels no longer makes it much cheaper, a blur over many pixels even
        dearer. Its gradient, 1 / (1 + |s| / tau), fades at a jump instead of pulling it flat.
    """
    centre = depth[:, 1:-1, 1:-1]
    horizontal = jnp.abs(2.0 * centre - depth[:, 1:-1, :-2] - depth[:, 1:-1, 2:])
    vertical = jnp.abs(2.0 * centre - depth[:, :-2, 1:-1] - depth[:, 2:, 1:-1])
    if robust > 0:
        horizontal = robust * jnp.log1p(horizontal / robust)
        vertical = robust * jnp.log1p(vertical / robust)
    if edge_aware > 0:
        if rgb is None:
            raise ValueError("smoothness_loss: edge_aware > 0 needs the image (rgb)")
        grad_h = 0.5 * jnp.mean(jnp.abs(rgb[:, 1:-1, 2:] - rgb[:, 1:-1, :-2]), axis=-1, keepdims=True)
        grad_v = 0.5 * jnp.mean(jnp.abs(rgb[:, 2:, 1:-1] - rgb[:, :-2, 1:-1]), axis=-1, keepdims=True)
        horizontal = horizontal * jnp.exp(-edge_aware * grad_h)
        vertical = vertical * jnp.exp(-edge_aware * grad_v)
    return jnp.mean(horizontal + vertical)


def _step_weights(config: LossConfig, num_steps: int) -> tuple[float, ...]:
    weights = config.step_weights or (1.0,) * num_steps
    if len(weights) != num_steps:
        raise ValueError(f"loss.step_weights has {len(weights)} entries; the model makes {num_steps} "
                         "propagation steps")
    return tuple(float(w) for w in weights)


def total_loss(outputs: dict, batch: dict, config: LossConfig) -> tuple[jax.Array, dict]:
    """Eq. 12 on every propagation step's depth, averaged with the step weights.

    outputs: the model's dict with d0 (N,H,W,1) and depths (T,N,H,W,1). batch: rgb, sparse, K,
    rgb_adj, pose, pose_valid as in the data pipeline. For each depth D,
    L(D) = sparse_weight * MSE(D) + gamma_1 * GC(D) + gamma_2 * GD(D) with gamma_1 = 0 when
    geometry_consistency is off (the photometric term is then not computed at all). The total is
    (d0_weight * L(D0) + sum_t w_t L(D_t)) / (d0_weight + sum_t w_t): a weighted mean, so its scale does
    not grow with T. D0 takes part when d0_weight > 0 (default 1): the model re-inserts the sparse depths
    into every propagation output (model.replace_sparse), which makes Eq. 9 identically zero there, so
    the raw D0 is where the sparse term supervises anything.

    Returns (loss, metrics) where metrics holds the loss, each unweighted term averaged with the same
    weights as the total (sparse_mse m^2, photometric in intensity units, smoothness m), the
    photometric coverage (fraction of full-resolution pixels used, valid pairs, final depth) and the
    fraction of valid poses.

    With supervision "gt_ceiling" (a diagnostic) L(D) is instead sparse_mse(D, batch["gt"]), the MSE over
    every pixel with gt > 0, logged as `gt_ceiling_mse`; sparse_mse and smoothness are still logged (watched,
    not trained on) and the photometric term is not computed (logged as 0).
    """
    if config.supervision not in SUPERVISION_MODES:
        raise ValueError(f"loss.supervision must be one of {SUPERVISION_MODES}, got {config.supervision!r}")
    ceiling = config.supervision == "gt_ceiling"
    depths = outputs["depths"]
    weights = _step_weights(config, depths.shape[0])
    if config.d0_weight > 0:
        depths = jnp.concatenate([outputs["d0"][None], depths], axis=0)
        weights = (float(config.d0_weight),) + weights
    weights = jnp.asarray(weights, jnp.float32) / sum(weights)

    def terms(depth):
        mse = sparse_mse(depth, batch["sparse"])
        smooth = smoothness_loss(depth, batch["rgb"], config.smoothness_edge_aware, config.smoothness_robust)
        gt_mse = sparse_mse(depth, batch["gt"]) if ceiling else jnp.zeros((), depth.dtype)
        if config.geometry_consistency and not ceiling:
            photo, coverage = _photometric_terms(depth, batch["rgb"], batch["rgb_adj"], batch["sparse"],
                                                 batch["K"], batch["pose"], batch["pose_valid"], config)
        else:
            photo, coverage = jnp.zeros((), depth.dtype), jnp.zeros((), depth.dtype)
        return mse, photo, smooth, coverage, gt_mse

    # vmap over the steps: one batched warp instead of T unrolled copies in the compiled step.
    mse, photo, smooth, coverage, gt_mse = jax.vmap(terms)(depths)
    gamma_1 = config.gamma_photometric if config.geometry_consistency else 0.0
    if ceiling:
        per_step = gt_mse
    else:
        per_step = config.sparse_weight * mse + gamma_1 * photo + config.gamma_smoothness * smooth
    loss = jnp.sum(weights * per_step)
    metrics = {
        "loss": loss,
        "sparse_mse": jnp.sum(weights * mse),
        "photometric": jnp.sum(weights * photo),
        "smoothness": jnp.sum(weights * smooth),
        "photometric_coverage": coverage[-1],
        "pose_valid_fraction": jnp.mean((batch["pose_valid"] > 0).astype(jnp.float32)),
    }
    if ceiling:
        metrics["gt_ceiling_mse"] = jnp.sum(weights * gt_mse)
    return loss, metrics
