"""Random but plausible depth-completion inputs (numpy only: no torch needed).

Used by the parity checks (`jaxdc.reference.parity`) and the benchmarks (`jaxdc.bench`), which must run
where torch is not installed.
"""

from __future__ import annotations

import numpy as np


def make_scene(seed: int, batch: int, height: int, width: int, adjacent: int = 2,
               gentle: bool = False) -> dict[str, np.ndarray]:
    """A random but plausible training batch (numpy float32).

    depth: smooth surface 1.5-3.5 m plus 1 mm uniform noise, steep enough that the 3-D neighbours differ from
    the image-space ones; at 24x32 no k-th and (k+1)-th candidate distances tie within float32 rounding, at
    larger sizes a few pixels do (see `jaxdc.reference.parity.near_tie_pixels`). gentle=True: a 2.4-2.6 m
    surface whose slope stays below ~half a pixel footprint (noise 0.1 footprint), so the 8 nearest 3-D
    candidates of every pixel are exactly its 3x3 ring, far from any tie, at every size with W/H <= 4/3;
    prediction: depth times a random factor in [0.95, 1.05] per pixel (what the losses are evaluated on);
    rgb: smooth random colours; rgb_adj: differently phased colours; sparse: ~5 % of the depth;
    K: per sample; pose: small random motions (T_ij), the last pair of the last sample invalid.
    """
    rng = np.random.default_rng(seed)
    v, u = np.meshgrid(np.linspace(0, 1, height), np.linspace(0, 1, width), indexing="ij")

    def smooth(count: int) -> np.ndarray:
        f = rng.uniform(1.0, 4.0, (count, 2))
        p = rng.uniform(0, 2 * np.pi, (count, 2))
        return np.stack([np.sin(f[i, 0] * 2 * np.pi * u + p[i, 0]) * np.cos(f[i, 1] * 2 * np.pi * v + p[i, 1])
                         for i in range(count)])

    if gentle:
        footprint = 2.3 / (1.2 * width)  # metres per pixel at the nearest depth and the longest focal length
        depth = 2.4 + 0.02 * smooth(batch) + 0.2 * v[None] + rng.uniform(0, 0.1 * footprint, (batch, height, width))
    else:
        depth = 2.5 + 0.5 * smooth(batch) + 0.5 * v[None] + rng.uniform(0, 1e-3, (batch, height, width))
    depth = depth[..., None].astype(np.float32)
    # A prediction that misses the sparse points by up to 5 % (the losses evaluated on `depth` itself would
    # see a zero sparse error).
    prediction = (depth * rng.uniform(0.95, 1.05, depth.shape)).astype(np.float32)
    rgb = (0.5 + 0.4 * smooth(3 * batch)).reshape(batch, 3, height, width).transpose(0, 2, 3, 1)
    rgb_adj = (0.5 + 0.4 * smooth(3 * batch * adjacent)).reshape(batch, adjacent, 3, height, width)
    sparse = np.where(rng.uniform(size=depth.shape) < 0.05, depth, 0.0).astype(np.float32)
    K = np.zeros((batch, 3, 3), np.float32)
    K[:, 0, 0] = rng.uniform(0.8, 1.2, batch) * width
    K[:, 1, 1] = K[:, 0, 0] * rng.uniform(0.98, 1.02, batch)
    K[:, 0, 2] = (width - 1) / 2 + rng.uniform(-2, 2, batch)
    K[:, 1, 2] = (height - 1) / 2 + rng.uniform(-2, 2, batch)
    K[:, 2, 2] = 1.0
    pose = np.tile(np.eye(4, dtype=np.float32), (batch, adjacent, 1, 1))
    for n in range(batch):
        for j in range(adjacent):
            angle = rng.normal(0, 0.02, 3)
            wx = np.array([[0, -angle[2], angle[1]], [angle[2], 0, -angle[0]], [-angle[1], angle[0], 0]])
            # First-order rotation re-orthonormalised by SVD: a small exact rotation.
            left, _, right = np.linalg.svd(np.eye(3) + wx)
            pose[n, j, :3, :3] = left @ right
            pose[n, j, :3, 3] = rng.normal(0, 0.05, 3)
    pose_valid = np.ones((batch, adjacent), np.float32)
    pose_valid[-1, -1] = 0.0
    return {"depth": depth, "prediction": prediction, "rgb": rgb.astype(np.float32),
            "rgb_adj": rgb_adj.transpose(0, 1, 3, 4, 2).astype(np.float32), "sparse": sparse, "K": K,
            "pose": pose, "pose_valid": pose_valid}


def crop_scene(scene: dict[str, np.ndarray], height: int, width: int) -> dict[str, np.ndarray]:
    """The centre height x width crop of every image-shaped array of a `make_scene` batch, K shifted to match.

    A crop keeps the pixel-centre convention: cx' = cx - u0, cy' = cy - v0 for the crop's top-left (u0, v0).
    Returns the scene itself when it is not larger than the crop.
    """
    full_h, full_w = scene["depth"].shape[1:3]
    height, width = min(height, full_h), min(width, full_w)
    if (height, width) == (full_h, full_w):
        return scene
    v0, u0 = (full_h - height) // 2, (full_w - width) // 2
    out = dict(scene)
    for key in ("depth", "prediction", "rgb", "sparse"):
        out[key] = scene[key][:, v0:v0 + height, u0:u0 + width]
    out["rgb_adj"] = scene["rgb_adj"][:, :, v0:v0 + height, u0:u0 + width]
    out["K"] = scene["K"].copy()
    out["K"][:, 0, 2] -= u0
    out["K"][:, 1, 2] -= v0
    return out
