"""TumDataset on small sequences the tests write in the TUM RGB-D format (rgb.txt / depth.txt / groundtruth.txt)."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxdc.data.config import DataConfig
from jaxdc.data.readers import open_reader
from jaxdc.data.tum import (TUM_CAMERAS, TumDataset, associate, quaternion_pose, rotation_quaternion,
                            write_sequence)
from jaxdc.errors import InputDataError

SHAPE = (6, 8)
K = np.array([[7.0, 0.0, 3.5], [0.0, 7.5, 2.5], [0.0, 0.0, 1.0]])


def _frames(count, seed=0):
    """count frames of random colour, depth in [0.5, 4] m with a hole, and distinct camera-to-world poses."""
    rng = np.random.default_rng(seed)
    rgb = [rng.random(SHAPE + (3,)) for _ in range(count)]
    depth = [rng.uniform(0.5, 4.0, SHAPE) for _ in range(count)]
    for d in depth:
        d[0, 0] = 0.0
    poses = []
    for n in range(count):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(rng.normal(size=3) * 0.3).as_matrix()
        T[:3, 3] = [0.1 * n, 0.02 * n, 1.0]
        poses.append(T)
    return rgb, depth, poses


def test_a_written_sequence_reads_back_frame_for_frame(tmp_path):
    rgb, depth, poses = _frames(4)
    write_sequence(tmp_path / "seq", rgb, depth, poses, K)
    dataset = TumDataset(tmp_path / "seq", "train", num_sparse=10, seed=0)
    assert len(dataset) == 4
    assert dataset.frame_key(0) == "seq/1000.000000"
    assert dataset.adjacent_index(0) == (1, 1) and dataset.adjacent_index(2) == (1, 3)
    for i in range(4):
        sample = dataset.load(i)
        np.testing.assert_allclose(sample["rgb"], rgb[i], atol=0.5 / 255 + 1e-6)
        np.testing.assert_allclose(sample["gt"][..., 0], depth[i], atol=0.5 / 5000 + 1e-6)
        np.testing.assert_allclose(sample["K"], K, rtol=1e-6)
        np.testing.assert_allclose(sample["cam_to_world"], poses[i], atol=1e-7)
        # Each frame got its own pose, not its neighbour's (the poses differ by far more than the tolerance).
        assert np.abs(sample["cam_to_world"] - poses[(i + 1) % 4]).max() > 0.05
        np.testing.assert_array_equal(dataset.load_rgb(i), sample["rgb"])


def test_depth_is_read_at_the_tum_scale_not_the_void_one(tmp_path):
    rgb, depth, _ = _frames(2)
    write_sequence(tmp_path / "seq", rgb, depth, None, K)
    stored = cv2.imread(str(tmp_path / "seq" / "depth" / "1000.005000.png"), cv2.IMREAD_UNCHANGED)
    assert stored.dtype == np.uint16
    np.testing.assert_allclose(stored / 5000.0, depth[0], atol=0.5 / 5000 + 1e-9)
    gt = TumDataset(tmp_path / "seq", "train").load(0)["gt"][..., 0]
    np.testing.assert_allclose(gt, stored / 5000.0, rtol=1e-6)
    assert not np.allclose(gt, stored / 256.0, rtol=0.1)  # the VOID scale would be ~20x off


def test_sparse_points_are_drawn_from_valid_depth_and_seeded_per_image(tmp_path):
    rgb, depth, _ = _frames(3)
    write_sequence(tmp_path / "seq", rgb, depth, None, K)
    dataset = TumDataset(tmp_path / "seq", "train", num_sparse=12, seed=3)
    first = dataset.load(1)
    mask = first["sparse"][..., 0] > 0
    assert mask.sum() == 12 and not mask[0, 0]  # never at the hole
    np.testing.assert_array_equal(first["sparse"][..., 0][mask], first["gt"][..., 0][mask])
    np.testing.assert_array_equal(first["validity"][..., 0], mask.astype(np.float32))
    np.testing.assert_array_equal(dataset.load(1)["sparse"], first["sparse"])  # fixed per (seed, image)
    assert not np.array_equal(dataset.load(2)["sparse"] > 0, mask)
    other_seed = TumDataset(tmp_path / "seq", "train", num_sparse=12, seed=4).load(1)["sparse"]
    assert not np.array_equal(other_seed > 0, mask)
    assert sample_mask_count(dataset.load(0, np.random.default_rng(9))) == 12


def sample_mask_count(sample):
    return int((sample["sparse"] > 0).sum())


def test_association_takes_the_nearest_frame_once_and_drops_the_unmatched():
    colour = [1.000, 1.033, 1.066, 1.200]
    depth = [1.004, 1.030, 1.040, 1.150]
    # 1.033 is nearest to 1.030 (3 ms) and takes it; 1.066 is 26 ms from 1.040 and 1.200 is 50 ms from 1.150:
    # both beyond 20 ms, so only two colour frames keep a depth frame.
    assert associate(colour, depth, 0.02) == [(0, 0), (1, 1)]
    assert associate([1.0, 1.001], [1.0005], 0.02) == [(0, 0)]  # a depth frame is used once, by the nearer
    assert associate(colour, depth, 0.03) == [(0, 0), (1, 1), (2, 2)]


def test_unassociated_frames_are_skipped_and_poses_follow_time(tmp_path):
    rgb, depth, poses = _frames(3)
    folder = tmp_path / "seq"
    write_sequence(folder, rgb, depth, poses, K)
    lines = (folder / "depth.txt").read_text().splitlines()
    # Move the second depth frame 0.5 s away: the second colour frame then has no depth and is dropped.
    stamp, name = lines[2].split()
    lines[2] = f"{float(stamp) + 0.5:.6f} {name}"
    lines[2], lines[3] = lines[3], lines[2]  # keep the file in time order
    (folder / "depth.txt").write_text("\n".join(lines) + "\n")
    dataset = TumDataset(folder, "train")
    assert [dataset.frame_key(i) for i in range(len(dataset))] == ["seq/1000.000000", "seq/1000.066667"]
    np.testing.assert_allclose(dataset.load(1)["cam_to_world"], poses[2], atol=1e-7)


def test_quaternions_round_trip_and_agree_with_scipy():
    rng = np.random.default_rng(0)
    rotations = [Rotation.random(random_state=s).as_matrix() for s in range(20)]
    rotations += [Rotation.from_rotvec(np.pi * v / np.linalg.norm(v)).as_matrix() for v in rng.normal(size=(5, 3))]
    for R in rotations:
        q = rotation_quaternion(R)
        T = quaternion_pose([str(v) for v in [1.0, 2.0, 3.0, *q]], "test")
        np.testing.assert_allclose(T[:3, :3], R, atol=1e-9)
        np.testing.assert_allclose(T[:3, :3], Rotation.from_quat(q).as_matrix(), atol=1e-9)
        np.testing.assert_allclose(T[:3, 3], [1, 2, 3])
    # Control: the conjugate quaternion gives the inverse rotation, which differs.
    q = rotation_quaternion(rotations[0])
    conjugate = quaternion_pose([str(v) for v in [0, 0, 0, -q[0], -q[1], -q[2], q[3]]], "test")
    assert np.abs(conjugate[:3, :3] - rotations[0]).max() > 0.1


def test_splits_and_reader_factory(tmp_path):
    rgb, depth, poses = _frames(2)
    write_sequence(tmp_path / "train" / "seqA", rgb, depth, poses, K)
    write_sequence(tmp_path / "train" / "seqB", rgb, depth, poses, K)
    write_sequence(tmp_path / "test" / "seqC", rgb, depth, poses, K)
    data = DataConfig(dataset="tum", root=str(tmp_path), num_sparse=5, adjacent_offsets=(-1, 1))
    train, test = open_reader(data, "train"), open_reader(data, "test")
    assert isinstance(train, TumDataset)
    assert [train.frame_key(i) for i in range(len(train))] == [
        "seqA/1000.000000", "seqA/1000.033333", "seqB/1000.000000", "seqB/1000.033333"]
    assert train.adjacent_index(1) == (0, 0) and train.adjacent_index(2) == (3, 3)  # within a sequence
    assert [test.frame_key(i) for i in range(len(test))] == ["seqC/1000.000000", "seqC/1000.033333"]
    assert sample_mask_count(train.load(0)) == 5
    held_out = DataConfig(dataset="tum", root=str(tmp_path), val_scenes=1, adjacent_offsets=(-1, 1))
    assert {open_reader(held_out, "train").frame_key(i).split("/")[0] for i in range(2)} == {"seqA"}
    assert len(open_reader(held_out, "train")) == 2
    assert {open_reader(held_out, "val").frame_key(i).split("/")[0] for i in range(2)} == {"seqB"}
    with pytest.raises(InputDataError, match="no validation split"):
        open_reader(data, "val")


def test_intrinsics_from_the_folder_name_of_a_benchmark_camera(tmp_path):
    rgb, depth, _ = _frames(2)
    folder = tmp_path / "rgbd_dataset_freiburg3_long_office_household"
    write_sequence(folder, rgb, depth, None, K)
    os.remove(folder / "K.txt")
    fx, fy, cx, cy = TUM_CAMERAS["freiburg3"]
    np.testing.assert_allclose(TumDataset(folder, "train").intrinsics(0), [[fx, 0, cx], [0, fy, cy], [0, 0, 1]],
                               rtol=1e-6)
    unknown = tmp_path / "my_sequence"
    write_sequence(unknown, rgb, depth, None, K)
    os.remove(unknown / "K.txt")
    with pytest.raises(InputDataError, match="my_sequence: no K.txt"):
        TumDataset(unknown, "train")


@pytest.mark.parametrize("edit, message", [
    (lambda f: f.joinpath("rgb.txt").write_text("1000.0 rgb/a.png extra\n"), r"rgb.txt: line 1: expected 2 fields"),
    (lambda f: f.joinpath("depth.txt").write_text("# c\nabc depth/a.png\n"), r"depth.txt: line 2: timestamp 'abc'"),
    (lambda f: f.joinpath("rgb.txt").write_text("1000.1 rgb/1000.033333.png\n1000.0 rgb/1000.000000.png\n"),
     r"rgb.txt: line 2: timestamp 1000.0 is not finite and increasing"),
    (lambda f: f.joinpath("groundtruth.txt").write_text("1000.0 1 2 3 0 0 0\n"), r"groundtruth.txt: line 1: expected 8"),
    (lambda f: f.joinpath("groundtruth.txt").write_text("1000.0 1 2 3 0 0 0 0\n"), r"groundtruth.txt: .*zero quaternion"),
    (lambda f: f.joinpath("depth.txt").write_text("2000.0 depth/1000.005000.png\n"), r"depth.txt: no depth frame within"),
    (lambda f: os.remove(f / "depth.txt"), r"depth.txt: file not found"),
    (lambda f: f.joinpath("K.txt").write_text("1 2 3\n"), r"K.txt: intrinsics must hold 9 numbers"),
])
def test_malformed_sequences_are_refused_naming_the_file(tmp_path, edit, message):
    rgb, depth, poses = _frames(2)
    folder = tmp_path / "seq"
    write_sequence(folder, rgb, depth, poses, K)
    edit(folder)
    with pytest.raises(InputDataError, match=message):
        TumDataset(folder, "train")


def test_bad_image_files_are_refused_naming_the_file(tmp_path):
    rgb, depth, poses = _frames(2)
    folder = tmp_path / "seq"
    write_sequence(folder, rgb, depth, poses, K)
    dataset = TumDataset(folder, "train")
    cv2.imwrite(str(folder / "depth" / "1000.005000.png"), np.zeros(SHAPE, np.uint8))  # 8-bit, not 16-bit
    with pytest.raises(InputDataError, match=r"1000.005000.png: expected a 16-bit depth PNG"):
        dataset.load(0)
    cv2.imwrite(str(folder / "depth" / "1000.038333.png"), np.zeros((3, 4), np.uint16))
    with pytest.raises(InputDataError, match=r"1000.038333.png: depth has shape \(3, 4\), expected \(6, 8\)"):
        dataset.load(1)
    os.remove(folder / "rgb" / "1000.000000.png")
    with pytest.raises(InputDataError, match=r"1000.000000.png: file not found"):
        dataset.load_rgb(0)
    with pytest.raises(InputDataError, match="no TUM sequence found"):
        TumDataset(tmp_path / "seq" / "rgb", "train")


@pytest.mark.parametrize("style", ["rooms", "furnished"])
def test_synthetic_scenes_written_as_tum_sequences_read_back(tmp_path, style):
    """`jaxdc synth --format tum`: train/ and test/ sequences that TumDataset reads frame for frame, with the
    rendered K and poses and, as depth, the sensor's (furnished: noisy, with holes) or else the true depth,
    at the format's 1/5000 m steps. Control: the furnished files do not hold the true depth."""
    from jaxdc.data.synth import render_sequence, scene_seed, write_tum_dataset
    root = write_tum_dataset(tmp_path / "tum", scenes=2, frames=3, height=24, width=32, seed=5, test_scenes=1,
                             style=style)
    for split, scene in (("train", 0), ("test", 1)):
        dataset = TumDataset(root, split, num_sparse=10)
        sequence = render_sequence(scene_seed(5, scene), 3, 24, 32, style=style)
        depth = sequence.depth if sequence.sensor_depth is None else sequence.sensor_depth
        assert len(dataset) == 3 and dataset.frame_key(0).startswith(f"scene_{scene:03d}/")
        for i in range(3):
            frame = dataset.load(i)
            np.testing.assert_allclose(frame["gt"][..., 0], np.round(depth[i] * 5000) / 5000, atol=1e-6)
            np.testing.assert_allclose(frame["K"], sequence.K, atol=1e-6)
            np.testing.assert_allclose(frame["cam_to_world"], sequence.cam_to_world[i], atol=1e-6)
        if style == "furnished":
            assert np.abs(frame["gt"][..., 0] - sequence.depth[2]).max() > 1e-3
    with pytest.raises(InputDataError, match="exists already"):
        write_tum_dataset(tmp_path / "tum", scenes=2, frames=3, height=24, width=32, seed=5, test_scenes=1)
