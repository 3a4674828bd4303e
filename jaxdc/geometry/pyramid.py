"""2x2 average-pooling pyramids for images and depths, and the "no sparse depth" mask pyramid.

Level 0 is the input; level l has size floor(H / 2^l) x floor(W / 2^l) (odd rows/columns are cropped
at the bottom/right before each pooling, which keeps the pixel-centre convention of
`camera.scale_intrinsics(K, 0.5 ** l)` exact). Pure JAX, static shapes.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxdc.errors import InputDataError


def _blocks(x: jnp.ndarray) -> jnp.ndarray:
    """(N, H, W, C) -> (N, H//2, 2, W//2, 2, C), cropping an odd last row/column."""
    n, height, width, channels = x.shape
    if height < 2 or width < 2:
        raise InputDataError("pyramid input", f"cannot pool shape {x.shape}: H and W must be >= 2")
    h2, w2 = height // 2, width // 2
    return x[:, : 2 * h2, : 2 * w2].reshape(n, h2, 2, w2, 2, channels)


def avg_pool2(x: jnp.ndarray) -> jnp.ndarray:
    """2x2 mean pooling, stride 2: (N, H, W, C) -> (N, H//2, W//2, C) (odd last row/column cropped)."""
    return _blocks(x).mean(axis=(2, 4))


def pyramid(x: jnp.ndarray, levels: int) -> list[jnp.ndarray]:
    """[x, avg_pool2(x), avg_pool2(avg_pool2(x)), ...] with `levels` entries (levels >= 1)."""
    if levels < 1:
        raise InputDataError("pyramid levels", f"must be >= 1, got {levels}")
    out = [x]
    for _ in range(levels - 1):
        out.append(avg_pool2(out[-1]))
    return out


def empty_mask_pyramid(sparse: jnp.ndarray, levels: int) -> list[jnp.ndarray]:
    """Masks of "no sparse depth", one per pyramid level, each (N, h, w, 1) float32.

    Level 0 is 1 where sparse <= 0. A pooled pixel is 1 only if its whole footprint (all 4^l input pixels)
    had no sparse depth, i.e. 2x2 min-pooling of the level above.

    Args:
      sparse: (N, H, W, 1) float32 sparse depth in metres, 0 = no measurement.
      levels: number of levels (>= 1), matching `pyramid(x, levels)`.
    """
    if levels < 1:
        raise InputDataError("empty_mask_pyramid levels", f"must be >= 1, got {levels}")
    out = [(sparse <= 0).astype(jnp.float32)]
    for _ in range(levels - 1):
        out.append(_blocks(out[-1]).min(axis=(2, 4)))
    return out
