"""Reader for NYU-Depth-v2 in the HDF5 release used by sparse-to-dense, NLSPN and GraphCSPN.

Layout: `<root>/<split>/<scene>/<NNNNN>.h5`, each file with `rgb` uint8 (3,480,640) and `depth`
float32 (480,640) metres (0 = hole). The release has `train/<scene>/` and `val/official/` (the 654
test images); split "test" reads `val/` when there is no `test/` folder.

Validation split (`val_scenes` = V > 0): the last V scene folders of `train/` (sorted by name) form split
"val"; split "train" then leaves them out (`jaxdc.data.void.validation_sequences`). The release's own
`val/` folder is the test split, never the validation split.

Protocol (docs/data.md): bilinear resize 480x640 -> 240x320 (cv2.INTER_LINEAR, which at an exact factor
of 1/2 averages each 2x2 block), then the centre crop 228 (rows) x 304 (cols). Depth is resized the
same way but normalised by the resized validity, so holes neither pull valid depth towards 0 nor
create half-depth pixels: a pixel is valid where any of its 2x2 block is, and holds the mean of the
valid ones. K is the protocol's fixed matrix (fx 259.43, fy 259.73, cx 154.79, cy 120.87).

Sparse depth: exactly `num_sparse` pixels drawn uniformly from gt > 1e-4 (`sparse.sample_uniform`),
from `np.random.default_rng((seed, i))` for image i unless the caller passes a Generator (the training
pipeline passes one that changes with the epoch). The test draws are therefore fixed per image.

Adjacent frames: the previous / next file (by file number) in the same scene folder, with the clipping
rule of `jaxdc.data.void.adjacent_table`.
"""

from __future__ import annotations

import glob
import os
from collections.abc import Sequence

import cv2
import h5py
import numpy as np

from jaxdc.data import io
from jaxdc.data.sparse import sample_uniform
from jaxdc.data.void import SequenceFrames, adjacent_table, split_source, validation_sequences
from jaxdc.errors import InputDataError

RAW_SHAPE = (480, 640)  # (rows, cols) of the stored frames
RESIZED_SHAPE = (240, 320)  # after the bilinear half-resolution resize
CROP_SHAPE = (228, 304)  # centre crop of the protocol
MIN_DEPTH = 1e-4  # gt > MIN_DEPTH is a valid pixel (protocol)
_EXPECTED = {"rgb": ((3,) + RAW_SHAPE, np.uint8), "depth": (RAW_SHAPE, np.float32)}  # key -> (shape, dtype)
# The protocol's K for the 228x304 crop, in pixels. (It halves the full-resolution principal point without
# the half-pixel shift of our pixel-centre convention, a 0.25 px difference; kept for comparable numbers.)
NYU_FX, NYU_FY, NYU_CX, NYU_CY = 259.43, 259.73, 154.79, 120.87
NYU_K = np.array([[NYU_FX, 0.0, NYU_CX], [0.0, NYU_FY, NYU_CY], [0.0, 0.0, 1.0]], np.float32)


def raw_intrinsics() -> np.ndarray:
    """(3,3) float64: the K of a stored 480x640 frame that the protocol (resize by 1/2, centre crop) maps to
    exactly NYU_K in our pixel-centre convention: f = 2 f_crop, c = 2 (c_crop + offset + 0.5) - 0.5. What
    frames written for this reader must be rendered with (`jaxdc.data.synth.write_nyu`)."""
    top = (RESIZED_SHAPE[0] - CROP_SHAPE[0]) // 2
    left = (RESIZED_SHAPE[1] - CROP_SHAPE[1]) // 2
    return np.array([[2 * NYU_FX, 0.0, 2 * (NYU_CX + left + 0.5) - 0.5],
                     [0.0, 2 * NYU_FY, 2 * (NYU_CY + top + 0.5) - 0.5],
                     [0.0, 0.0, 1.0]])


def _frame_number(path: str) -> tuple[int, str]:
    stem = os.path.splitext(os.path.basename(path))[0]
    return (int(stem), stem) if stem.isdigit() else (-1, stem)


def _crop(image: np.ndarray) -> np.ndarray:
    top = (RESIZED_SHAPE[0] - CROP_SHAPE[0]) // 2
    left = (RESIZED_SHAPE[1] - CROP_SHAPE[1]) // 2
    return image[top:top + CROP_SHAPE[0], left:left + CROP_SHAPE[1]]


def _resize(image: np.ndarray) -> np.ndarray:
    return cv2.resize(image, (RESIZED_SHAPE[1], RESIZED_SHAPE[0]), interpolation=cv2.INTER_LINEAR)


class NyuDataset(SequenceFrames):
    """One split of the NYU HDF5 release, cropped to the protocol's 228x304 frames.

    `load(i)` returns rgb (228,304,3) float32 in [0,1], sparse (228,304,1) float32 metres with exactly
    num_sparse points (fewer only if the image has fewer valid pixels), validity (228,304,1) = sparse > 0,
    gt (228,304,1) float32 metres, K (3,3) float32, cam_to_world None.
    """

    def __init__(self, root: str | os.PathLike, split: str, num_sparse: int = 500, seed: int = 0,
                 adjacent_offsets: Sequence[int] = (-1, 1), val_scenes: int = 0):
        self.root = os.path.abspath(os.fspath(root))
        self.split = split
        self.num_sparse = int(num_sparse)
        self.seed = int(seed)
        self.adjacent_offsets = tuple(int(o) for o in adjacent_offsets)
        folder = os.path.join(self.root, split_source(split, val_scenes, self.root))
        if split == "test" and not os.path.isdir(folder):
            folder = os.path.join(self.root, "val")  # the release stores its test set as val/official
        if not os.path.isdir(folder):
            raise InputDataError(folder, "NYU split folder not found (expected <root>/<split>/<scene>/*.h5)")
        self._paths: list[str] = []
        scene_of: list[str] = []  # frame -> its scene folder (adjacency stays within a scene)
        scenes = sorted(d for d in os.listdir(folder) if os.path.isdir(os.path.join(folder, d)))
        if os.path.basename(folder) == "train" and (split == "val" or val_scenes > 0):
            held = validation_sequences(scenes, val_scenes, folder)
            scenes = [scene for scene in scenes if (scene in held) == (split == "val")]
        for scene in scenes:
            files = sorted(glob.glob(os.path.join(folder, scene, "*.h5")), key=_frame_number)
            self._paths += files
            scene_of += [scene] * len(files)
        if not self._paths:
            raise InputDataError(folder, "no .h5 files found in <split>/<scene>/ folders")
        self._keys = [f"{scene}/{_frame_number(p)[1]}" for scene, p in zip(scene_of, self._paths)]
        # adjacent frames: the previous / next files of the scene (files numbered in steps of 5 raw frames)
        self._adjacent = adjacent_table(scene_of, self.adjacent_offsets, folder)

    def image_path(self, i: int) -> str:
        """Path of frame i's .h5 file (what error messages about frame i name)."""
        return self._paths[i]

    def source_files(self, i: int) -> tuple[str, ...]:
        """The files a pose of frame i is computed from: its .h5 file (image and the depth sparse points are
        drawn from)."""
        return (self._paths[i],)

    def intrinsics(self, i: int) -> np.ndarray:
        """The protocol's K (the same for every frame): (3,3) float32."""
        del i
        return NYU_K.copy()

    def _read(self, i: int, keys: Sequence[str]) -> dict[str, np.ndarray]:
        """The named datasets of file i, checked against the release's shapes and dtypes."""
        path = self._paths[i]
        arrays = {}
        try:
            with h5py.File(path, "r") as f:
                for key in keys:
                    if not isinstance(f.get(key), h5py.Dataset):  # absent, or a group of that name
                        raise InputDataError(path, f"HDF5 file has no {key!r} dataset (keys: {sorted(f.keys())})")
                    arrays[key] = f[key][()]
        except InputDataError:
            raise
        except (OSError, KeyError, ValueError) as e:  # truncated, not HDF5, unreadable dataset
            raise InputDataError(path, f"cannot read the HDF5 file: {e}") from e
        for key, array in arrays.items():
            shape, dtype = _EXPECTED[key]
            if array.shape != shape:
                raise InputDataError(path, f"{key!r} has shape {array.shape}, expected {shape}")
            if array.dtype != dtype:
                raise InputDataError(path, f"{key!r} has dtype {array.dtype}, expected {np.dtype(dtype)}")
        if "depth" in arrays:
            arrays["depth"] = io.check_depth(arrays["depth"], f"{path}:depth")
        return arrays

    def load_rgb(self, i: int) -> np.ndarray:
        """Frame i's image only: (228,304,3) float32 in [0,1]."""
        return _process_rgb(self._read(i, ("rgb",))["rgb"])

    def load(self, i: int, rng: np.random.Generator | None = None) -> dict:
        """Frame i as numpy arrays (class docstring); sparse draws from `rng` or the per-image seed."""
        arrays = self._read(i, ("rgb", "depth"))
        gt = _process_depth(arrays["depth"])
        if rng is None:
            rng = np.random.default_rng((self.seed, i))
        sparse = sample_uniform(np.where(gt > MIN_DEPTH, gt, 0.0), self.num_sparse, rng,
                                source=f"{self._paths[i]}:depth")
        return {
            "rgb": _process_rgb(arrays["rgb"]),
            "sparse": sparse[..., None],
            "validity": (sparse > 0).astype(np.float32)[..., None],
            "gt": gt[..., None],
            "K": self.intrinsics(i),
            "cam_to_world": None,
        }


def _process_rgb(rgb: np.ndarray) -> np.ndarray:
    """(3,480,640) uint8 -> (228,304,3) float32 in [0,1]: resize, then centre crop."""
    rgb = np.ascontiguousarray(rgb.transpose(1, 2, 0)).astype(np.float32) / 255.0
    return _crop(_resize(rgb))


def _process_depth(depth: np.ndarray) -> np.ndarray:
    """(480,640) metres -> (228,304) float32 metres, 0 = hole: validity-normalised resize, then crop."""
    valid = (depth > MIN_DEPTH).astype(np.float32)
    weight = _resize(valid)
    resized = np.where(weight > 0, _resize(depth * valid) / np.maximum(weight, 1e-12), 0.0)
    return _crop(resized.astype(np.float32))
