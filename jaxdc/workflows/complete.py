"""`jaxdc complete`: dense depth for one image, or a folder of them, from a trained network (a checkpoint or a
model file; the command's default is the shipped model, `jaxdc.pretrained`).

Inputs: an 8-bit RGB PNG/JPEG, a 16-bit sparse depth PNG of the same size (metres x 256, 0 = no
value; the VOID/KITTI format), a 3x3 intrinsics text file. Outputs in the `--out` folder:

- `depth.png`: 16-bit PNG, metres x 256 (same format as the input sparse map);
- `depth_colour.png`: colour-mapped depth (near = warm), for looking at;
- `cloud.ply`: the prediction back-projected with K, coloured by the RGB image (binary PLY, metres).

Folder mode (`--rgb` a folder): every PNG/JPEG image in it, with the sparse map of the same file stem
in the `--sparse` folder (`<stem>.png`) and the intrinsics of `--K`, a file for all images or a folder
of `<stem>.txt`; the outputs go to `out/depth/<stem>.png`, `out/depth_colour/<stem>.png` and
`out/cloud/<stem>.ply`, with a progress bar. Every input is checked before the network runs.

Existing output files are never overwritten unless `overwrite` is set (the check names the first).
Any image size works (the network pads internally); K must be the intrinsics of these images.
"""

from __future__ import annotations

import dataclasses
import os

import cv2
import numpy as np

from tqdm import tqdm

from jaxdc.data.io import DEPTH_SCALE, read_depth, read_intrinsics, read_rgb
from jaxdc.errors import InputDataError, refuse_existing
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


IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
OUTPUTS = (("depth", ".png"), ("depth_colour", ".png"), ("cloud", ".ply"))  # folder mode: (subfolder, suffix)


@dataclasses.dataclass(frozen=True)
class Job:
    """One image to complete: its input files and the three files it writes."""

    rgb: str
    sparse: str
    intrinsics: str
    depth_png: str
    colour_png: str
    cloud_ply: str


def plan_jobs(rgb: str, sparse: str, intrinsics: str, out: str) -> list[Job]:
    """The images to complete (module docstring): one, or every image of the `rgb` folder.

    Raises InputDataError naming the file for a missing input or a folder/file mix-up.
    """
    if not os.path.isdir(rgb):
        return [Job(rgb, sparse, intrinsics, *(os.path.join(out, name) for name in
                                               ("depth.png", "depth_colour.png", "cloud.ply")))]
    if not os.path.isdir(sparse):
        raise InputDataError(sparse, f"--rgb {rgb} is a folder, so --sparse must be a folder of <stem>.png maps")
    stems = sorted(os.path.splitext(name)[0] for name in os.listdir(rgb)
                   if name.lower().endswith(IMAGE_SUFFIXES) and os.path.isfile(os.path.join(rgb, name)))
    names = {os.path.splitext(name)[0]: name for name in os.listdir(rgb)}
    if not stems:
        raise InputDataError(rgb, f"no image ({', '.join(IMAGE_SUFFIXES)}) in the folder")
    jobs = []
    for stem in stems:
        sparse_path = os.path.join(sparse, stem + ".png")
        K_path = os.path.join(intrinsics, stem + ".txt") if os.path.isdir(intrinsics) else intrinsics
        for path in (sparse_path, K_path):
            if not os.path.isfile(path):
                raise InputDataError(path, f"not found (the input of image {os.path.join(rgb, names[stem])})")
        jobs.append(Job(os.path.join(rgb, names[stem]), sparse_path, K_path,
                        *(os.path.join(out, folder, stem + suffix) for folder, suffix in OUTPUTS)))
    return jobs


def check_not_overwriting(jobs: list[Job]) -> None:
    """InputDataError naming the first output file that exists already."""
    refuse_existing(path for job in jobs for path in (job.depth_png, job.colour_png, job.cloud_ply))


def _read_inputs(job: Job) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rgb (H,W,3), sparse (H,W) metres, K (3,3)) of a job, checked against each other."""
    image = read_rgb(job.rgb)
    sparse_depth = read_depth(job.sparse)
    K = read_intrinsics(job.intrinsics)
    if sparse_depth.shape != image.shape[:2]:
        raise InputDataError(job.sparse, f"sparse depth is {sparse_depth.shape[0]}x{sparse_depth.shape[1]} but the "
                                         f"RGB image {job.rgb} is {image.shape[0]}x{image.shape[1]} (they must match)")
    if not (sparse_depth > 0).any():
        raise InputDataError(job.sparse, "sparse depth has no valid (nonzero) pixel")
    return image, sparse_depth, K


def _write_outputs(job: Job, image: np.ndarray, dense: np.ndarray, K: np.ndarray) -> list[str]:
    for path in (job.depth_png, job.colour_png, job.cloud_ply):
        os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    paths = [write_depth_png(job.depth_png, dense)]
    if not cv2.imwrite(job.colour_png, colourise_depth(dense)[..., ::-1]):
        raise InputDataError(job.colour_png, "could not write the colour map")
    paths.append(job.colour_png)
    points, colours = depth_to_points(dense, image, K)
    paths.append(write_ply(job.cloud_ply, points, colours))
    return paths


def complete_command(rgb: str, sparse: str, intrinsics: str, checkpoint: str, out: str,
                     overwrite: bool = False) -> int:
    """The `jaxdc complete` command (see the module docstring); prints the files it wrote (one image) or
    their count and folders (a folder of images)."""
    from jaxdc.eval.evaluate import make_forward
    from jaxdc.train.checkpoint import load_model

    jobs = plan_jobs(rgb, sparse, intrinsics, out)
    if not overwrite:
        check_not_overwriting(jobs)
    for job in jobs:  # every input checked before the network is loaded (read again below: memory stays flat)
        _read_inputs(job)
    model, _ = load_model(checkpoint)
    forward = make_forward(model)
    written = []
    folder = os.path.isdir(rgb)
    for job in tqdm(jobs, desc="complete", unit="image", disable=None if folder else True):
        image, sparse_depth, K = _read_inputs(job)
        written += _write_outputs(job, image, complete_depth(forward, image, sparse_depth, K), K)
    if not folder:
        print("\n".join(written))
    else:
        print(f"{len(jobs)} images completed: {', '.join(os.path.join(out, f) for f, _ in OUTPUTS)}")
    return 0
