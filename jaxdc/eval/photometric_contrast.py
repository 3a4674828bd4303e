"""How well a depth map explains a second view: the mean photometric error of warping that view with it.

Used to compare the signal the photometric loss gets from the true depth with that from an interpolated depth
(synthetic styles: benchmarks/scene_stats.py; the real stereo frame: benchmarks/real_frame.py).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxdc.geometry.sampling import inverse_warp

_inverse_warp = jax.jit(inverse_warp)  # one compilation per image size, not one per operation


def photometric_contrast(rgb_i: np.ndarray, rgb_j: np.ndarray, depths: list[np.ndarray], K: np.ndarray,
                         T_ij: np.ndarray, valid_i: np.ndarray | None = None) -> list[tuple[float, int]]:
    """For each depth map (H,W) metres of view i: (sum of |I_i - warp(I_j)| over the pixels valid in every
    warp and the 3 channels, on 0-255; number of such pixels). rgb (H,W,3) in [0,1], K (3,3), T_ij (4,4)
    taking view-i points into view j. valid_i (H,W) bool, optional: only these pixels of view i count."""
    warps = [_inverse_warp(jnp.asarray(rgb_j[None], jnp.float32), jnp.asarray(depth[None, ..., None], jnp.float32),
                          jnp.asarray(K[None], jnp.float32), jnp.asarray(T_ij[None], jnp.float32))
             for depth in depths]
    valid = np.all([np.asarray(v)[0, ..., 0] > 0 for _, v in warps], axis=0)
    if valid_i is not None:
        valid &= np.asarray(valid_i, bool)
    out = []
    for warped, _ in warps:
        error = np.abs(np.asarray(warped)[0] - rgb_i) * 255.0
        out.append((float(error[valid].sum()), int(valid.sum())))
    return out
