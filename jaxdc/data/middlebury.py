"""Real RGB-D frames from rectified stereo with ground-truth disparity: the Middlebury 2014 layout, and the one
scene of it that scikit-image ships.

Two layouts of one scene folder are read:
- Middlebury 2014 (as its site ships a scene): `im0.png` (left), `im1.png` (right), `disp0.pfm` (the left
  view's disparity, inf = no ground truth) and `calib.txt` ("cam0=[f 0 cx; 0 f cy; 0 0 1]", "doffs=",
  "baseline=" in mm, "width=", "height=", one per line).
- scikit-image's copy of "Motorcycle" (`skimage/data/`): `motorcycle_left.png`, `motorcycle_right.png`,
  `motorcycle_disp.npz` (inf or NaN = none), 4x downsampled, with the calibration its `stereo_motorcycle`
  documents (`SKIMAGE_MOTORCYCLE`).

Geometry: the views are rectified; the right camera sits `baseline` metres along the left camera's +x with the
same f and cy, its principal point `doffs` pixels further right (cx1 = cx0 + doffs). A left pixel at disparity
d (= x_left - x_right) has depth Z = f * baseline / (d + doffs). `right_in_left_camera` resamples the right
image by doffs so that it shares the left K; then the relative pose left -> right is a translation by
-baseline in x, which `jaxdc.geometry.sampling.inverse_warp` takes with that K.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import re

import cv2
import numpy as np

from jaxdc.data import io
from jaxdc.data.frame_resize import frame_at_size
from jaxdc.errors import InputDataError


@dataclasses.dataclass(frozen=True)
class StereoCalibration:
    """A rectified pair's calibration, in pixels of the stored images and metres."""

    focal_px: float  # f of both cameras
    cx_px: float  # the left camera's principal point
    cy_px: float
    doffs_px: float  # cx of the right camera minus cx of the left
    baseline_m: float  # the right camera's offset along the left camera's +x

    def K(self) -> np.ndarray:
        """(3,3) intrinsics of the left view."""
        return np.array([[self.focal_px, 0.0, self.cx_px], [0.0, self.focal_px, self.cy_px], [0.0, 0.0, 1.0]])


@dataclasses.dataclass(frozen=True)
class StereoFrame:
    """One scene: the left view's colour and true depth, the right view's colour, the calibration."""

    left: np.ndarray  # (H,W,3) float64 RGB in [0,1]
    right: np.ndarray  # (H,W,3) float64 RGB in [0,1]
    depth: np.ndarray  # (H,W) metres of the left view, 0 = no ground truth
    calibration: StereoCalibration


# scikit-image's calibration of its downsampled Motorcycle files (Middlebury 2014 calib.txt / 4).
SKIMAGE_MOTORCYCLE = StereoCalibration(focal_px=994.978, cx_px=311.193, cy_px=254.877, doffs_px=31.086,
                                       baseline_m=0.193001)
SKIMAGE_SHAPE = (500, 741)
SKIMAGE_FILES = ("motorcycle_left.png", "motorcycle_right.png", "motorcycle_disp.npz")
MIDDLEBURY_FILES = ("im0.png", "im1.png", "disp0.pfm", "calib.txt")


def skimage_data_folder() -> str:
    """The `skimage/data/` folder of the installed scikit-image (found without importing it)."""
    spec = importlib.util.find_spec("skimage")
    if spec is None or not spec.submodule_search_locations:
        raise InputDataError("skimage", "scikit-image is not installed: `pip install scikit-image` (its wheel "
                                        "ships the Motorcycle files), or pass the folder of a scene")
    return os.path.join(list(spec.submodule_search_locations)[0], "data")


def disparity_to_depth(disparity: np.ndarray, calibration: StereoCalibration, source: str = "disparity"
                       ) -> np.ndarray:
    """(H,W) disparity in pixels -> depth in metres, 0 where the disparity is inf or NaN (no ground truth)."""
    disparity = np.asarray(disparity, np.float64)
    known = np.isfinite(disparity)
    if np.any(disparity[known] + calibration.doffs_px <= 0):
        raise InputDataError(source, f"disparity + doffs ({calibration.doffs_px} px) must be positive where the "
                                     f"disparity is finite; the smallest is {float(np.min(disparity[known])):.3f} px")
    shift = np.where(known, disparity + calibration.doffs_px, 1.0)
    return np.where(known, calibration.baseline_m * calibration.focal_px / shift, 0.0)


def read_pfm(path: str | os.PathLike) -> np.ndarray:
    """A one-channel PFM image ("Pf" header) as (H,W) float32, top row first (PFM stores bottom row first)."""
    data = io.read_bytes(path)
    header = re.match(rb"Pf\s+(\d+)\s+(\d+)\s+(-?[\d.eE+-]+)\s", data)
    if header is None:
        raise InputDataError(path, "not a one-channel PFM file (expected the header 'Pf', width, height, scale)")
    width, height, scale = int(header.group(1)), int(header.group(2)), float(header.group(3))
    body = data[header.end():]
    if len(body) != 4 * width * height or scale == 0:
        raise InputDataError(path, f"{len(body)} bytes of pixels for {width}x{height} float32 values "
                                   f"({4 * width * height} expected), scale {scale}")
    values = np.frombuffer(body, "<f4" if scale < 0 else ">f4").reshape(height, width)
    return np.flipud(values).astype(np.float32)


def read_calibration(path: str | os.PathLike) -> tuple[StereoCalibration, tuple[int, int]]:
    """(calibration, (height, width)) from a Middlebury 2014 calib.txt."""
    if not os.path.isfile(path):
        raise InputDataError(path, "file not found")
    fields = {}
    with open(path) as f:
        for line in f:
            if "=" in line:
                key, value = line.split("=", 1)
                fields[key.strip()] = value.strip()
    missing = [k for k in ("cam0", "cam1", "doffs", "baseline", "width", "height") if k not in fields]
    if missing:
        raise InputDataError(path, f"missing {', '.join(missing)} (a Middlebury 2014 calib.txt has them)")
    try:
        cams = [np.array([float(v) for v in re.split(r"[\s;]+", fields[c].strip("[] "))]).reshape(3, 3)
                for c in ("cam0", "cam1")]
        doffs, baseline_mm = float(fields["doffs"]), float(fields["baseline"])
        shape = (int(fields["height"]), int(fields["width"]))
    except ValueError as error:
        raise InputDataError(path, f"unreadable calibration ({error})") from None
    K0 = io.check_intrinsics(cams[0], f"{path}: cam0")
    if abs(cams[1][0, 2] - K0[0, 2] - doffs) > 1e-3 or abs(cams[1][0, 0] - K0[0, 0]) > 1e-6:
        raise InputDataError(path, "cam1 must be cam0 with its cx moved by doffs (a rectified pair)")
    if baseline_mm <= 0:
        raise InputDataError(path, f"baseline must be positive, got {baseline_mm}")
    return StereoCalibration(float(K0[0, 0]), float(K0[0, 2]), float(K0[1, 2]), doffs, baseline_mm / 1000.0), shape


def _colour(path: str, shape: tuple[int, int]) -> np.ndarray:
    rgb = io.read_rgb(path).astype(np.float64)
    if rgb.shape[:2] != shape:
        raise InputDataError(path, f"expected a {shape[0]}x{shape[1]} colour image, got shape {rgb.shape[:2]}")
    return rgb


def _frame(folder: str, names: tuple[str, str, str], disparity: np.ndarray, calibration: StereoCalibration,
           shape: tuple[int, int]) -> StereoFrame:
    disparity_path = os.path.join(folder, names[2])
    if disparity.shape != shape:
        raise InputDataError(disparity_path, f"expected a {shape} disparity, got shape {disparity.shape}")
    left, right = (_colour(os.path.join(folder, name), shape) for name in names[:2])
    return StereoFrame(left, right, disparity_to_depth(disparity, calibration, disparity_path), calibration)


def load_skimage_motorcycle(folder: str | os.PathLike) -> StereoFrame:
    """scikit-image's Motorcycle files in `folder` (its `skimage/data/`, or a copy)."""
    folder = os.fspath(folder)
    path = os.path.join(folder, SKIMAGE_FILES[2])
    if not os.path.isfile(path):
        raise InputDataError(path, "file not found (scikit-image's Motorcycle frame)")
    try:
        with np.load(path) as stored:
            disparity = stored[stored.files[0]]
    except (OSError, ValueError, IndexError) as error:
        raise InputDataError(path, f"not a disparity .npz ({error})") from None
    return _frame(folder, SKIMAGE_FILES, disparity, SKIMAGE_MOTORCYCLE, SKIMAGE_SHAPE)


def load_middlebury_scene(folder: str | os.PathLike) -> StereoFrame:
    """One scene folder of the Middlebury 2014 layout (module docstring)."""
    folder = os.fspath(folder)
    calibration, shape = read_calibration(os.path.join(folder, MIDDLEBURY_FILES[3]))
    disparity = read_pfm(os.path.join(folder, MIDDLEBURY_FILES[2]))
    return _frame(folder, MIDDLEBURY_FILES[:3], disparity, calibration, shape)


def load_stereo_frame(folder: str | os.PathLike) -> StereoFrame:
    """A Middlebury 2014 scene folder if it has calib.txt, else scikit-image's Motorcycle files."""
    if os.path.isfile(os.path.join(folder, MIDDLEBURY_FILES[3])):
        return load_middlebury_scene(folder)
    return load_skimage_motorcycle(folder)


def right_in_left_camera(frame: StereoFrame) -> np.ndarray:
    """The right image resampled (bilinear) by doffs pixels in x, so that it shares the left view's K.

    The last ceil(doffs) columns have no source and are 0: crop them away
    (`jaxdc.data.frame_resize.frame_at_size`'s right_margin).
    """
    h, w = frame.right.shape[:2]
    shift = np.float32([[1, 0, frame.calibration.doffs_px], [0, 1, 0]])
    return cv2.warpAffine(frame.right, shift, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def pair_at_size(frame: StereoFrame, height: int, width: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(left, right moved into the left camera, left depth, K) of `frame` at (height, width) by
    `jaxdc.data.frame_resize.frame_at_size`, the crop keeping clear of the right view's blank columns."""
    margin = int(np.ceil(frame.calibration.doffs_px))
    (left, right), depth, K = frame_at_size([frame.left, right_in_left_camera(frame)], frame.depth,
                                            frame.calibration.K(), height, width, right_margin=margin)
    return left, right, depth, K


def left_to_right(calibration: StereoCalibration) -> np.ndarray:
    """(4,4) transform of left-camera points into the right camera (for `right_in_left_camera`'s image)."""
    T = np.eye(4)
    T[0, 3] = -calibration.baseline_m
    return T
