"""NyuDataset on small HDF5 files written in the release format (rgb uint8 3x480x640, depth float32 480x640)."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from jaxdc.data.nyu import NYU_K, NyuDataset
from jaxdc.errors import InputDataError


def expected_frame(rgb, depth):
    """The protocol computed independently: 2x2 block means (= bilinear at exactly 1/2), centre crop 228x304."""
    image = rgb.transpose(1, 2, 0).astype(np.float64) / 255.0
    image = image.reshape(240, 2, 320, 2, 3).mean(axis=(1, 3))[6:234, 8:312]
    valid = (depth > 1e-4).astype(np.float64)
    total = (depth * valid).reshape(240, 2, 320, 2).sum(axis=(1, 3))
    count = valid.reshape(240, 2, 320, 2).sum(axis=(1, 3))
    gt = np.where(count > 0, total / np.maximum(count, 1), 0.0)[6:234, 8:312]
    return image, gt


def test_values_follow_the_protocol(tmp_path, write_nyu):
    stored = write_nyu(tmp_path)
    dataset = NyuDataset(tmp_path, "train", num_sparse=500, seed=0)
    assert len(dataset) == 5
    # Numeric order within a scene: "5" before "10".
    assert [dataset.frame_key(i) for i in range(5)] == ["bedroom_0001/00001", "bedroom_0001/00006",
                                                         "bedroom_0001/00011", "office_0002/5", "office_0002/10"]
    for i in (0, 4):
        sample = dataset.load(i)
        image, gt = expected_frame(*stored[dataset.frame_key(i)])
        assert sample["rgb"].shape == (228, 304, 3) and sample["gt"].shape == (228, 304, 1)
        np.testing.assert_allclose(sample["rgb"], image, atol=1e-6)
        np.testing.assert_allclose(sample["gt"][..., 0], gt, rtol=1e-6, atol=1e-6)
        assert np.all(sample["gt"][100 // 2 - 6 + 1:120 // 2 - 6 - 1, 200 // 2 - 8 + 1:240 // 2 - 8 - 1] == 0)
        np.testing.assert_array_equal(sample["K"], NYU_K)
        np.testing.assert_allclose(NYU_K, [[259.43, 0, 154.79], [0, 259.73, 120.87], [0, 0, 1]], rtol=1e-7)
        np.testing.assert_array_equal(dataset.load_rgb(i), sample["rgb"])
        assert sample["cam_to_world"] is None


def test_sparse_points_exact_count_on_valid_gt_and_seeded_per_image(tmp_path, write_nyu):
    write_nyu(tmp_path)
    dataset = NyuDataset(tmp_path, "train", num_sparse=500, seed=7)
    first = dataset.load(1)
    mask = first["sparse"] > 0
    assert mask.sum() == 500
    assert np.all(first["gt"][mask] > 1e-4)
    np.testing.assert_array_equal(first["sparse"][mask], first["gt"][mask])
    np.testing.assert_array_equal(first["validity"], mask.astype(np.float32))
    # The same image gives the same draw (also from a new reader); other images and seeds differ.
    np.testing.assert_array_equal(NyuDataset(tmp_path, "train", 500, seed=7).load(1)["sparse"], first["sparse"])
    assert not np.array_equal(NyuDataset(tmp_path, "train", 500, seed=8).load(1)["sparse"] > 0, mask)
    assert not np.array_equal(dataset.load(2)["sparse"] > 0, mask)
    # A caller's Generator (the training pipeline's, per epoch) replaces the per-image seed.
    drawn = dataset.load(1, np.random.default_rng(123))["sparse"] > 0
    assert drawn.sum() == 500 and not np.array_equal(drawn, mask)


def test_adjacent_frames_are_previous_and_next_in_the_scene(tmp_path, write_nyu):
    write_nyu(tmp_path)
    dataset = NyuDataset(tmp_path, "train", adjacent_offsets=(-1, 1))
    assert [dataset.adjacent_index(i) for i in range(5)] == [(1, 1), (0, 2), (1, 1), (4, 4), (3, 3)]


def test_test_split_reads_the_release_val_folder(tmp_path, write_nyu):
    write_nyu(tmp_path, split="val", scenes=(("official", ("00001", "00002")),))
    dataset = NyuDataset(tmp_path, "test", adjacent_offsets=())
    assert len(dataset) == 2 and dataset.frame_key(1) == "official/00002"


def _bad_file(tmp_path, kind, write_h5):
    path = os.path.join(tmp_path, "train", "scene", "00001.h5")
    if kind == "garbage":
        os.makedirs(os.path.dirname(path))
        with open(path, "wb") as f:
            f.write(b"not an hdf5 file at all" * 10)
    elif kind == "truncated":
        write_h5(path)
        with open(path, "rb") as f:
            data = f.read()
        with open(path, "wb") as f:
            f.write(data[: len(data) // 2])
    elif kind == "no_depth":
        write_h5(path, depth=False)
    elif kind == "rgb_group":  # a group where the dataset should be
        write_h5(path, rgb=False)
        with h5py.File(path, "a") as f:
            f.create_group("rgb")
    elif kind == "rgb_hwc":
        write_h5(path, rgb=np.zeros((480, 640, 3), np.uint8))
    elif kind == "rgb_float":
        write_h5(path, rgb=np.zeros((3, 480, 640), np.float32))
    elif kind in ("nan", "negative"):
        depth = np.ones((480, 640), np.float32)
        depth[5, 5] = np.nan if kind == "nan" else -1.0
        write_h5(path, depth=depth)
    return path


@pytest.mark.parametrize("kind, problem", [
    ("garbage", "cannot read the HDF5 file"),
    ("truncated", "cannot read the HDF5 file"),
    ("no_depth", "no 'depth' dataset"),
    ("rgb_group", "no 'rgb' dataset"),
    ("rgb_hwc", "'rgb' has shape \\(480, 640, 3\\), expected \\(3, 480, 640\\)"),
    ("rgb_float", "'rgb' has dtype float32, expected uint8"),
    ("nan", "NaN"),
    ("negative", "negative"),
])
def test_bad_files_are_refused(tmp_path, kind, problem, write_h5):
    path = _bad_file(tmp_path, kind, write_h5)
    dataset = NyuDataset(tmp_path, "train", adjacent_offsets=())
    with pytest.raises(InputDataError, match=problem) as info:
        dataset.load(0)
    assert info.value.source.startswith(str(path))  # the file, or "file:dataset"


def test_missing_or_empty_split_is_refused(tmp_path):
    with pytest.raises(InputDataError, match="split folder not found"):
        NyuDataset(tmp_path, "train")
    os.makedirs(tmp_path / "train" / "scene")
    with pytest.raises(InputDataError, match="no .h5 files"):
        NyuDataset(tmp_path, "train")


def test_validation_split_holds_out_the_last_train_scenes_not_the_release_val_folder(tmp_path, write_nyu):
    write_nyu(tmp_path)  # train: two scenes
    write_nyu(tmp_path, split="val", scenes=(("official", ("00001",)),))
    scenes = lambda d: sorted({d.frame_key(i).split("/")[0] for i in range(len(d))})  # noqa: E731
    whole = NyuDataset(tmp_path, "train", adjacent_offsets=())
    train = NyuDataset(tmp_path, "train", adjacent_offsets=(), val_scenes=1)
    val = NyuDataset(tmp_path, "val", adjacent_offsets=(), val_scenes=1)
    assert len(scenes(whole)) == 2
    assert scenes(train) == scenes(whole)[:1] and scenes(val) == scenes(whole)[1:]
    assert len(train) + len(val) == len(whole)
    assert scenes(NyuDataset(tmp_path, "test", adjacent_offsets=(), val_scenes=1)) == ["official"]
    with pytest.raises(InputDataError, match="no validation split"):
        NyuDataset(tmp_path, "val", adjacent_offsets=())
