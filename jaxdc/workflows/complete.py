"""`jaxdc complete`: dense depth for one image from a trained checkpoint.

Inputs: an 8-bit RGB PNG/JPEG, a 16-bit sparse depth PNG of the same size (metres x 256, 0 = no
value; the VOID/KITTI format), a 3x3 intrinsics text file. Outputs in the `--out` folder:

- `depth.png`: 16-bit PNG, metres x 256 (same format as the input sparse map);
- `depth_colour.png`: colour-mapped depth (near = warm), for looking at;
- `cloud.ply`: the prediction back-projected with K, coloured by the RGB image (binary PLY, metres).

Any image size works (the network pads internally); K must be the intrinsics of these images.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from jaxdc.data.io import DEPTH_SCALE, read_depth, read_intrinsics, read_rgb
from jaxdc.errors import InputDataError
from jaxdc.eval.figures import colourise_depth
from jaxdc.eval.pointcloud import depth_to_points, write_ply


def complete_depth(forward, rgb: np.ndarray, sparse: np.ndarray, K: np.ndarray) -> np.ndarray:
    """One image through a network.

    Args:
      forward: `jaxdc.eval.evaluate.make_forward(model)`.
      rgb: (H,W,3) float32 in [0,1]; sparse: (H,W) metres, 0 = none; K: (3,3).
    Returns: (H,W) float32 metres, the final propagated depth.
    """
    _, final = forward(rgb[None].astype(np.float32), sparse[None, ..., None].astype(np.float32),
                       np.asarray(K, np.float32)[None])
    return final[0, ..., 0]


def write_depth_png(path: str | os.PathLike, depth: np.ndarray) -> str:
    """(H,W) metres -> 16-bit PNG of metres x 256 (clipped to the format's 0 .. 255.99 m)."""
    value = np.clip(np.round(np.asarray(depth, np.float64) * DEPTH_SCALE), 0, 65535).astype(np.uint16)
    if not cv2.imwrite(os.fspath(path), value):
        raise InputDataError(path, "could not write the depth PNG")
    return os.fspath(path)


def complete_command(rgb: str, sparse: str, intrinsics: str, checkpoint: str, out: str) -> int:
    """The `jaxdc complete` command (see the module docstring); prints the files it wrote."""
    from jaxdc.eval.evaluate import make_forward
    from jaxdc.train.checkpoint import load_model

    image = read_rgb(rgb)
    sparse_depth = read_depth(sparse)
    K = read_intrinsics(intrinsics)
    if sparse_depth.shape != image.shape[:2]:
        raise InputDataError(sparse, f"sparse depth is {sparse_depth.shape[0]}x{sparse_depth.shape[1]} but the RGB "
                                     f"image {rgb} is {image.shape[0]}x{image.shape[1]} (they must match)")
    if not (sparse_depth > 0).any():
        raise InputDataError(sparse, "sparse depth has no valid (nonzero) pixel")
    model, _ = load_model(checkpoint)
    dense = complete_depth(make_forward(model), image, sparse_depth, K)
    os.makedirs(out, exist_ok=True)
    paths = [write_depth_png(os.path.join(out, "depth.png"), dense)]
    colour_path = os.path.join(out, "depth_colour.png")
    cv2.imwrite(colour_path, colourise_depth(dense)[..., ::-1])
    paths.append(colour_path)
    points, colours = depth_to_points(dense, image, K)
    paths.append(write_ply(os.path.join(out, "cloud.ply"), points, colours))
    for path in paths:
        print(path)
    return 0
