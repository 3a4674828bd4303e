"""PyTorch reference of the geometry core, written the way published PyTorch depth-completion code does it.

Tensors keep the JAX layout (NHWC, depth (N, H, W, 1)) at the function boundary so parity tests compare
like with like; inside, the functions permute to NCHW where the torch idiom (`F.unfold`, `F.grid_sample`,
`F.avg_pool2d`) wants it. Conventions are those of `jaxdc.geometry`: u = column, v = row, pixel centres
at integer coordinates, X = (u - cx) / fx * Z, Y = (v - cy) / fy * Z, T_ij maps camera i to camera j.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
import torch.nn.functional as F

# Same threshold as jaxdc.geometry.camera.DEPTH_EPS (metres): points nearer than this are invalid.
DEPTH_EPS = 1e-3


def pixel_grid(height: int, width: int, device=None) -> torch.Tensor:
    """(H, W, 2) float32 [u, v] pixel-centre coordinates."""
    v, u = torch.meshgrid(torch.arange(height, dtype=torch.float32, device=device),
                          torch.arange(width, dtype=torch.float32, device=device), indexing="ij")
    return torch.stack([u, v], dim=-1)


def backproject(depth: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """depth (N, H, W, 1) metres, K (N, 3, 3) -> points (N, H, W, 3) [X, Y, Z] metres."""
    _, height, width, _ = depth.shape
    grid = pixel_grid(height, width, depth.device)
    fx, fy = K[:, 0, 0].view(-1, 1, 1), K[:, 1, 1].view(-1, 1, 1)
    cx, cy = K[:, 0, 2].view(-1, 1, 1), K[:, 1, 2].view(-1, 1, 1)
    z = depth[..., 0]
    return torch.stack([(grid[..., 0] - cx) / fx * z, (grid[..., 1] - cy) / fy * z, z], dim=-1)


def transform(points: torch.Tensor, T: torch.Tensor) -> torch.Tensor:
    """points (N, ..., 3), T (N, 4, 4) -> R p + t, same shape."""
    flat = points.reshape(points.shape[0], -1, 3)
    moved = flat @ T[:, :3, :3].transpose(1, 2) + T[:, None, :3, 3]
    return moved.reshape(points.shape)


def project(points: torch.Tensor, K: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """points (N, ..., 3) -> uv (N, ..., 2) pixels (z clamped to DEPTH_EPS for the division), z (N, ..., 1)."""
    shape = (-1,) + (1,) * (points.dim() - 2)
    fx, fy = K[:, 0, 0].view(shape), K[:, 1, 1].view(shape)
    cx, cy = K[:, 0, 2].view(shape), K[:, 1, 2].view(shape)
    z = points[..., 2]
    z_safe = z.clamp(min=DEPTH_EPS)
    uv = torch.stack([fx * points[..., 0] / z_safe + cx, fy * points[..., 1] / z_safe + cy], dim=-1)
    return uv, z[..., None]


def bilinear_sample(image: torch.Tensor, uv: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """`F.grid_sample(align_corners=True)` at pixel coordinates uv.

    image (N, H, W, C), uv (N, Ho, Wo, 2) [u, v] -> values (N, Ho, Wo, C) (0 where invalid) and
    valid (N, Ho, Wo, 1) float32, 1 iff 0 <= u <= W-1 and 0 <= v <= H-1.
    """
    _, height, width, _ = image.shape
    u, v = uv[..., 0], uv[..., 1]
    valid = ((u >= 0) & (u <= width - 1) & (v >= 0) & (v <= height - 1)).unsqueeze(-1)
    # align_corners=True: -1 and +1 are the centres of the first and last pixel.
    grid = torch.stack([2.0 * u / (width - 1) - 1.0, 2.0 * v / (height - 1) - 1.0], dim=-1)
    sampled = F.grid_sample(image.permute(0, 3, 1, 2), grid, mode="bilinear", padding_mode="zeros",
                            align_corners=True).permute(0, 2, 3, 1)
    return sampled * valid, valid.float()


def inverse_warp(image_j: torch.Tensor, depth_i: torch.Tensor, K: torch.Tensor,
                 T_ij: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """image_j (N, H, W, C) seen from view i using depth_i (N, H, W, 1), K (N, 3, 3), T_ij (N, 4, 4).

    Returns (warped (N, H, W, C), valid (N, H, W, 1) float32); invalid where depth_i <= 0,
    z_j <= DEPTH_EPS or out of image j.
    """
    uv, z_j = project(transform(backproject(depth_i, K), T_ij), K)
    in_front = (depth_i > 0) & (z_j > DEPTH_EPS)
    # Masked pixels are moved out of bounds so they get value 0 and no gradient.
    uv = torch.where(in_front, uv, torch.full_like(uv, -1.0))
    return bilinear_sample(image_j, uv)


class Neighbours(NamedTuple):
    """k neighbours per pixel, each (N, H, W, k): flat index v * W + u (int64), distance (metres), valid."""

    index: torch.Tensor
    distance: torch.Tensor
    valid: torch.Tensor


def window_topk_neighbours(points: torch.Tensor, valid: torch.Tensor, k: int, radius: int,
                           dilation: int = 1, raster_ties: bool = False) -> Neighbours:
    """k nearest of the (2r+1)^2 - 1 window candidates by 3-D distance: `F.unfold` + `torch.topk`.

    points (N, H, W, 3) metres, valid (N, H, W, 1) (> 0 = valid depth). The pixel itself, candidates outside
    the image and candidates without valid depth are never chosen; unfilled slots have valid = False,
    index = the query pixel and distance = 0 (the conventions of `jaxdc.geometry.topk_neighbours_3d`).
    raster_ties: a stable sort instead of topk, so equal distances resolve in the window's raster order, the
    rule of `jaxdc.geometry.topk_neighbours_2d` (on the pixel grid, ties are the rule, not the exception).
    """
    n, height, width, _ = points.shape
    size, pad = 2 * radius + 1, radius * dilation

    def unfold(x):  # (N, H, W, C) -> (N, C, M + 1, H * W) window candidates, zero outside the image
        cols = F.unfold(x.permute(0, 3, 1, 2), kernel_size=size, dilation=dilation, padding=pad)
        return cols.view(n, x.shape[-1], size * size, height * width)

    centre = size * size // 2
    keep = [m for m in range(size * size) if m != centre]
    candidates = unfold(points)[:, :, keep]  # (N, 3, M, HW)
    query = points.reshape(n, height * width, 3).permute(0, 2, 1).unsqueeze(2)
    d2 = ((candidates - query) ** 2).sum(dim=1)  # (N, M, HW)
    is_valid = (valid > 0).float()
    admissible = (unfold(is_valid)[:, 0, keep] > 0) & (is_valid.view(n, 1, height * width) > 0)
    # Flat indices unfolded in float64 (exact up to 2^53 pixels); padding yields 0 but is never admissible.
    flat_index = torch.arange(height * width, dtype=torch.float64, device=points.device)
    candidate_index = unfold(flat_index.view(1, height, width, 1).expand(n, -1, -1, -1))[:, 0, keep].long()
    scores = torch.where(admissible, -d2, torch.full_like(d2, -torch.inf))
    if raster_ties:
        negative, slot = (x[:, :k] for x in torch.sort(scores, dim=1, descending=True, stable=True))
    else:
        negative, slot = torch.topk(scores, k, dim=1)
    found = torch.isfinite(negative)
    own = torch.arange(height * width, device=points.device).view(1, 1, -1)
    index = torch.where(found, torch.gather(candidate_index, 1, slot), own)
    distance = torch.where(found, torch.sqrt(torch.clamp(torch.where(found, -negative, torch.ones_like(negative)),
                                                         min=1e-12)), torch.zeros_like(negative))

    def to_nhwk(x):
        return x.permute(0, 2, 1).reshape(n, height, width, k)

    return Neighbours(to_nhwk(index), to_nhwk(distance), to_nhwk(found))


def gather_neighbours(x: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    """x (N, H, W, C), index (N or 1, H, W, k) flat -> (N, H, W, k, C)."""
    n, channels = x.shape[0], x.shape[-1]
    index = index.expand(n, *index.shape[1:])
    flat = x.reshape(n, -1, channels)
    picked = torch.gather(flat, 1, index.reshape(n, -1, 1).expand(-1, -1, channels))
    return picked.view(*index.shape, channels)


def scale_intrinsics(K: torch.Tensor, factor: float) -> torch.Tensor:
    """Intrinsics after resizing by `factor`: f' = f s, c' = (c + 0.5) s - 0.5 (pixel-centre convention)."""
    K = K.clone()
    K[:, 0, 0] = K[:, 0, 0] * factor
    K[:, 1, 1] = K[:, 1, 1] * factor
    K[:, 0, 2] = (K[:, 0, 2] + 0.5) * factor - 0.5
    K[:, 1, 2] = (K[:, 1, 2] + 0.5) * factor - 0.5
    return K


def avg_pool2(x: torch.Tensor) -> torch.Tensor:
    """2x2 mean pooling of (N, H, W, C) (an odd last row/column is dropped, as F.avg_pool2d does)."""
    return F.avg_pool2d(x.permute(0, 3, 1, 2), 2).permute(0, 2, 3, 1)


def empty_mask_pyramid(sparse: torch.Tensor, levels: int) -> list[torch.Tensor]:
    """Per level (N, h, w, 1) float32: 1 where the whole footprint had no sparse depth (2x2 min pooling)."""
    out = [(sparse <= 0).float()]
    for _ in range(levels - 1):
        out.append(-F.max_pool2d(-out[-1].permute(0, 3, 1, 2), 2).permute(0, 2, 3, 1))
    return out
