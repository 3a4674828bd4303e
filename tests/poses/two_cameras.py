"""A frame of a rendered sequence as a second camera (other intrinsics) sees it, for the two-camera tests.

A plain module (not conftest.py): the pose tests import it by name, as tests/train imports tiny_setup.
"""

from __future__ import annotations

import numpy as np

from jaxdc.data.synth import render_sequence


def other_camera_frame(seed: int, frames: int, k: int, height: int, width: int,
                       zoom: float = 1.1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame k of `render_sequence(seed, frames, height, width)` seen by a camera with `zoom` times the
    focal length: the same scene and trajectory rendered zoom times larger, centre-cropped to height x width.

    Returns rgb (height,width,3), depth (height,width) metres and that camera's K (3,3): the larger
    render's K with the principal point shifted by the crop.
    """
    big = render_sequence(seed, frames, round(height * zoom), round(width * zoom))
    top, left = (big.rgb.shape[1] - height) // 2, (big.rgb.shape[2] - width) // 2
    K = big.K.copy()
    K[0, 2] -= left
    K[1, 2] -= top
    return (big.rgb[k, top:top + height, left:left + width], big.depth[k, top:top + height, left:left + width], K)
