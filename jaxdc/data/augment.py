"""K-consistent geometric augmentation and colour jitter, applied identically to a frame and its adjacent frames.

A training sample here is a dict of numpy arrays:
    rgb (H,W,3) float32 [0,1], sparse (H,W,1) metres, gt (H,W,1) metres, K (3,3),
    rgb_adj (J,H,W,3), pose (J,4,4) T_ij (camera i -> camera j).
Other keys pass through unchanged. Every geometric operation updates K exactly for the pixel-centre
convention (pixel centres at integer coordinates):
- resize by (sx, sy): u' = (u + 0.5) * sx - 0.5, so fx' = fx * sx, cx' = (cx + 0.5) * sx - 0.5 (same in y);
- crop at (top, left): cx' = cx - left, cy' = cy - top;
- horizontal flip of a width-W image: u' = W - 1 - u, so cx' = W - 1 - cx. The flipped image is what a
  mirrored camera sees: camera coordinates become F X with F = diag(-1, 1, 1), and every relative pose
  becomes T_ij' = F T_ij F (F = diag(-1, 1, 1, 1)), because the adjacent frames are flipped too.

How each map is resampled (no depth value is ever invented):
- images: bilinear (cv2.INTER_LINEAR, which uses the same pixel-centre convention);
- sparse depth: every sparse point moves to the pixel nearest to its scaled centre, keeping its depth
  (where several land on one pixel the nearest surface, the minimum depth, wins); the number of points
  is unchanged by upscaling, and only collisions remove points when downscaling. So a zoom followed by
  a crop of the original size keeps ~1/s^2 of the points: the sparse input of training gets sparser than
  that of the test. This is why `DataConfig.scale_range` defaults to no zoom (docs/evaluation.md,
  "Results on the synthetic data");
- dense gt: nearest neighbour with the pixel-centre convention (each output pixel copies the input pixel
  containing its centre), so holes stay holes and no mixed depths appear at edges.

Colour jitter draws one brightness, contrast and saturation factor per sample and applies the same
per-pixel function to every frame: x -> b x; then (x - m) c + m with m the mean grey level of the
reference frame after brightness (one m for all frames, so equal colours stay equal across frames);
then g + s (x - g) with g the pixel's grey level; clipped to [0, 1] at the end.
"""

from __future__ import annotations

import cv2
import numpy as np

from jaxdc.data.config import DataConfig

_MIRROR = np.diag([-1.0, 1.0, 1.0, 1.0])  # F: camera coordinates of the mirrored camera
_GREY = np.array([0.299, 0.587, 0.114], np.float32)  # ITU-R 601 luma weights for RGB


def _image_shape(sample: dict) -> tuple[int, int]:
    return sample["rgb"].shape[0], sample["rgb"].shape[1]


def _resize_rgb(image: np.ndarray, height: int, width: int) -> np.ndarray:
    return cv2.resize(image, (width, height), interpolation=cv2.INTER_LINEAR)


def _resize_sparse(sparse: np.ndarray, sx: float, sy: float, height: int, width: int) -> np.ndarray:
    """Moves each sparse point of (H,W,1) to its nearest pixel in the (height,width) image."""
    v, u = np.nonzero(sparse[..., 0] > 0)
    depth = sparse[v, u, 0]
    u_new = np.floor((u + 0.5) * sx - 0.5 + 0.5).astype(np.int64)
    v_new = np.floor((v + 0.5) * sy - 0.5 + 0.5).astype(np.int64)
    inside = (u_new >= 0) & (u_new < width) & (v_new >= 0) & (v_new < height)
    out = np.full((height, width), np.inf, np.float32)
    np.minimum.at(out, (v_new[inside], u_new[inside]), depth[inside])
    out[np.isinf(out)] = 0.0
    return out[..., None]


def _resize_nearest(depth: np.ndarray, sx: float, sy: float, height: int, width: int) -> np.ndarray:
    """Nearest neighbour, pixel-centre convention: output pixel (v',u') copies input pixel floor((u'+0.5)/sx)."""
    rows = np.clip(np.floor((np.arange(height) + 0.5) / sy).astype(np.int64), 0, depth.shape[0] - 1)
    cols = np.clip(np.floor((np.arange(width) + 0.5) / sx).astype(np.int64), 0, depth.shape[1] - 1)
    return depth[rows[:, None], cols[None, :]]


def resize(sample: dict, height: int, width: int) -> dict:
    """Resizes every map of the sample to (height, width) and scales K accordingly (module docstring)."""
    in_height, in_width = _image_shape(sample)
    if (height, width) == (in_height, in_width):
        return dict(sample)
    sx, sy = width / in_width, height / in_height
    out = dict(sample)
    out["rgb"] = _resize_rgb(sample["rgb"], height, width)
    if "rgb_adj" in sample:
        adjacent = np.empty((len(sample["rgb_adj"]), height, width, 3), np.float32)
        for k, image in enumerate(sample["rgb_adj"]):
            adjacent[k] = _resize_rgb(image, height, width)
        out["rgb_adj"] = adjacent
    out["sparse"] = _resize_sparse(sample["sparse"], sx, sy, height, width)
    if "gt" in sample:
        out["gt"] = _resize_nearest(sample["gt"], sx, sy, height, width)
    K = np.array(sample["K"], np.float64)
    K[0, 0] *= sx
    K[1, 1] *= sy
    K[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    K[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    out["K"] = K.astype(np.float32)
    return out


def crop(sample: dict, top: int, left: int, height: int, width: int) -> dict:
    """Crops rows top:top+height and columns left:left+width of every map; shifts the principal point."""
    in_height, in_width = _image_shape(sample)
    if not (0 <= top and top + height <= in_height and 0 <= left and left + width <= in_width):
        raise ValueError(f"crop ({top},{left},{height},{width}) outside the {in_height}x{in_width} image")
    rows, cols = slice(top, top + height), slice(left, left + width)
    out = dict(sample)
    for key in ("rgb", "sparse", "gt"):
        if key in sample:
            out[key] = sample[key][rows, cols]
    if "rgb_adj" in sample:
        out["rgb_adj"] = sample["rgb_adj"][:, rows, cols]
    K = np.array(sample["K"], np.float64)
    K[0, 2] -= left
    K[1, 2] -= top
    out["K"] = K.astype(np.float32)
    return out


def centre_crop(sample: dict, height: int, width: int) -> dict:
    """The centred (height, width) crop (what unaugmented samples use)."""
    in_height, in_width = _image_shape(sample)
    if height > in_height or width > in_width:
        raise ValueError(f"crop {height}x{width} is larger than the {in_height}x{in_width} image")
    return crop(sample, (in_height - height) // 2, (in_width - width) // 2, height, width)


def flip(sample: dict) -> dict:
    """Horizontal flip of every map: cx -> W-1-cx, and T_ij -> F T_ij F for every adjacent pose."""
    _, in_width = _image_shape(sample)
    out = dict(sample)
    for key in ("rgb", "sparse", "gt"):
        if key in sample:
            out[key] = np.ascontiguousarray(sample[key][:, ::-1])
    if "rgb_adj" in sample:
        out["rgb_adj"] = np.ascontiguousarray(sample["rgb_adj"][:, :, ::-1])
    K = np.array(sample["K"], np.float64)
    K[0, 2] = in_width - 1 - K[0, 2]
    out["K"] = K.astype(np.float32)
    if "pose" in sample:
        pose = np.asarray(sample["pose"], np.float64)
        out["pose"] = (_MIRROR @ pose @ _MIRROR).astype(sample["pose"].dtype)
    return out


def jitter_colour(sample: dict, brightness: float, contrast: float, saturation: float) -> dict:
    """Applies the same colour map (module docstring) to rgb and every rgb_adj frame; factors 1 = identity."""
    reference = sample["rgb"].astype(np.float32) * np.float32(brightness)
    mean_grey = np.float32(np.mean(reference @ _GREY))

    def transform(image: np.ndarray) -> np.ndarray:
        x = image.astype(np.float32) * np.float32(brightness)
        x = (x - mean_grey) * np.float32(contrast) + mean_grey
        grey = (x @ _GREY)[..., None]
        x = grey + np.float32(saturation) * (x - grey)
        return np.clip(x, 0.0, 1.0).astype(np.float32)

    out = dict(sample)
    out["rgb"] = transform(sample["rgb"])
    if "rgb_adj" in sample:
        out["rgb_adj"] = transform(sample["rgb_adj"])
    return out


def augment(sample: dict, rng: np.random.Generator, height: int, width: int, config: DataConfig) -> dict:
    """Random scale, random (height, width) crop, horizontal flip and colour jitter, drawn from `rng`.

    The scale is drawn uniformly from config.scale_range and raised where needed so that the scaled
    image still covers the crop. Returns a sample whose maps are (height, width).
    """
    in_height, in_width = _image_shape(sample)
    low, high = config.scale_range
    scale = max(float(rng.uniform(low, high)), height / in_height, width / in_width)
    new_height = max(height, int(round(in_height * scale)))
    new_width = max(width, int(round(in_width * scale)))
    out = resize(sample, new_height, new_width)
    top = int(rng.integers(0, new_height - height + 1))
    left = int(rng.integers(0, new_width - width + 1))
    out = crop(out, top, left, height, width)
    if rng.uniform() < config.flip_prob:
        out = flip(out)
    factors = [float(rng.uniform(1.0 - amount, 1.0 + amount))
               for amount in (config.brightness, config.contrast, config.saturation)]
    return jitter_colour(out, *factors)
