"""PyTorch reference of the per-image depth metrics (`jaxdc.eval.metrics.image_metrics`), batched on tensors.

The definitions, the valid-pixel range and the units come from a `jaxdc.eval.metrics.Protocol`; predictions
are clamped below at 1 mm as there. Computed in float64 (as the numpy version) so the two agree to rounding.
"""

from __future__ import annotations

import torch

from jaxdc.eval.metrics import PRED_FLOOR_M, Protocol


def image_metrics(pred: torch.Tensor, gt: torch.Tensor, protocol: Protocol) -> dict[str, torch.Tensor] | None:
    """pred, gt (H, W) or (H, W, 1) metres -> {name: 0-d float64 tensor} in the protocol's units (None: no valid gt)."""
    pred, gt = pred.double().reshape(gt.shape[0], gt.shape[1]), gt.double().reshape(gt.shape[0], gt.shape[1])
    valid = (gt > protocol.min_depth) & (gt < protocol.max_depth)
    if not bool(valid.any()):
        return None
    p, g = pred[valid].clamp(min=PRED_FLOOR_M), gt[valid]
    err, inv_err = p - g, 1.0 / p - 1.0 / g
    ratio = torch.maximum(p / g, g / p)
    return {
        "mae": err.abs().mean() * protocol.depth_scale,
        "rmse": err.pow(2).mean().sqrt() * protocol.depth_scale,
        "imae": inv_err.abs().mean() * protocol.inverse_scale,
        "irmse": inv_err.pow(2).mean().sqrt() * protocol.inverse_scale,
        "absrel": (err.abs() / g).mean(),
        "delta1": (ratio < 1.25).double().mean(),
        "delta2": (ratio < 1.25 ** 2).double().mean(),
        "delta3": (ratio < 1.25 ** 3).double().mean(),
    }
