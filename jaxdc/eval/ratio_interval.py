"""How sure a ratio of two methods' mean errors is, over repeated draws of one scene's sparse points.

A real-frame benchmark scores every method on the same few draws of the sparse points and reports
mean(method) / mean(reference). The draws share one scene, so the interval below measures how much that ratio
depends on which points were drawn, not how it would change on another scene.
"""

from __future__ import annotations

import numpy as np

LEVEL = 0.9  # two-sided coverage of the interval
RESAMPLES = 2000  # bootstrap resamples of the draws


def ratio_of_means_interval(values, reference, level: float = LEVEL, resamples: int = RESAMPLES, seed: int = 0
                            ) -> tuple[float, float, float]:
    """The ratio mean(values) / mean(reference) and its paired percentile-bootstrap interval.

    Args:
      values, reference: (n,) a metric of the method and of the reference on the same n draws (draw i of one is
        paired with draw i of the other), finite, values >= 0 and reference > 0.
      level: coverage of the interval (0.9: the 5th and 95th percentiles of the resampled ratios).
      resamples: bootstrap resamples; seed: their generator's seed (the interval is deterministic).
    Returns:
      (ratio, low, high). With one draw, or draws whose ratio never varies, low == ratio == high.
    """
    values, reference = np.asarray(values, np.float64), np.asarray(reference, np.float64)
    if values.ndim != 1 or values.shape != reference.shape or values.size == 0:
        raise ValueError(f"need two equal-length 1-D arrays of per-draw metrics, got shapes {values.shape} and "
                         f"{reference.shape}")
    if not (np.all(np.isfinite(values)) and np.all(np.isfinite(reference))):
        raise ValueError("per-draw metrics must be finite")
    if not (np.all(values >= 0) and np.all(reference > 0)):
        raise ValueError("per-draw metrics must be >= 0, and the reference's > 0 (a ratio to an exact draw has no "
                         "value)")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    ratio = float(values.mean() / reference.mean())
    draws = np.random.default_rng(seed).integers(0, values.size, size=(resamples, values.size))
    resampled = values[draws].mean(axis=1) / reference[draws].mean(axis=1)
    tail = 100 * (1 - level) / 2
    low, high = (float(v) for v in np.percentile(resampled, (tail, 100 - tail)))
    # Resampled ratios that all equal `ratio` can differ from it in the last bits; only that is evened out.
    if np.isclose(low, ratio, rtol=1e-12, atol=0):
        low = min(low, ratio)
    if np.isclose(high, ratio, rtol=1e-12, atol=0):
        high = max(high, ratio)
    return ratio, low, high
