"""Synthetic RGB-D sequences: determinism, geometric consistency of depth + pose, SIFT texture, VOID files."""

from __future__ import annotations

import hashlib
import os

import cv2
import numpy as np
import pytest

from jaxdc.data import synth
from jaxdc.errors import InputDataError


def _perturbed(T, yaw_deg, shift):
    c, s = np.cos(np.deg2rad(yaw_deg)), np.sin(np.deg2rad(yaw_deg))
    out = np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]]) @ T
    out[:3, 3] += shift
    return out


def test_render_sequence_shapes_ranges_and_determinism():
    a = synth.render_sequence(3, 3, 24, 32)
    b = synth.render_sequence(3, 3, 24, 32)
    c = synth.render_sequence(4, 3, 24, 32)
    assert a.rgb.shape == (3, 24, 32, 3) and a.rgb.dtype == np.float32
    assert a.depth.shape == (3, 24, 32) and a.depth.dtype == np.float32
    assert a.K.dtype == np.float64 and a.cam_to_world.shape == (3, 4, 4) and a.cam_to_world.dtype == np.float64
    for name in ("rgb", "depth", "K", "cam_to_world"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert np.abs(a.rgb - c.rgb).mean() > 0.02  # another seed is another scene
    assert a.rgb.min() >= 0 and a.rgb.max() <= 1
    assert np.all(np.isfinite(a.depth)) and a.depth.min() > 0.2 and a.depth.max() < 10
    np.testing.assert_allclose(a.K, synth.nyu_intrinsics(24, 32))
    rotations = a.cam_to_world[:, :3, :3]
    np.testing.assert_allclose(rotations @ rotations.transpose(0, 2, 1), np.broadcast_to(np.eye(3), (3, 3, 3)),
                               atol=1e-12)
    step = np.linalg.norm(np.diff(a.cam_to_world[:, :3, 3], axis=0), axis=1)
    assert np.all(step > 0.01) and np.all(step < 0.1)  # real parallax, smooth motion


def test_nyu_intrinsics_scale_with_pixel_centre_convention():
    np.testing.assert_allclose(synth.nyu_intrinsics(228, 304),
                               [[259.43, 0, 154.79], [0, 259.73, 120.87], [0, 0, 1]], rtol=1e-12)
    K = synth.nyu_intrinsics(114, 152)  # half size: c' = (c + 0.5) / 2 - 0.5
    np.testing.assert_allclose(K[[0, 1, 0, 1], [0, 1, 2, 2]],
                               [259.43 / 2, 259.73 / 2, (154.79 + 0.5) / 2 - 0.5, (120.87 + 0.5) / 2 - 0.5])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_gt_depth_and_pose_warp_consistently(seed, warp_numpy):
    seq = synth.render_sequence(seed, 3, 48, 64)
    i, j = 0, 2
    T_ij = np.linalg.inv(seq.cam_to_world[j]) @ seq.cam_to_world[i]

    def errors(T):
        # frame j's depth as a fourth channel: sampled where frame i's points land, for the occlusion test
        sampled, z_j, inside = warp_numpy(np.dstack([seq.rgb[j], seq.depth[j]]), seq.depth[i], seq.K, T)
        warped, depth_j = sampled[..., :3], sampled[..., 3]
        covisible = inside & (np.abs(depth_j - z_j) < 0.02 * z_j)  # not occluded in frame j
        photometric = np.abs(warped - seq.rgb[i]).mean(axis=-1)[covisible].mean()
        depth_error = np.median(np.abs(depth_j - z_j)[inside] / z_j[inside])
        return photometric, depth_error, covisible.mean()

    photometric, depth_error, covisible = errors(T_ij)
    assert covisible > 0.8
    assert photometric < 0.03  # bilinear resampling error only
    assert depth_error < 1e-3  # geometry: frame i's points land on frame j's surfaces
    wrong_photometric, wrong_depth_error, _ = errors(_perturbed(T_ij, 2.0, [0.05, 0.02, 0.0]))
    assert wrong_photometric > 3 * photometric
    assert wrong_depth_error > 10 * depth_error


def test_frames_have_hundreds_of_sift_keypoints():
    seq = synth.render_sequence(0, 1, 240, 320)
    grey = cv2.cvtColor(np.round(seq.rgb[0] * 255).astype(np.uint8), cv2.COLOR_RGB2GRAY)
    assert len(cv2.SIFT_create().detect(grey, None)) >= 200


def _all_files(root):
    out = {}
    for folder, _, names in os.walk(root):
        for name in names:
            path = os.path.join(folder, name)
            with open(path, "rb") as f:
                out[os.path.relpath(path, root)] = f.read()
    return out


def test_render_dataset_is_byte_identical(tmp_path):
    args = dict(scenes=2, frames=2, height=24, width=32, seed=5)
    synth.render_dataset(tmp_path / "a", **args)
    synth.render_dataset(tmp_path / "b", **args)
    a, b = _all_files(tmp_path / "a"), _all_files(tmp_path / "b")
    assert sorted(a) == sorted(b) and len(a) > 50
    assert all(a[name] == b[name] for name in a)
    synth.render_dataset(tmp_path / "c", **{**args, "seed": 6})
    c = _all_files(tmp_path / "c")
    assert c["data/scene_000/image/000000.png"] != a["data/scene_000/image/000000.png"]


# sha256 of every file (relative path, then bytes, in sorted order) of render_dataset(scenes=2, frames=2,
# height=24, width=32, seed=5), made with the renderer before the `furnished` style existed: the default
# style's output must not change (the demo, the validation study and the shipped model are measured on it).
ROOMS_DIGEST = "2eeb3a7eff1bf391a5afc78ee5568c29388f3df64f52c4cc87f8cf1ac4678d05"


def _digest(files):
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode())
        h.update(files[name])
    return h.hexdigest()


def test_rooms_style_output_is_pinned(tmp_path):
    args = dict(scenes=2, frames=2, height=24, width=32, seed=5)
    synth.render_dataset(tmp_path / "default", **args)
    assert _digest(_all_files(tmp_path / "default")) == ROOMS_DIGEST
    synth.render_dataset(tmp_path / "other", **{**args, "seed": 6})  # negative control: the digest sees a change
    assert _digest(_all_files(tmp_path / "other")) != ROOMS_DIGEST


def _read_list(root, name):
    with open(os.path.join(root, name)) as f:
        return f.read().splitlines()


def test_render_dataset_layout_and_round_trip(tmp_path):
    root = synth.render_dataset(tmp_path / "synth", scenes=3, frames=2, height=24, width=32, seed=1,
                                test_scenes=1)
    assert root == str(tmp_path / "synth")
    kinds = ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics")
    train = {k: _read_list(root, f"train_{k}.txt") for k in kinds}
    test = {k: _read_list(root, f"test_{k}.txt") for k in kinds}
    assert all(len(v) == 4 for v in train.values()) and all(len(v) == 2 for v in test.values())
    assert train["image"] == [f"data/scene_00{s}/image/00000{k}.png" for s in (0, 1) for k in (0, 1)]
    assert test["intrinsics"] == ["data/scene_002/K.txt"] * 2
    assert _read_list(root, "test_sparse_depth_uniform_500.txt") == test["sparse_depth"]

    seq = synth.render_sequence(synth.scene_seed(1, 2), 2, 24, 32)
    frame = os.path.join(root, "data", "scene_002")
    image = cv2.imread(os.path.join(frame, "image", "000001.png"), cv2.IMREAD_UNCHANGED)
    np.testing.assert_array_equal(image[..., ::-1], np.round(seq.rgb[1] * 255).astype(np.uint8))
    gt16 = cv2.imread(os.path.join(frame, "ground_truth", "000001.png"), cv2.IMREAD_UNCHANGED)
    assert gt16.dtype == np.uint16 and gt16.min() > 0
    np.testing.assert_allclose(gt16 / 256.0, seq.depth[1], atol=0.5 / 256 + 1e-6)
    np.testing.assert_array_equal(np.loadtxt(os.path.join(frame, "absolute_pose", "000001.txt")),
                                  seq.cam_to_world[1])
    np.testing.assert_array_equal(np.loadtxt(os.path.join(frame, "K.txt")), seq.K)

    for variant, (_, count) in synth.SPARSE_VARIANTS.items():
        sparse_path = _read_list(root, synth.variant_list_name("test", "sparse_depth", variant))[1]
        validity_path = _read_list(root, synth.variant_list_name("test", "validity_map", variant))[1]
        sparse16 = cv2.imread(os.path.join(root, sparse_path), cv2.IMREAD_UNCHANGED)
        validity16 = cv2.imread(os.path.join(root, validity_path), cv2.IMREAD_UNCHANGED)
        assert sparse16.dtype == np.uint16 and validity16.dtype == np.uint16
        assert np.count_nonzero(sparse16) == min(count, 24 * 32)
        np.testing.assert_array_equal(validity16, np.where(sparse16 > 0, 256, 0))
        np.testing.assert_array_equal(sparse16[sparse16 > 0], gt16[sparse16 > 0])  # sparse = quantised GT


def test_render_dataset_rejects_bad_arguments(tmp_path):
    with pytest.raises(InputDataError, match="test_scenes"):
        synth.render_dataset(tmp_path, scenes=2, frames=2, height=24, width=32, seed=0, test_scenes=3)
    with pytest.raises(InputDataError, match="frames"):
        synth.render_dataset(tmp_path, scenes=2, frames=0, height=24, width=32, seed=0)
    with pytest.raises(InputDataError, match="unknown variant"):
        synth.variant_list_name("test", "sparse_depth", "uniform_123")
    assert synth.default_test_scenes(1) == 0 and synth.default_test_scenes(2) == 1
    assert synth.default_test_scenes(8) == 2
