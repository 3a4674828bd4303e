"""Config of the loss layer: the weights and switches of the three self-supervised terms (Eqs. 9-12)."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class LossConfig:
    sparse_weight: float = 1.0  # weight of the masked MSE on sparse pixels (Eq. 9)
    gamma_photometric: float = 0.1  # gamma_1 of Eq. 12
    gamma_smoothness: float = 0.1  # gamma_2 of Eq. 12
    geometry_consistency: bool = True  # ablation: False -> gamma_1 = 0 (no photometric term)
    photometric_scales: int = 4  # scales 1, 2, 4, ... built by 2x2 average pooling, weighted 1/scale
    intensity_scale: float = 255.0  # images are in [0, 1]; the photometric L1 is on rgb * this (255 = paper)
    step_weights: tuple[float, ...] = ()  # weight per propagation step output (auxiliary loss); () = all 1
    d0_weight: float = 1.0  # weight of Eq. 12 on the raw initial depth D0 (0 = propagation outputs only)
    sparse_holdout: float = 0.0  # fraction of sparse points hidden from the network each step, kept as targets
    # "self": the paper's self-supervised Eq. 12. "gt_ceiling": DIAGNOSTIC only, MSE on every valid ground-truth
    # pixel instead (jaxdc.losses docstring); refused for a paper-recipe config (`jaxdc.config.check_supervision`).
    supervision: str = "self"


SUPERVISION_MODES = ("self", "gt_ceiling")
