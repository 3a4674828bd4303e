"""Config of evaluation: protocol, deterministic test-time sparse sampling and the ablation study."""

from __future__ import annotations

import dataclasses

from jaxdc.field_checks import FieldChecks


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

    def problems(self) -> list[str]:
        """Values no evaluation can use (`jaxdc.field_checks`); [] when the section is usable. The protocol
        name is checked against `jaxdc.eval.metrics.PROTOCOLS` by `jaxdc.config.validate_config`."""
        checks = FieldChecks("eval", self)
        checks.one_of("split", ("train", "val", "test"))
        checks.positive("edge_threshold")
        checks.at_least(0, "edge_band_px")
        for name in ("sparsity", "ablation_sparsity"):
            checks.require(name, bool(getattr(self, name)) and all(n >= 1 for n in getattr(self, name)),
                           "must be positive point counts, at least one")
        return checks.problems
