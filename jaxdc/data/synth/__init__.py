"""Procedural synthetic RGB-D sequences: exact depth, exact poses, SIFT-friendly textures, in the VOID layout.

Two scene styles (`STYLES`): "rooms" (the default) and "furnished". scene.py samples a rooms scene (room,
boxes, texture parameters, camera trajectory, K); furnished.py a furnished one (furniture.py builds its
items from the primitives of primitives.py; sensor.py is its Kinect-like sensor); textures.py evaluates
the procedural textures; render.py ray-casts either style (`render_sequence`); write.py writes a dataset
of such sequences with its sparse variants in the VOID layout (`render_dataset`); write_nyu.py writes
rooms-style sequences in the NYU HDF5 layout instead (`write_nyu_dataset`), write_tum.py either style as TUM
RGB-D sequences (`write_tum_dataset`). The public names are re-exported here.
"""

from jaxdc.data.synth.render import STYLES, SyntheticSequence, render_sequence
from jaxdc.data.synth.scene import nyu_intrinsics
from jaxdc.data.synth.write import (DEFAULT_VARIANT, SPARSE_VARIANTS, default_test_scenes, render_dataset,
                                    scene_seed, variant_list_name)
from jaxdc.data.synth.write_nyu import write_nyu_dataset
from jaxdc.data.synth.write_tum import write_tum_dataset
from jaxdc.data.void_layout import VALIDITY_VALUE

__all__ = ["DEFAULT_VARIANT", "SPARSE_VARIANTS", "STYLES", "VALIDITY_VALUE", "SyntheticSequence",
           "default_test_scenes", "nyu_intrinsics", "render_dataset", "render_sequence", "scene_seed",
           "variant_list_name", "write_nyu_dataset",
           "write_tum_dataset"]
