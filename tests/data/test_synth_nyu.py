"""The synthetic scenes in the NYU HDF5 layout: files, a round trip through NyuDataset, exact K, and poses."""

from __future__ import annotations

import os

import h5py
import numpy as np
import pytest

from jaxdc.cli import main
from jaxdc.config import load_config
from jaxdc.data.nyu import CROP_SHAPE, NYU_K, NyuDataset
from jaxdc.data.synth import write_nyu_dataset
from jaxdc.data.synth import render_sequence, scene_seed
from jaxdc.errors import InputDataError
from jaxdc.poses.stage import run_pose_command
from jaxdc.poses.table import PoseTable


@pytest.fixture(scope="module")
def root(tmp_path_factory):
    # The smallest dataset the reader takes: frames are 480 x 640 by definition (~2-4 s each to render).
    return write_nyu_dataset(tmp_path_factory.mktemp("nyu") / "synthetic_nyu", scenes=2, frames=2, seed=4,
                             test_scenes=1)


def _stored(path):
    with h5py.File(path, "r") as f:
        return f["rgb"][()], f["depth"][()], f["cam_to_world"][()]


def test_layout_dtypes_and_splits(root):
    assert sorted(os.listdir(os.path.join(root, "train"))) == ["scene_000"]
    assert sorted(os.listdir(os.path.join(root, "val"))) == ["scene_001"]
    rgb, depth, pose = _stored(os.path.join(root, "train", "scene_000", "00001.h5"))
    assert rgb.shape == (3, 480, 640) and rgb.dtype == np.uint8
    assert depth.shape == (480, 640) and depth.dtype == np.float32 and depth.min() > 0.5
    assert pose.shape == (4, 4)
    assert [NyuDataset(root, split, adjacent_offsets=()).frame_key(1) for split in ("train", "test")] == \
        ["scene_000/00001", "scene_001/00001"]
    with pytest.raises(InputDataError, match="exists already"):  # nothing is overwritten
        write_nyu_dataset(root, scenes=2, frames=2, seed=4, test_scenes=1)


def test_round_trip_through_the_nyu_protocol(root):
    reader = NyuDataset(root, "train", adjacent_offsets=(-1, 1))
    rgb, depth, _ = _stored(os.path.join(root, "train", "scene_000", "00000.h5"))
    frame = reader.load(0)
    # The protocol by hand: 2 x 2 block means (bilinear at exactly 1/2), then rows 6:234, columns 8:312.
    image = rgb.transpose(1, 2, 0).astype(np.float64).reshape(240, 2, 320, 2, 3).mean(axis=(1, 3))[6:234, 8:312]
    gt = depth.astype(np.float64).reshape(240, 2, 320, 2).mean(axis=(1, 3))[6:234, 8:312]
    np.testing.assert_allclose(frame["rgb"], image / 255.0, atol=1e-6)
    np.testing.assert_allclose(frame["gt"][..., 0], gt, rtol=1e-5)
    assert frame["rgb"].shape == (228, 304, 3) and (frame["sparse"] > 0).sum() == 500
    np.testing.assert_array_equal(frame["K"], NYU_K)


def test_read_frames_are_the_scene_seen_with_the_readers_K(root):
    # The same scene and trajectory rendered directly at the crop's size with NYU_K must match what the reader
    # makes of the 480 x 640 files (up to the 2 x 2 averaging at depth edges; the median ignores those pixels).
    gt = NyuDataset(root, "train", adjacent_offsets=()).load(0)["gt"][..., 0]

    def median_relative_difference(K):
        direct = render_sequence(scene_seed(4, 0), 2, *CROP_SHAPE, K=K).depth[0]
        return float(np.median(np.abs(direct - gt) / gt))

    exact = median_relative_difference(NYU_K)
    focal_off = NYU_K * np.array([[1.03, 1.0, 1.0], [1.0, 1.03, 1.0], [1.0, 1.0, 1.0]])
    assert exact < 1e-5, exact  # measured 6e-8
    assert median_relative_difference(focal_off) > 10 * 1e-5  # negative control (measured 1.5e-3)


def test_pose_command_estimates_the_pairs_from_the_readers_sparse_draws(root, tmp_path):
    out = str(tmp_path / "poses_train.npz")
    assert run_pose_command(load_config("nyu"), data=root, split="train", out=out, workers=1, source=None,
                            summary_only=False) == 0
    table = PoseTable.load(out)
    assert len(table) == 2  # (0, 1) and (1, 0)
    poses = [_stored(os.path.join(root, "train", "scene_000", f"0000{k}.h5"))[2] for k in (0, 1)]
    T, valid = table.lookup("scene_000/00000", "scene_000/00001")
    assert valid
    truth = np.linalg.inv(poses[1]) @ poses[0]
    np.testing.assert_allclose(T, truth, atol=0.02)
    assert np.linalg.norm(truth[:3, 3]) > 0.02  # negative control: identity would fail the check above


def test_cli_writes_the_nyu_layout_only_at_the_releases_size(tmp_path):
    with pytest.raises(SystemExit) as exit_info:
        main(["synth", "--out", str(tmp_path / "x"), "--format", "nyu", "--height", "240", "--width", "320"])
    assert exit_info.value.code == 2 and not (tmp_path / "x").exists()
