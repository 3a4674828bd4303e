"""VoidDataset on small files written in the real VOID release layout (and on `jaxdc synth` output)."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from jaxdc.data.void import VoidDataset, adjacent_table
from jaxdc.errors import InputDataError


@pytest.mark.parametrize("entries, poses", [("release", "list"), ("root", "folder")])
def test_values_round_trip_exactly(tmp_path, entries, poses, write_void_release):
    root, frames = write_void_release(tmp_path, entries_relative_to=entries, poses=poses)
    dataset = VoidDataset(root, "train", adjacent_offsets=(-2, 2))
    assert len(dataset) == len(frames)
    for i, frame in enumerate(frames):
        sample = dataset.load(i)
        assert dataset.frame_key(i) == frame["key"]
        np.testing.assert_array_equal(sample["rgb"], frame["rgb8"] / np.float32(255))
        np.testing.assert_array_equal(sample["sparse"][..., 0], frame["sparse16"] / np.float32(256))
        np.testing.assert_array_equal(sample["validity"][..., 0], frame["validity16"] > 0)
        np.testing.assert_array_equal(sample["gt"][..., 0], frame["gt16"] / np.float32(256))
        np.testing.assert_array_equal(sample["K"], frame["K"].astype(np.float32))
        np.testing.assert_array_equal(sample["cam_to_world"], frame["pose"])
        assert sample["rgb"].dtype == sample["sparse"].dtype == sample["K"].dtype == np.float32
        assert sample["sparse"].shape == sample["validity"].shape == sample["gt"].shape == (6, 8, 1)
        np.testing.assert_array_equal(dataset.load_rgb(i), sample["rgb"])


def test_adjacency_is_clipped_within_each_sequence(tmp_path, write_void_release):
    root, _ = write_void_release(tmp_path)  # seqA = frames 0..4, seqB = frames 5..8
    dataset = VoidDataset(root, "train", adjacent_offsets=(-2, 2))
    # Clipped to the sequence; where clipping returns the frame itself, the opposite offset is used.
    expected = [(2, 2), (0, 3), (0, 4), (1, 4), (2, 2), (7, 7), (5, 8), (5, 8), (6, 6)]
    assert [dataset.adjacent_index(i) for i in range(len(dataset))] == expected


def test_adjacency_follows_list_order_of_interleaved_sequences():
    table = adjacent_table(["a", "b", "a", "b", "a", "b"], (-1, 1), "list")
    np.testing.assert_array_equal(table, [[2, 2], [3, 3], [0, 4], [1, 5], [2, 2], [3, 3]])


def test_sequence_shorter_than_offset_names_the_sequence(tmp_path, write_void_release):
    root, _ = write_void_release(tmp_path)
    with pytest.raises(InputDataError, match="sequence 'seqB' has 4 frames, too short for the adjacency offset 4"):
        VoidDataset(root, "train", adjacent_offsets=(-4, 4))
    assert len(VoidDataset(root, "train", adjacent_offsets=())) == 9  # eval needs no adjacent frames


def test_missing_optional_lists_fall_back(tmp_path, write_void_release):
    root, frames = write_void_release(tmp_path, poses=None)
    os.remove(os.path.join(root, "train_validity_map.txt"))
    os.remove(os.path.join(root, "train_ground_truth.txt"))
    sample = VoidDataset(root, "train", (-1, 1)).load(3)
    np.testing.assert_array_equal(sample["validity"][..., 0], frames[3]["sparse16"] > 0)
    np.testing.assert_array_equal(sample["gt"], 0.0)
    assert sample["cam_to_world"] is None


def test_validity_map_masks_sparse_depth(tmp_path, write_void_release):
    root, frames = write_void_release(tmp_path)
    # A sparse value where the validity map says 0 is not a measurement.
    sparse_path = os.path.join(root, "data", "seqA", "sparse_depth", frames[0]["key"].split("/")[1] + ".png")
    cv2.imwrite(sparse_path, frames[0]["gt16"])
    sample = VoidDataset(root, "train", (-1, 1)).load(0)
    np.testing.assert_array_equal(sample["sparse"][..., 0],
                                  np.where(frames[0]["validity16"] > 0, frames[0]["gt16"] / np.float32(256), 0))


def test_sparse_variant_reads_its_own_lists(tmp_path, write_void_release):
    root, frames = write_void_release(tmp_path)
    for kind in ("sparse_depth", "validity_map"):
        with open(os.path.join(root, f"train_{kind}.txt")) as f:
            lines = f.read().split()
        with open(os.path.join(root, f"train_{kind}_uniform_1.txt"), "w") as f:
            f.write("\n".join(line.replace(f"/{kind}/", f"/{kind}_uniform_1/") for line in lines))
        for seq in ("seqA", "seqB"):
            os.makedirs(os.path.join(root, "data", seq, f"{kind}_uniform_1"))
    for frame in frames:
        seq, ts = frame["key"].split("/")
        one = np.zeros_like(frame["sparse16"])
        one[2, 3] = 512
        cv2.imwrite(os.path.join(root, "data", seq, "sparse_depth_uniform_1", ts + ".png"), one)
        cv2.imwrite(os.path.join(root, "data", seq, "validity_map_uniform_1", ts + ".png"), (one > 0) * np.uint16(256))
    sample = VoidDataset(root, "train", (-1, 1), sparse_variant="uniform_1").load(4)
    assert np.count_nonzero(sample["sparse"]) == 1 and sample["sparse"][2, 3, 0] == 2.0
    with pytest.raises(InputDataError, match="train_sparse_depth_uniform_9.txt: list file not found"):
        VoidDataset(root, "train", (-1, 1), sparse_variant="uniform_9")


def _rewrite_list(root, kind, edit):
    path = os.path.join(root, f"train_{kind}.txt")
    with open(path) as f:
        lines = f.read().split()
    with open(path, "w") as f:
        f.write("\n".join(edit(lines)) + "\n")


@pytest.mark.parametrize("edit, kind, problem", [
    (lambda lines: lines[:-1], "sparse_depth", "has 8 entries but .*train_image.txt has 9"),
    (lambda lines: [lines[1], lines[0]] + lines[2:], "ground_truth", "line 1 .* does not match the image list"),
    (lambda lines: ["void_500/data/nowhere/image/1.png"] + lines[1:], "image", "exists neither under"),
    (lambda lines: [], "image", "list file is empty"),
])
def test_bad_list_files_are_refused(tmp_path, edit, kind, problem, write_void_release):
    root, _ = write_void_release(tmp_path)
    _rewrite_list(root, kind, edit)
    with pytest.raises(InputDataError, match=problem):
        VoidDataset(root, "train", (-1, 1))


def test_duplicate_frames_are_refused(tmp_path, write_void_release):
    root, _ = write_void_release(tmp_path)
    for kind in ("image", "sparse_depth", "validity_map", "ground_truth", "intrinsics", "absolute_pose"):
        _rewrite_list(root, kind, lambda lines: [lines[0]] + lines[:-1])
    with pytest.raises(InputDataError, match="frame 'seqA/1552097915.7022' is listed more than once"):
        VoidDataset(root, "train", (-1, 1))


def test_missing_list_and_root_are_refused(tmp_path, write_void_release):
    root, _ = write_void_release(tmp_path)
    with pytest.raises(InputDataError, match="test_image.txt: list file not found"):
        VoidDataset(root, "test", (-1, 1))
    with pytest.raises(InputDataError, match="dataset root not found"):
        VoidDataset(tmp_path / "nothing", "train")


def test_bad_files_are_reported_at_load(tmp_path, write_void_release):
    root, frames = write_void_release(tmp_path)
    seq, ts = frames[1]["key"].split("/")
    os.remove(os.path.join(root, "data", seq, "image", ts + ".png"))
    cv2.imwrite(os.path.join(root, "data", seq, "ground_truth", frames[2]["key"].split("/")[1] + ".png"),
                np.zeros((5, 8), np.uint16))
    for k, folder, shape in ((3, "sparse_depth", (6, 7)), (4, "validity_map", (7, 8))):
        cv2.imwrite(os.path.join(root, "data", seq, folder, frames[k]["key"].split("/")[1] + ".png"),
                    np.zeros(shape, np.uint16))
    with open(os.path.join(root, "data", "seqB", "K.txt"), "w") as f:
        f.write("30 0 3.5\n0 31 2.5\n0 0 0\n")
    dataset = VoidDataset(root, "train", (-1, 1))
    with pytest.raises(InputDataError, match=f"{ts}.png: file not found"):
        dataset.load(1)
    with pytest.raises(InputDataError, match="ground_truth/[^:]*: is 5x8 pixels, but the frame's other files "
                                             r"\(image, sparse_depth, validity_map\) are 6x8"):
        dataset.load(2)
    with pytest.raises(InputDataError, match="sparse_depth/[^:]*: is 6x7 pixels"):
        dataset.load(3)
    with pytest.raises(InputDataError, match="validity_map/[^:]*: is 7x8 pixels"):
        dataset.load(4)
    with pytest.raises(InputDataError, match="seqB.K.txt: last row of K"):
        dataset.load(6)


def test_a_wrongly_sized_image_is_blamed_not_its_sparse_file(tmp_path, write_void_release):
    root, frames = write_void_release(tmp_path)
    seq, ts = frames[0]["key"].split("/")
    cv2.imwrite(os.path.join(root, "data", seq, "image", ts + ".png"), np.zeros((5, 8, 3), np.uint8))
    with pytest.raises(InputDataError, match=f"image/{ts}.png: is 5x8 pixels, but the frame's other files "
                                             r"\(sparse_depth, validity_map, ground_truth\) are 6x8"):
        VoidDataset(root, "train", (-1, 1)).load(0)
    os.remove(os.path.join(root, "train_validity_map.txt"))
    os.remove(os.path.join(root, "train_ground_truth.txt"))
    # one image against one sparse map: no majority, so both are named
    with pytest.raises(InputDataError, match=f"image/{ts}.png: image is 5x8 pixels, but .*sparse_depth/{ts}.png is "
                                             "6x8"):
        VoidDataset(root, "train", (-1, 1)).load(0)


def test_reads_the_synthetic_dataset(tmp_path):
    from jaxdc.data import synth

    root = synth.render_dataset(tmp_path / "synth", scenes=2, frames=4, height=12, width=16, seed=3, test_scenes=1)
    train = VoidDataset(root, "train", adjacent_offsets=(-1, 1))
    test = VoidDataset(root, "test", adjacent_offsets=(), sparse_variant="features_150")
    assert len(train) == len(test) == 4
    assert train.frame_key(0) == "scene_000/000000" and test.frame_key(0) == "scene_001/000000"
    sample = train.load(1)
    np.testing.assert_allclose(sample["K"], synth.nyu_intrinsics(12, 16), rtol=1e-6)
    assert sample["cam_to_world"].shape == (4, 4)
    # Uniform default variant: min(500, 12*16) points, each equal to the ground truth there.
    mask = sample["sparse"] > 0
    assert mask.sum() == 12 * 16
    np.testing.assert_array_equal(sample["sparse"][mask], sample["gt"][mask])
    assert (test.load(0)["sparse"] > 0).sum() == 150


def test_validation_split_holds_out_the_last_sequences_of_train(tmp_path, write_void_release):
    root, frames = write_void_release(tmp_path, sequences=(("seqA", 3), ("seqB", 3), ("seqC", 2)))
    whole = VoidDataset(root, "train", adjacent_offsets=(-1, 1))
    train = VoidDataset(root, "train", adjacent_offsets=(-1, 1), val_scenes=1)
    val = VoidDataset(root, "val", adjacent_offsets=(-1, 1), val_scenes=1)
    keys = lambda d: [d.frame_key(i) for i in range(len(d))]  # noqa: E731
    assert keys(whole) == [f["key"] for f in frames]
    assert keys(val) == [f["key"] for f in frames if f["key"].startswith("seqC/")]
    assert keys(train) == [f["key"] for f in frames if not f["key"].startswith("seqC/")]
    assert val.adjacent_index(0) == (1, 1)  # adjacency within the held-out list
    np.testing.assert_array_equal(val.load(1)["gt"][..., 0] * 256, frames[-1]["gt16"])  # its own files
    two = VoidDataset(root, "val", adjacent_offsets=(-1, 1), val_scenes=2)
    assert {k.split("/")[0] for k in keys(two)} == {"seqB", "seqC"}  # negative control: the count matters


@pytest.mark.parametrize("val_scenes, split, problem", [(0, "val", "no validation split"),
                                                        (3, "train", "cannot hold out data.val_scenes=3 of its 3")])
def test_validation_split_without_held_out_or_remaining_sequences_is_refused(tmp_path, write_void_release,
                                                                            val_scenes, split, problem):
    root, _ = write_void_release(tmp_path, sequences=(("seqA", 3), ("seqB", 3), ("seqC", 2)))
    with pytest.raises(InputDataError, match=problem):
        VoidDataset(root, split, adjacent_offsets=(-1, 1), val_scenes=val_scenes)
