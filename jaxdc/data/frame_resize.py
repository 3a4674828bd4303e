"""One real frame at another size: crop to the target's aspect about the centre, resize colour and depth, and
move K with them (the real-frame benchmarks evaluate a frame at the models' training size and at NYU's)."""

from __future__ import annotations

import cv2
import numpy as np


def crop_window(shape: tuple[int, int], height: int, width: int, right_margin: int = 0
                ) -> tuple[int, int, int, int]:
    """(y0, x0, crop_h, crop_w): the largest window of aspect width/height about the centre of `shape`, moved
    left where needed to leave `right_margin` columns on its right."""
    h, w = shape
    usable = w - right_margin
    if usable * height > h * width:
        crop_h, crop_w = h, int(round(h * width / height))
    else:
        crop_h, crop_w = int(round(usable * height / width)), usable
    return (h - crop_h) // 2, min((w - crop_w) // 2, usable - crop_w), crop_h, crop_w


def frame_at_size(images: list[np.ndarray], depth: np.ndarray, K: np.ndarray, height: int, width: int,
                  right_margin: int = 0) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Images (h,w,3), depth (h,w) metres and K cropped to `crop_window` and resized to (height, width).

    Colour is area-averaged; depth takes the source pixel nearest each output pixel's centre (a sensor samples,
    it does not average across an edge); K (pixel centres at integer coordinates) follows both. right_margin:
    columns the crop must leave on the right (`right_in_left_camera`'s blank ones: ceil(doffs)).
    """
    y0, x0, crop_h, crop_w = crop_window(depth.shape, height, width, right_margin)
    scale_y, scale_x = height / crop_h, width / crop_w
    resized = [cv2.resize(image[y0:y0 + crop_h, x0:x0 + crop_w], (width, height), interpolation=cv2.INTER_AREA)
               for image in images]
    rows = y0 + np.floor((np.arange(height) + 0.5) / scale_y).astype(int)
    cols = x0 + np.floor((np.arange(width) + 0.5) / scale_x).astype(int)
    K_new = np.array(K, np.float64)
    K_new[0] = [K[0, 0] * scale_x, 0.0, (K[0, 2] - x0 + 0.5) * scale_x - 0.5]
    K_new[1] = [0.0, K[1, 1] * scale_y, (K[1, 2] - y0 + 0.5) * scale_y - 0.5]
    return resized, depth[np.ix_(rows, cols)], K_new
