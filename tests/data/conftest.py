"""Fixtures of the data tests: writers of small files in the real VOID and NYU release formats, and a numpy
reference inverse warp.

They are factory fixtures (each returns a function), not importable helpers, so that the test modules
do not depend on pytest putting this folder on sys.path (the default "prepend" import mode).
"""

from __future__ import annotations

import os

import cv2
import h5py
import numpy as np
import pytest


def _write_void_release(base, sequences=(("seqA", 5), ("seqB", 4)), density=500, shape=(6, 8),
                       entries_relative_to="release", poses="list", seed=0):
    """Writes `<base>/void_release/void_<density>` like the real release; returns (root, frames).

    entries_relative_to: "release" (real VOID: `void_500/data/...`) or "root" (`data/...`, like synth).
    poses: "list" (<split>_absolute_pose.txt), "folder" (absolute_pose/ only) or None.
    frames: per list line, the stored arrays (rgb8, sparse16, validity16, gt16, K, pose).
    """
    rng = np.random.default_rng(seed)
    root = os.path.join(os.fspath(base), "void_release", f"void_{density}")
    prefix = f"void_{density}/" if entries_relative_to == "release" else ""
    lists = {kind: [] for kind in ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics",
                                   "absolute_pose")}
    frames = []
    for s, (seq, count) in enumerate(sequences):
        seq_dir = os.path.join(root, "data", seq)
        folders = ["image", "sparse_depth", "validity_map", "ground_truth"] + (["absolute_pose"] if poses else [])
        for folder in folders:
            os.makedirs(os.path.join(seq_dir, folder), exist_ok=True)
        K = np.array([[30.0 + s, 0, 3.5], [0, 31.0 + s, 2.5], [0, 0, 1]])
        np.savetxt(os.path.join(seq_dir, "K.txt"), K)
        for k in range(count):
            ts = f"{1552097915 + k}.{7022 + s:04d}"  # VOID timestamps have a fractional part
            rgb8 = rng.integers(0, 256, shape + (3,), dtype=np.uint8)
            gt16 = rng.integers(0, 2000, shape, dtype=np.uint16)
            validity16 = np.where(rng.random(shape) < 0.3, 256, 0).astype(np.uint16)
            sparse16 = np.where(validity16 > 0, gt16, 0).astype(np.uint16)
            pose = np.eye(4)
            pose[:3, 3] = (0.01 * k, -0.02 * k, 0.03 * s)
            cv2.imwrite(os.path.join(seq_dir, "image", ts + ".png"), rgb8[..., ::-1])
            for folder, image in (("sparse_depth", sparse16), ("validity_map", validity16), ("ground_truth", gt16)):
                cv2.imwrite(os.path.join(seq_dir, folder, ts + ".png"), image)
            if poses:
                np.savetxt(os.path.join(seq_dir, "absolute_pose", ts + ".txt"), pose)
            for kind in ("image", "sparse_depth", "validity_map", "ground_truth"):
                lists[kind].append(f"{prefix}data/{seq}/{kind}/{ts}.png")
            lists["intrinsics"].append(f"{prefix}data/{seq}/K.txt")
            lists["absolute_pose"].append(f"{prefix}data/{seq}/absolute_pose/{ts}.txt")
            frames.append(dict(key=f"{seq}/{ts}", rgb8=rgb8, sparse16=sparse16, validity16=validity16, gt16=gt16,
                               K=K, pose=pose if poses else None))
    for kind, lines in lists.items():
        if kind == "absolute_pose" and poses != "list":
            continue
        with open(os.path.join(root, f"train_{kind}.txt"), "w") as f:
            f.write("\n".join(lines) + "\n")
    return root, frames


def _write_h5(path, rgb=None, depth=None, seed=0):
    """One release-format file; random content (depth with holes and one all-hole block) unless given."""
    rng = np.random.default_rng(seed)
    if rgb is None:
        rgb = rng.integers(0, 256, (3, 480, 640), dtype=np.uint8)
    if depth is None:
        depth = rng.uniform(0.5, 9.0, (480, 640)).astype(np.float32)
        depth[rng.random((480, 640)) < 0.3] = 0.0
        depth[100:120, 200:240] = 0.0
    os.makedirs(os.path.dirname(path), exist_ok=True)
    with h5py.File(path, "w") as f:
        if rgb is not False:
            f["rgb"] = rgb
        if depth is not False:
            f["depth"] = depth
    return rgb, depth


NYU_SCENES = (("bedroom_0001", ("00001", "00006", "00011")), ("office_0002", ("5", "10")))


def _write_nyu(base, split="train", scenes=NYU_SCENES):
    """Files <base>/<split>/<scene>/<name>.h5; returns {frame key: (rgb, depth)}."""
    stored = {}
    for s, (scene, names) in enumerate(scenes):
        for k, name in enumerate(names):
            stored[f"{scene}/{name}"] = _write_h5(os.path.join(base, split, scene, name + ".h5"), seed=10 * s + k)
    return stored


def _warp_numpy(image_j, depth_i, K, T_ij):
    """Inverse-warp image_j (H,W,C) into view i in float64 numpy: bilinear, pixel centres at integers.

    depth_i: (H,W) metres of view i; K: (3,3); T_ij: (4,4) camera i -> camera j. Returns the warped image
    (H,W,C), z_j (H,W) metres (each pixel's point in camera j) and inside (H,W) bool: z_j > 1e-3 and the
    projection within [0, W-1] x [0, H-1]. Pixels outside hold a clamped, meaningless sample.
    """
    height, width = depth_i.shape
    K, T_ij = np.asarray(K, np.float64), np.asarray(T_ij, np.float64)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    z = depth_i.astype(np.float64)
    points = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], axis=-1)
    points_j = points @ T_ij[:3, :3].T + T_ij[:3, 3]
    z_j = points_j[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u_j = K[0, 0] * points_j[..., 0] / z_j + K[0, 2]
        v_j = K[1, 1] * points_j[..., 1] / z_j + K[1, 2]
    inside = (z_j > 1e-3) & (u_j >= 0) & (v_j >= 0) & (u_j <= width - 1) & (v_j <= height - 1)
    u_j, v_j = np.where(inside, u_j, 0.0), np.where(inside, v_j, 0.0)  # no NaN/inf into the index maths
    u0 = np.clip(np.floor(u_j), 0, width - 2).astype(int)
    v0 = np.clip(np.floor(v_j), 0, height - 2).astype(int)
    a, b = (u_j - u0)[..., None], (v_j - v0)[..., None]
    image = np.asarray(image_j, np.float64)
    warped = (image[v0, u0] * (1 - a) * (1 - b) + image[v0, u0 + 1] * a * (1 - b)
              + image[v0 + 1, u0] * (1 - a) * b + image[v0 + 1, u0 + 1] * a * b)
    return warped, z_j, inside


@pytest.fixture(scope="session")
def write_void_release():
    """`write_void_release(base, sequences=..., density=500, shape=(6, 8), ...) -> (root, frames)`."""
    return _write_void_release


@pytest.fixture(scope="session")
def write_h5():
    """`write_h5(path, rgb=None, depth=None, seed=0) -> (rgb, depth)`: one NYU release-format file."""
    return _write_h5


@pytest.fixture(scope="session")
def write_nyu():
    """`write_nyu(base, split="train", scenes=NYU_SCENES) -> {frame key: (rgb, depth)}`."""
    return _write_nyu


@pytest.fixture(scope="session")
def warp_numpy():
    """`warp_numpy(image_j, depth_i, K, T_ij) -> (warped, z_j, inside)`: the numpy reference warp."""
    return _warp_numpy
