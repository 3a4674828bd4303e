"""Config of the loss layer: the weights and switches of the three self-supervised terms (Eqs. 9-12)."""

from __future__ import annotations

import dataclasses
import math

from jaxdc.field_checks import FieldChecks


@dataclasses.dataclass(frozen=True)
class LossConfig:
    sparse_weight: float = 1.0  # weight of the masked MSE on sparse pixels (Eq. 9)
    gamma_photometric: float = 0.1  # gamma_1 of Eq. 12
    gamma_smoothness: float = 0.1  # gamma_2 of Eq. 12
    # alpha > 0: Eq. 11's second differences weighted by exp(-alpha |image gradient|) (not the paper's; 0 = paper)
    smoothness_edge_aware: float = 0.0
    # tau > 0 (not the paper's): each second difference s costs tau log(1 + |s| / tau) instead of |s| (metres; tau in
    # metres), so a sharp depth step costs about as much as a ramp; 0 = the paper's |s|
    smoothness_robust: float = 0.0
    geometry_consistency: bool = True  # ablation: False -> gamma_1 = 0 (no photometric term)
    photometric_scales: int = 4  # scales 1, 2, 4, ... built by 2x2 average pooling, weighted 1/scale
    intensity_scale: float = 255.0  # images are in [0, 1]; the photometric L1 is on rgb * this (255 = paper)
    # "mean" (paper): each adjacent frame's error averaged apart. "min" (not the paper's): per pixel the smallest
    # error over the adjacent frames, so a pixel occluded in one frame is judged by a frame that sees it
    photometric_reduction: str = "mean"
    # a > 0 (not the paper's; Monodepth2 uses 0.85): the per-pixel error is (1 - a) L1 + a (1 - SSIM) / 2, SSIM over
    # 3x3 windows, which compares local structure rather than raw intensity; 0 = the paper's L1
    photometric_ssim: float = 0.0
    step_weights: tuple[float, ...] = ()  # weight per propagation step output (auxiliary loss); () = all 1
    d0_weight: float = 1.0  # weight of Eq. 12 on the raw initial depth D0 (0 = propagation outputs only)
    sparse_holdout: float = 0.0  # fraction of sparse points hidden from the network each step, kept as targets
    # a > 0 (not the paper's): the network's image gets a screen-space texture of amplitude up to a (0-1 units)
    # added each step, the photometric term still compares the clean images (jaxdc.train.step.overlay_texture)
    image_overlay: float = 0.0
    # "self": the paper's self-supervised Eq. 12. "gt_ceiling": DIAGNOSTIC only, MSE on every valid ground-truth
    # pixel instead (jaxdc.losses docstring); refused for a paper-recipe config (`jaxdc.config.check_supervision`).
    supervision: str = "self"

    def problems(self) -> list[str]:
        """Values no run can use (`jaxdc.field_checks`); [] when the section is usable (`supervision` is
        checked by `jaxdc.config.check_supervision`, which also knows the paper-recipe rule)."""
        checks = FieldChecks("loss", self)
        checks.non_negative("sparse_weight", "gamma_photometric", "gamma_smoothness", "d0_weight",
                           "smoothness_edge_aware", "smoothness_robust")
        checks.positive("intensity_scale")
        checks.at_least(1, "photometric_scales")
        checks.fraction("sparse_holdout")
        checks.fraction("image_overlay", include_one=True)
        checks.fraction("photometric_ssim", include_one=True)
        checks.one_of("photometric_reduction", PHOTOMETRIC_REDUCTIONS)
        checks.require("step_weights", all(math.isfinite(w) and w >= 0 for w in self.step_weights),
                       "must be finite weights >= 0")
        return checks.problems


SUPERVISION_MODES = ("self", "gt_ceiling")
PHOTOMETRIC_REDUCTIONS = ("mean", "min")
