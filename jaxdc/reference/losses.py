"""PyTorch reference of the self-supervised losses (paper Eqs. 9-12), normalised as `jaxdc.losses`.

Shapes as in `jaxdc.losses`: depth (N, H, W, 1) metres, rgb (N, H, W, 3) in [0, 1], rgb_adj (N, J, H, W, 3),
K (N, 3, 3), pose T_ij (N, J, 4, 4), pose_valid (N, J). `config` is a `jaxdc.losses.LossConfig`; every option
of it is implemented here too (the paper's terms and our deviations: the SSIM error, the per-pixel minimum over
the adjacent frames, the edge-aware and robust smoothness, the ground-truth diagnostic), written the way
published PyTorch code writes them (`F.avg_pool2d` windows on NCHW, `torch.min` over a stacked frame axis).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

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


def _window_mean3(x: torch.Tensor) -> torch.Tensor:
    """3x3 mean of (N, H, W, C) with reflected edges, as an NCHW `avg_pool2d`."""
    nchw = F.pad(x.permute(0, 3, 1, 2), (1, 1, 1, 1), mode="reflect")
    return F.avg_pool2d(nchw, 3, stride=1).permute(0, 2, 3, 1)


def ssim_dissimilarity(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(1 - SSIM) / 2 per pixel and channel over 3x3 windows, constants 0.01^2 and 0.03^2: (N,H,W,C)."""
    c1, c2 = 0.01 ** 2, 0.03 ** 2
    mu_x, mu_y = _window_mean3(x), _window_mean3(y)
    sigma_x = _window_mean3(x * x) - mu_x ** 2
    sigma_y = _window_mean3(y * y) - mu_y ** 2
    sigma_xy = _window_mean3(x * y) - mu_x * mu_y
    numerator = (2 * mu_x * mu_y + c1) * (2 * sigma_xy + c2)
    denominator = (mu_x ** 2 + mu_y ** 2 + c1) * (sigma_x + sigma_y + c2)
    return torch.clamp((1 - numerator / denominator) / 2, 0, 1)


def _pixel_error(rgb, warped, valid, config) -> tuple[torch.Tensor, torch.Tensor]:
    """(error, valid), both (N, H, W, 1): the channel mean of the L1 (or L1/SSIM mix) x intensity_scale."""
    error = (warped - rgb).abs()
    a = config.photometric_ssim
    if a > 0:
        error = (1 - a) * error + a * ssim_dissimilarity(rgb, warped)
        # The SSIM window of a pixel must lie wholly on valid warps (an invalid warp reads as black).
        valid = (_window_mean3(valid) > 1 - 1e-6).float()
    return error.mean(dim=-1, keepdim=True) * config.intensity_scale, valid


def photometric_loss(depth, rgb, rgb_adj, sparse, K, pose, pose_valid, config) -> torch.Tensor:
    """Eq. 10: multi-scale masked photometric error between rgb and each warped adjacent frame.

    Scale s pools images and depth s times (2x2 mean), scales K by 1/2^s and weighs 1/2^s; pixels count where
    the sparse footprint is empty and the warp is valid; pairs with pose_valid = 0 contribute exactly zero.
    With config.photometric_reduction == "min" each pixel takes its smallest error over the adjacent frames
    with a valid pose and warp there, and each sample with any valid pose is one term.
    """
    levels = config.photometric_scales
    per_pixel_min = config.photometric_reduction == "min"
    empty = empty_mask_pyramid(sparse, levels)
    pose_ok = (pose_valid > 0).float()
    rgb_s, depth_s, adj_s = rgb, depth, [rgb_adj[:, j] for j in range(rgb_adj.shape[1])]
    terms = torch.zeros(pose_ok.shape[:1] if per_pixel_min else pose_ok.shape, dtype=depth.dtype)
    for s in range(levels):
        if s > 0:
            rgb_s, depth_s, adj_s = avg_pool2(rgb_s), avg_pool2(depth_s), [avg_pool2(a) for a in adj_s]
        K_s = scale_intrinsics(K, 0.5 ** s)
        errors, valids = [], []
        for j, adjacent in enumerate(adj_s):
            warped, valid = inverse_warp(adjacent, depth_s, K_s, pose[:, j])
            error, valid = _pixel_error(rgb_s, warped, valid, config)
            errors.append(error)
            valids.append(valid * pose_ok[:, j].view(-1, 1, 1, 1))
        if per_pixel_min:
            error = torch.stack(errors, dim=1)
            valid = torch.stack(valids, dim=1)
            best = torch.where(valid > 0, error, torch.full_like(error, math.inf)).min(dim=1).values
            seen = valid.max(dim=1).values
            used = empty[s] * seen
            best = torch.where(seen > 0, best, torch.zeros_like(best))
            term = _safe_divide((used * best).sum(dim=(1, 2, 3)), used.sum(dim=(1, 2, 3)))
        else:
            term = torch.stack([_safe_divide((empty[s] * v * e).sum(dim=(1, 2, 3)), (empty[s] * v).sum(dim=(1, 2, 3)))
                                for e, v in zip(errors, valids)], dim=1)
        terms = terms + term / 2.0 ** s
    weight = pose_ok.max(dim=1).values if per_pixel_min else pose_ok
    masked = torch.where(weight > 0, terms, torch.zeros_like(terms))
    return _safe_divide(masked.sum(), weight.sum())


def smoothness_loss(depth: torch.Tensor, rgb: torch.Tensor | None = None, edge_aware: float = 0.0,
                    robust: float = 0.0) -> torch.Tensor:
    """Eq. 11: mean over interior pixels of |2 d_c - d_l - d_r| + |2 d_c - d_u - d_d| (metres).

    robust = tau > 0: each term s costs tau log(1 + |s| / tau); edge_aware = alpha > 0: each is weighted by
    exp(-alpha g), g the channel mean of half the image's central difference over the same three pixels.
    """
    centre = depth[:, 1:-1, 1:-1]
    horizontal = (2.0 * centre - depth[:, 1:-1, :-2] - depth[:, 1:-1, 2:]).abs()
    vertical = (2.0 * centre - depth[:, :-2, 1:-1] - depth[:, 2:, 1:-1]).abs()
    if robust > 0:
        horizontal, vertical = robust * torch.log1p(horizontal / robust), robust * torch.log1p(vertical / robust)
    if edge_aware > 0:
        gradient_u = (rgb[:, 1:-1, 2:] - rgb[:, 1:-1, :-2]).abs().mean(dim=-1, keepdim=True) / 2
        gradient_v = (rgb[:, 2:, 1:-1] - rgb[:, :-2, 1:-1]).abs().mean(dim=-1, keepdim=True) / 2
        horizontal = horizontal * torch.exp(-edge_aware * gradient_u)
        vertical = vertical * torch.exp(-edge_aware * gradient_v)
    return (horizontal + vertical).mean()


def total_loss(outputs: dict, batch: dict, config) -> torch.Tensor:
    """Eq. 12 averaged over the propagation steps with the step weights (and D0 when d0_weight > 0).

    outputs: d0 (N, H, W, 1), depths (T, N, H, W, 1); batch: rgb, sparse, K, rgb_adj, pose, pose_valid (and gt
    for the gt_ceiling diagnostic, whose loss per depth is the masked MSE against it).
    """
    depths = list(outputs["depths"])
    weights = list(config.step_weights or (1.0,) * len(depths))
    if config.d0_weight > 0:
        depths, weights = [outputs["d0"]] + depths, [config.d0_weight] + weights
    gamma_1 = config.gamma_photometric if config.geometry_consistency else 0.0
    total = torch.zeros((), dtype=torch.float32)
    for weight, depth in zip(weights, depths):
        if config.supervision == "gt_ceiling":
            total = total + weight * sparse_mse(depth, batch["gt"])
            continue
        term = config.sparse_weight * sparse_mse(depth, batch["sparse"])
        term = term + config.gamma_smoothness * smoothness_loss(
            depth, batch["rgb"], config.smoothness_edge_aware, config.smoothness_robust)
        if gamma_1:
            term = term + gamma_1 * photometric_loss(depth, batch["rgb"], batch["rgb_adj"], batch["sparse"],
                                                     batch["K"], batch["pose"], batch["pose_valid"], config)
        total = total + weight * term
    return total / sum(weights)
