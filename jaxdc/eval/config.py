"""Config of evaluation: protocol, deterministic test-time sparse sampling and the ablation study."""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    protocol: str = "synthetic"  # "nyu", "void" or "synthetic": valid-pixel range and units
    split: str = "test"  # dataset split evaluated
    sparsity: tuple[int, ...] = (500,)  # sparse points per image at test time (one table row each)
    seed: int = 1234  # per-image test draws are seeded from (seed, image index): reproducible tables
    edge_threshold: float = 0.1  # edge band: relative gt depth jump between 4-neighbours that is a discontinuity
    edge_band_px: int = 3  # edge band: pixels (square, Chebyshev distance) around a discontinuity pixel
    diagnostics: bool = True  # `jaxdc eval` also reports each network's propagation diagnostics (one more pass)
    ablation_sparsity: tuple[int, ...] = (200, 500, 800)  # `jaxdc ablate`: train (= test) points per variant
