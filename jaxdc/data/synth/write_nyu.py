"""The synthetic renderer's scenes written in the NYU-Depth-v2 HDF5 layout, for rehearsing the NYU recipe.

    <root>/train/scene_NNN/<FFFFF>.h5     the training scenes
    <root>/val/scene_NNN/<FFFFF>.h5       the last `test_scenes` scenes: the release's val/ folder, which
                                          `NyuDataset` reads as split "test"

Each file holds what the release's files hold, `rgb` uint8 (3, 480, 640) and `depth` float32 (480, 640) metres
(every pixel valid), plus `cam_to_world` float64 (4, 4), the exact camera-to-world pose, which `NyuDataset`
ignores (it reads no poses) and which lets a test or a pose-accuracy check compare with the truth. Frames are
rendered at 480 x 640 with `nyu.raw_intrinsics()`, the K that the reader's protocol (resize by 1/2, centre crop
228 x 304) maps to exactly the K it assumes, NYU_K, so photometric warps of the read frames are exact.

Adjacent frames are the previous / next file of a scene (`NyuDataset`), so the camera motion between
adjacent frames is the renderer's per-frame motion. `jaxdc poses --config nyu --data <root>` estimates the
pose table from the reader's sparse draws (source sift_pnp); `--source dataset` does not apply (the reader
has no poses).
"""

from __future__ import annotations

import os

import h5py
import numpy as np

from jaxdc.data.nyu import RAW_SHAPE, raw_intrinsics
from jaxdc.data.synth.render import render_sequence
from jaxdc.data.synth.write import checked_test_scenes, scene_seed
from jaxdc.errors import InputDataError


def write_nyu_dataset(out: str | os.PathLike, scenes: int, frames: int, seed: int,
                      test_scenes: int | None = None, style: str = "rooms") -> str:
    """Renders `scenes` scenes of `frames` frames of `style` at 480 x 640 and writes them in the layout above.

    Scene k is `render_sequence(scene_seed(seed, k), ..., style=style)`, as in `render_dataset`; `depth` is the
    true depth in every style (the release's depth is complete: the reader draws its sparse points from it, so a
    sensor model's holes and noise do not apply). The last
    `test_scenes` (default `default_test_scenes(scenes)`) go to val/. Refuses (InputDataError) to overwrite an
    existing .h5 file. Returns the root as a str.
    """
    test_scenes = checked_test_scenes(scenes, frames, test_scenes, "write_nyu_dataset")
    root = os.fspath(out)
    K = raw_intrinsics()
    for scene in range(scenes):
        folder = os.path.join(root, "train" if scene < scenes - test_scenes else "val", f"scene_{scene:03d}")
        paths = [os.path.join(folder, f"{k:05d}.h5") for k in range(frames)]
        existing = next((p for p in paths if os.path.exists(p)), None)
        if existing is not None:
            raise InputDataError(existing, "exists already: choose another output folder")
        sequence = render_sequence(scene_seed(seed, scene), frames, *RAW_SHAPE, K=K, style=style)
        os.makedirs(folder, exist_ok=True)
        for k, path in enumerate(paths):
            rgb = np.clip(np.round(sequence.rgb[k] * 255.0), 0, 255).astype(np.uint8)
            with h5py.File(path, "w") as f:
                f["rgb"] = np.ascontiguousarray(rgb.transpose(2, 0, 1))
                f["depth"] = sequence.depth[k].astype(np.float32)
                f["cam_to_world"] = sequence.cam_to_world[k]
    return root
