"""A real RGB-D frame that the `rpx-benchmark` package ships: RPX's documentation frame of its scene049.

RPX is a real-world robot-perception benchmark (Intel RealSense D435 RGB-D, MIT licence). Its package keeps, among
its documentation images (`rpx_benchmark/guides/assets/`), one frame of scene049 (frame 185, outdoors: a concrete
ledge and brick paving under tree shade, objects, a person's legs) in three files, all 640x480 8-bit RGB PNGs:

- `scene049-rgb.png`: the colour image;
- `scene049-next.png`: the next colour frame of the same sequence (frame 186), the camera moving a little;
- `scene049-depth.png`: frame 185's metric depth, aligned to the colour camera, rendered with matplotlib's viridis
  colour map over NEAR_M..FAR_M (`(viridis((clip(z, near, far) - near) / (far - near)) * 255).astype(uint8)`),
  pixels outside that range or without a measurement black. `decode_colour_depth` reads the depth back exactly:
  each colour is one of viridis's 256 levels, so depth comes back as the centre of its level (1.84 cm wide).

RPX's own depth metric fixes one pinhole calibration for its 640x480 frames, `RPX_K` (f = 615 px, principal
point at the image centre); we take it. Depth's quantisation (at most 0.92 cm off, 0.53 cm RMS) and the D435's own
noise are in the ground truth and in the sparse points alike.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os

import numpy as np

from jaxdc.data import io
from jaxdc.errors import InputDataError

NEAR_M, FAR_M = 0.3, 5.0  # the range the depth image's colour map spans
SHAPE = (480, 640)
RPX_K = np.array([[615.0, 0.0, 320.0], [0.0, 615.0, 240.0], [0.0, 0.0, 1.0]])
FILES = ("scene049-rgb.png", "scene049-next.png", "scene049-depth.png")  # colour, next colour, coloured depth


@dataclasses.dataclass(frozen=True)
class RgbdPair:
    """One RGB-D frame and the colour frame after it, from one camera."""

    rgb: np.ndarray  # (H,W,3) float64 RGB in [0,1]
    next_rgb: np.ndarray  # (H,W,3) float64 RGB in [0,1], the next frame (relative pose unknown)
    depth: np.ndarray  # (H,W) metres of `rgb`'s view, 0 = no measurement
    K: np.ndarray  # (3,3) intrinsics in pixels


def rpx_assets_folder() -> str:
    """The installed `rpx-benchmark`'s `rpx_benchmark/guides/assets/` (found without importing the package)."""
    spec = importlib.util.find_spec("rpx_benchmark")
    if spec is None or not spec.submodule_search_locations:
        raise InputDataError("rpx_benchmark", "rpx-benchmark is not installed: `pip install --no-deps "
                                              "rpx-benchmark==0.3.7` (its wheel ships the frame), or pass the folder "
                                              "of the three files")
    return os.path.join(list(spec.submodule_search_locations)[0], "guides", "assets")


def viridis_levels() -> np.ndarray:
    """(256,3) uint8: the colours the depth image uses, level i for depth in [i, i + 1) / 256 of the range."""
    try:
        import matplotlib
    except ImportError:
        raise InputDataError("matplotlib", "reading a colour-mapped depth image needs matplotlib (its viridis "
                                           "colours): `pip install matplotlib`") from None
    viridis = matplotlib.colormaps["viridis"]
    return (viridis(np.arange(256))[:, :3] * 255).astype(np.uint8)


def _codes(colours: np.ndarray) -> np.ndarray:
    """(..., 3) uint8 colours -> one int64 per colour."""
    return colours.astype(np.int64) @ np.array([1 << 16, 1 << 8, 1], np.int64)


def encode_colour_depth(depth: np.ndarray) -> np.ndarray:
    """(H,W) metres -> (H,W,3) uint8 RGB, as RPX renders its depth images (module docstring): viridis over
    NEAR_M..FAR_M, depth outside that range (0 included) black. For writing frames in this layout."""
    levels = viridis_levels()
    scaled = (np.clip(depth, NEAR_M, FAR_M) - NEAR_M) / (FAR_M - NEAR_M)
    colour = levels[np.clip((scaled * 256).astype(int), 0, 255)]
    colour[(depth < NEAR_M) | (depth > FAR_M)] = 0
    return colour


def decode_colour_depth(colour: np.ndarray, source: str = "depth image") -> np.ndarray:
    """(H,W,3) uint8 RGB of a viridis-rendered depth image -> (H,W) float64 metres, 0 where black.

    A colour that two levels share at 8 bits (viridis has two such pairs) decodes to their mean. Any colour that is
    neither black nor a viridis level is an InputDataError: the image is not what this reader expects (a JPEG, a
    resized copy, another colour map), and guessing would give silently wrong depth.
    """
    levels = viridis_levels()
    centres = NEAR_M + (FAR_M - NEAR_M) * (np.arange(256) + 0.5) / 256
    level_codes = _codes(levels)
    known, first = np.unique(level_codes, return_inverse=True)
    depth_of_code = np.bincount(first, weights=centres) / np.bincount(first)
    pixels = _codes(colour)
    black = pixels == 0
    where = np.clip(np.searchsorted(known, pixels), 0, len(known) - 1)
    matched = known[where] == pixels
    stray = ~(matched | black)
    if np.any(stray):
        y, x = np.argwhere(stray)[0]
        raise InputDataError(source, f"{int(stray.sum())} pixels are neither black nor a viridis colour (the first "
                                     f"at row {y}, column {x}: RGB {tuple(int(c) for c in colour[y, x])}); expected "
                                     "the lossless colour-mapped depth PNG")
    return np.where(matched, depth_of_code[where], 0.0)


def load_rpx_frame(folder: str | os.PathLike) -> RgbdPair:
    """The three FILES in `folder` (the installed package's `rpx_assets_folder()`, or a copy)."""
    folder = os.fspath(folder)
    paths = [os.path.join(folder, name) for name in FILES]
    rgb, next_rgb, coloured = (io.read_rgb(path) for path in paths)
    for path, image in zip(paths, (rgb, next_rgb, coloured)):
        if image.shape[:2] != SHAPE:
            raise InputDataError(path, f"expected {SHAPE[1]}x{SHAPE[0]} pixels (RPX's frames, whose K we take), "
                                       f"got {image.shape[1]}x{image.shape[0]}")
    colour8 = np.round(coloured * 255).astype(np.uint8)
    return RgbdPair(rgb.astype(np.float64), next_rgb.astype(np.float64), decode_colour_depth(colour8, paths[2]),
                    RPX_K.copy())
