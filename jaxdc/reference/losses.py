"""PyTorch reference of the self-supervised losses (paper Eqs. 9-12), normalised as `jaxdc.losses`.

Shapes as in `jaxdc.losses`: depth (N, H, W, 1) metres, rgb (N, H, W, 3) in [0, 1], rgb_adj (N, J, H, W, 3),
K (N, 3, 3), pose T_ij (N, J, 4, 4), pose_valid (N, J). `config` is a `jaxdc.losses.LossConfig`.
"""

from __future__ import annotations

import torch

from jaxdc.reference.geometry import avg_pool2, empty_mask_pyramid, inverse_warp, scale_intrinsics


def _safe_divide(numerator: torch.Tensor, denominator: torch.Tensor) -> torch.Tensor:
    nonzero = denominator > 0
    return torch.where(nonzero, numerator, torch.zeros_like(numerator)) / torch.where(
        nonzero, denominator, torch.ones_like(denominator))


def sparse_mse(depth: torch.Tensor, sparse: torch.Tensor) -> torch.Tensor:
    """Eq. 9: per image the MSE over sparse > 0 pixels (m^2), then the mean over images that have any."""
    mask = (sparse > 0).float()
    count = mask.sum(dim=(1, 2, 3))
    per_image = _safe_divide((mask * (depth - sparse) ** 2).sum(dim=(1, 2, 3)), count)
    has_points = (count > 0).float()
    return _safe_divide((per_image * has_points).sum(), has_points.sum())


def photometric_loss(depth, rgb, rgb_adj, sparse, K, pose, pose_valid, config) -> torch.Tensor:
    """Eq. 10: multi-scale masked L1 (x intensity_scale) between rgb and each warped adjacent frame.

    Scale s pools images and depth s times (2x2 mean), scales K by 1/2^s and weighs 1/2^s; pixels count where
    the sparse footprint is empty and the warp is valid; pairs with pose_valid = 0 contribute exactly zero.
    """
    levels = config.photometric_scales
    empty = empty_mask_pyramid(sparse, levels)
    rgb_s, depth_s, adj_s = rgb, depth, [rgb_adj[:, j] for j in range(rgb_adj.shape[1])]
    pair_loss = torch.zeros_like(pose_valid, dtype=depth.dtype)
    for s in range(levels):
        if s > 0:
            rgb_s, depth_s, adj_s = avg_pool2(rgb_s), avg_pool2(depth_s), [avg_pool2(a) for a in adj_s]
        K_s = scale_intrinsics(K, 0.5 ** s)
        per_adjacent = []
        for j, adjacent in enumerate(adj_s):
            warped, valid = inverse_warp(adjacent, depth_s, K_s, pose[:, j])
            used = empty[s] * valid
            diff = (warped - rgb_s).abs() * config.intensity_scale
            count = used.sum(dim=(1, 2, 3)) * diff.shape[-1]
            per_adjacent.append(_safe_divide((used * diff).sum(dim=(1, 2, 3)), count))
        pair_loss = pair_loss + torch.stack(per_adjacent, dim=1) / 2.0 ** s
    weight = (pose_valid > 0).float()
    masked = torch.where(weight > 0, pair_loss, torch.zeros_like(pair_loss))
    return _safe_divide(masked.sum(), weight.sum())


def smoothness_loss(depth: torch.Tensor) -> torch.Tensor:
    """Eq. 11: mean over interior pixels of |2 d_c - d_l - d_r| + |2 d_c - d_u - d_d| (metres)."""
    centre = depth[:, 1:-1, 1:-1]
    horizontal = (2.0 * centre - depth[:, 1:-1, :-2] - depth[:, 1:-1, 2:]).abs()
    vertical = (2.0 * centre - depth[:, :-2, 1:-1] - depth[:, 2:, 1:-1]).abs()
    return (horizontal + vertical).mean()


def total_loss(outputs: dict, batch: dict, config) -> torch.Tensor:
    """Eq. 12 averaged over the propagation steps with the step weights (and D0 when d0_weight > 0).

    outputs: d0 (N, H, W, 1), depths (T, N, H, W, 1); batch: rgb, sparse, K, rgb_adj, pose, pose_valid.
    """
    depths = list(outputs["depths"])
    weights = list(config.step_weights or (1.0,) * len(depths))
    if config.d0_weight > 0:
        depths, weights = [outputs["d0"]] + depths, [config.d0_weight] + weights
    gamma_1 = config.gamma_photometric if config.geometry_consistency else 0.0
    total = torch.zeros((), dtype=torch.float32)
    for weight, depth in zip(weights, depths):
        term = config.sparse_weight * sparse_mse(depth, batch["sparse"])
        term = term + config.gamma_smoothness * smoothness_loss(depth)
        if gamma_1:
            term = term + gamma_1 * photometric_loss(depth, batch["rgb"], batch["rgb_adj"], batch["sparse"],
                                                     batch["K"], batch["pose"], batch["pose_valid"], config)
        total = total + weight * term
    return total / sum(weights)
