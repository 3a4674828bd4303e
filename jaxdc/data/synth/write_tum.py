"""The synthetic renderer's scenes written as TUM RGB-D sequences: a stand-in for a user's own capture.

    <root>/train/scene_NNN/{rgb.txt, depth.txt, groundtruth.txt, K.txt, rgb/, depth/}   the training scenes
    <root>/test/scene_NNN/...                                                          the last `test_scenes`

Each sequence is what `jaxdc.data.tum.write_sequence` writes (the format is in `jaxdc.data.tum`): colour,
16-bit depth at 1/5000 m, the camera-to-world poses and K. The depth is the sensor's where the style has a
sensor model (`furnished`: noise and holes, as a real capture has), else the true depth (`rooms`). It is
the data of the README's worked example of fine-tuning the shipped model on an unlabelled sequence.
"""

from __future__ import annotations

import os

from jaxdc.data.synth.render import render_sequence
from jaxdc.data.synth.write import checked_test_scenes, scene_seed
from jaxdc.data.tum import write_sequence
from jaxdc.errors import InputDataError


def write_tum_dataset(out: str | os.PathLike, scenes: int, frames: int, height: int, width: int, seed: int,
                      test_scenes: int | None = None, style: str = "rooms") -> str:
    """Renders `scenes` scenes of `frames` frames (height x width pixels) and writes them in the layout above.

    Scene k is `render_sequence(scene_seed(seed, k), ..., style=style)`, as in `render_dataset`; the last
    `test_scenes` (default `default_test_scenes(scenes)`) go to test/. Refuses (InputDataError) to write
    into an existing sequence folder. Returns the root as a str.
    """
    test_scenes = checked_test_scenes(scenes, frames, test_scenes, "write_tum_dataset")
    root = os.fspath(out)
    for scene in range(scenes):
        folder = os.path.join(root, "train" if scene < scenes - test_scenes else "test", f"scene_{scene:03d}")
        if os.path.exists(folder):
            raise InputDataError(folder, "exists already: choose another output folder")
        sequence = render_sequence(scene_seed(seed, scene), frames, height, width, style=style)
        depth = sequence.depth if sequence.sensor_depth is None else sequence.sensor_depth
        write_sequence(folder, sequence.rgb, depth, sequence.cam_to_world, sequence.K)
    return root
