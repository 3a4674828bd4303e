"""Augmentation keeps K and the relative poses consistent with the pixels: a 3-D point lands on the same content.

Images are linear ramps with a different gradient per channel, so bilinear resampling reproduces them
exactly and any sub-pixel error in K shows up as a colour difference (0.02 per pixel of error).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from jaxdc.data import augment
from jaxdc.data.config import DataConfig

H, W = 24, 32
K0 = np.array([[30.0, 0.0, 15.3], [0.0, 29.0, 11.7], [0.0, 0.0, 1.0]])
F = np.diag([-1.0, 1.0, 1.0, 1.0])
NO_JITTER = DataConfig(brightness=0.0, contrast=0.0, saturation=0.0)


def ramp(gradients) -> np.ndarray:
    """(H,W,3) float32: channel c = a_c * u + b_c * v + offset_c, within [0, 1]."""
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    return np.stack([0.1 + a * u + b * v for a, b in gradients], axis=-1).astype(np.float32)


def bilinear(image: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """image (h,w,C) at pixel-centre coordinates (u, v) (all inside): (P, C)."""
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    du, dv = (u - u0)[:, None], (v - v0)[:, None]
    u1, v1 = np.minimum(u0 + 1, image.shape[1] - 1), np.minimum(v0 + 1, image.shape[0] - 1)
    return ((1 - du) * (1 - dv) * image[v0, u0] + du * (1 - dv) * image[v0, u1]
            + (1 - du) * dv * image[v1, u0] + du * dv * image[v1, u1])


def project(K, X):
    uvw = X @ np.asarray(K, np.float64).T
    return uvw[:, 0] / uvw[:, 2], uvw[:, 1] / uvw[:, 2]


def transform(T, X):
    return X @ T[:3, :3].T + T[:3, 3]


def make_sample():
    rng = np.random.default_rng(0)
    angle = 0.05
    T = np.eye(4)
    T[:3, :3] = [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
    T[:3, 3] = (0.08, -0.03, 0.05)
    sparse = np.zeros((H, W, 1), np.float32)
    v, u = rng.integers(2, H - 2, 40), rng.integers(2, W - 2, 40)
    sparse[v, u, 0] = rng.uniform(1.0, 3.0, 40)
    gt = rng.uniform(1.0, 3.0, (H, W, 1)).astype(np.float32)
    return {
        "rgb": ramp([(0.02, 0.0), (0.0, 0.03), (0.012, 0.012)]),
        "rgb_adj": np.stack([ramp([(0.01, 0.02), (0.025, 0.0), (0.0, 0.015)])]),
        "sparse": sparse, "gt": gt, "K": K0.astype(np.float32), "pose": T[None].astype(np.float32),
    }


def scene_points(count=60, margin=3.0, seed=1):
    """3-D points in camera i that project at least `margin` px inside frame i and its adjacent frame."""
    rng = np.random.default_rng(seed)
    u, v = rng.uniform(margin, W - 1 - margin, 4 * count), rng.uniform(margin, H - 1 - margin, 4 * count)
    z = rng.uniform(1.5, 4.0, 4 * count)
    X = np.stack([(u - K0[0, 2]) / K0[0, 0] * z, (v - K0[1, 2]) / K0[1, 1] * z, z], axis=1)
    uj, vj = project(K0, transform(make_sample()["pose"][0].astype(np.float64), X))
    inside = (uj > margin) & (uj < W - 1 - margin) & (vj > margin) & (vj < H - 1 - margin)
    return X[inside][:count]


def assert_same_content(before, after, flipped, atol, margin=2.0):
    """Every scene point shows the same colour in rgb and in rgb_adj (through T_ij) before and after."""
    X = scene_points()
    X_after = X * np.array([-1.0, 1.0, 1.0]) if flipped else X
    h, w = after["rgb"].shape[:2]
    def to_adjacent(sample, P):
        return transform(sample["pose"][0].astype(np.float64), P)

    for key, to_frame in (("rgb", lambda sample, P: P), ("rgb_adj", to_adjacent)):
        u0, v0 = project(before["K"], to_frame(before, X))
        u1, v1 = project(after["K"], to_frame(after, X_after))
        keep = (u1 >= margin) & (u1 <= w - 1 - margin) & (v1 >= margin) & (v1 <= h - 1 - margin)
        assert keep.sum() >= 10, f"too few points inside the augmented {key}"
        image0 = before[key] if key == "rgb" else before[key][0]
        image1 = after[key] if key == "rgb" else after[key][0]
        np.testing.assert_allclose(bilinear(image1, u1[keep], v1[keep]), bilinear(image0, u0[keep], v0[keep]),
                                   atol=atol, err_msg=key)


def test_crop_keeps_points_on_their_content():
    sample = make_sample()
    out = augment.crop(sample, top=3, left=5, height=16, width=20)
    assert out["rgb"].shape == (16, 20, 3) and out["rgb_adj"].shape == (1, 16, 20, 3)
    np.testing.assert_allclose(out["K"][:2, 2], [15.3 - 5, 11.7 - 3], rtol=1e-6)
    assert_same_content(sample, out, flipped=False, atol=1e-5)


def test_flip_keeps_points_on_their_content_and_mirrors_the_pose():
    sample = make_sample()
    out = augment.flip(sample)
    np.testing.assert_allclose(out["K"][0, 2], W - 1 - 15.3, rtol=1e-6)
    np.testing.assert_allclose(out["pose"][0], F @ sample["pose"][0] @ F, atol=1e-7)
    assert_same_content(sample, out, flipped=True, atol=1e-5)
    # Without the pose mirror the adjacent frame's content would not match.
    wrong = dict(out, pose=sample["pose"])
    with pytest.raises(AssertionError):
        assert_same_content(sample, wrong, flipped=True, atol=1e-3)


@pytest.mark.parametrize("height, width", [(36, 48), (18, 24), (30, 40)])
def test_resize_keeps_points_on_their_content(height, width):
    sample = make_sample()
    out = augment.resize(sample, height, width)
    s = width / W
    np.testing.assert_allclose(out["K"][0], [30.0 * s, 0.0, (15.3 + 0.5) * s - 0.5], rtol=1e-6)
    assert_same_content(sample, out, flipped=False, atol=1e-4)
    # The naive c' = c * s (no half-pixel terms) would be off by 0.5 (s - 1) px: detectably wrong.
    naive = dict(out, K=np.diag([s, height / H, 1.0]) @ K0)
    with pytest.raises(AssertionError):
        assert_same_content(sample, naive, flipped=False, atol=1e-4)


@pytest.mark.parametrize("height, width", [(36, 48), (18, 24)])
def test_resize_moves_sparse_points_without_inventing_depth(height, width):
    sample = make_sample()
    out = augment.resize(sample, height, width)
    v, u = np.nonzero(sample["sparse"][..., 0])
    d = sample["sparse"][v, u, 0]
    X = np.stack([(u - K0[0, 2]) / K0[0, 0] * d, (v - K0[1, 2]) / K0[1, 1] * d, d], axis=1)
    u1, v1 = project(out["K"], X)
    hit = out["sparse"][np.floor(v1 + 0.5).astype(int), np.floor(u1 + 0.5).astype(int), 0]
    landed = np.nonzero(out["sparse"][..., 0])[0].size
    if height > H:  # upscaling keeps every point, each at the pixel its 3-D point projects to
        np.testing.assert_array_equal(hit, d)
        assert landed == d.size
    else:  # downscaling: where points collide the nearest (minimum) depth wins
        assert np.all(hit <= d) and landed <= d.size
    assert set(out["sparse"][out["sparse"] > 0].tolist()) <= set(d.tolist())


def test_resize_gt_is_nearest_neighbour():
    sample = make_sample()
    out = augment.resize(sample, 36, 48)
    v, u = np.mgrid[2:H - 2, 2:W - 2].reshape(2, -1)
    u1, v1 = (u + 0.5) * 1.5 - 0.5, (v + 0.5) * 1.5 - 0.5  # where each pixel centre goes
    np.testing.assert_array_equal(out["gt"][np.floor(v1 + 0.5).astype(int), np.floor(u1 + 0.5).astype(int), 0],
                                  sample["gt"][v, u, 0])
    assert set(np.unique(out["gt"])) <= set(np.unique(sample["gt"]))


@pytest.mark.parametrize("flip_prob", [0.0, 1.0])
def test_random_augment_keeps_points_on_their_content(flip_prob):
    sample = make_sample()
    config = dataclasses.replace(NO_JITTER, scale_range=(1.0, 1.5), flip_prob=flip_prob)
    for seed in range(4):
        out = augment.augment(sample, np.random.default_rng(seed), 16, 20, config)
        assert out["rgb"].shape == (16, 20, 3) and out["sparse"].shape == (16, 20, 1)
        assert_same_content(sample, out, flipped=flip_prob == 1.0, atol=1e-4)
    again = augment.augment(sample, np.random.default_rng(3), 16, 20, config)
    for key in out:
        np.testing.assert_array_equal(again[key], out[key])


def test_centre_crop_and_too_large_crop():
    out = augment.centre_crop(make_sample(), 20, 24)
    np.testing.assert_allclose(out["K"][:2, 2], [15.3 - 4, 11.7 - 2], rtol=1e-6)
    with pytest.raises(ValueError, match="larger than"):
        augment.centre_crop(make_sample(), 30, 24)


def test_colour_jitter_is_the_same_function_for_every_frame():
    sample = make_sample()
    other = np.random.default_rng(5).random((H, W, 3)).astype(np.float32)
    other[:8] = sample["rgb"][:8]  # shared colours in the top rows
    sample["rgb_adj"] = np.stack([sample["rgb"], other])
    out = augment.jitter_colour(sample, brightness=1.3, contrast=0.7, saturation=1.4)
    np.testing.assert_array_equal(out["rgb_adj"][0], out["rgb"])
    np.testing.assert_array_equal(out["rgb_adj"][1][:8], out["rgb"][:8])
    assert not np.allclose(out["rgb"], sample["rgb"], atol=1e-2)
    assert out["rgb"].min() >= 0.0 and out["rgb"].max() <= 1.0


def test_colour_jitter_factors():
    sample = make_sample()
    identity = augment.jitter_colour(sample, 1.0, 1.0, 1.0)
    np.testing.assert_allclose(identity["rgb"], sample["rgb"], atol=1e-6)
    brighter = augment.jitter_colour(sample, 1.5, 1.0, 1.0)
    np.testing.assert_allclose(brighter["rgb"], np.clip(1.5 * sample["rgb"], 0, 1), atol=1e-6)
    grey = augment.jitter_colour(sample, 1.0, 1.0, 0.0)["rgb"]
    np.testing.assert_allclose(grey[..., 0], grey[..., 1], atol=1e-6)
    flat = augment.jitter_colour(sample, 1.0, 0.0, 1.0)["rgb"]
    np.testing.assert_allclose(flat, np.mean(sample["rgb"] @ np.array([0.299, 0.587, 0.114])), atol=1e-5)
