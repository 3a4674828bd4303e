"""grain pipelines: contract shapes, pose join, determinism, resume, eval batches."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from jaxdc.config import Config
from jaxdc.data import pipeline
from jaxdc.data.config import DataConfig
from jaxdc.data.void import VoidDataset
from jaxdc.errors import InputDataError
from jaxdc.train.config import TrainConfig

F = np.diag([-1.0, 1.0, 1.0, 1.0])


class FakePoses:
    """T_ij = inv(P_j) P_i from the written camera-to-world poses; pairs into frame `invalid` are invalid."""

    def __init__(self, reader, invalid: int | None = 3):
        self.poses = {reader.frame_key(i): reader.load(i)["cam_to_world"] for i in range(len(reader))}
        self.invalid_target = None if invalid is None else reader.frame_key(invalid)

    def lookup(self, frame_key, adjacent_key):
        T = np.linalg.inv(self.poses[adjacent_key]) @ self.poses[frame_key]
        return T.astype(np.float32), adjacent_key != self.invalid_target


@pytest.fixture(scope="module")
def void_root(tmp_path_factory, write_void_release):
    root, _ = write_void_release(tmp_path_factory.mktemp("void"))  # 9 frames of 6x8 in two sequences
    return root


def make_config(root, **data):
    fields = dict(dataset="void", root=root, height=4, width=6, adjacent_offsets=(-1, 1), read_threads=0, prefetch=0)
    fields.update(data)
    return Config(seed=0, data=DataConfig(**fields), train=TrainConfig(batch_size=2))


@pytest.fixture
def fake_table(monkeypatch):
    monkeypatch.setattr(pipeline, "load_pose_table", lambda data, reader: FakePoses(reader))


def take(iterator, count):
    return [next(iterator) for _ in range(count)]


def assert_batches_equal(a, b):
    for x, y in zip(a, b):
        assert x.keys() == y.keys()
        for key in x:
            np.testing.assert_array_equal(x[key], y[key], err_msg=key)


def test_batches_follow_the_contract(void_root, fake_table):
    batch = next(pipeline.make_train_iterator(make_config(void_root)))
    shapes = {key: (value.shape, value.dtype) for key, value in batch.items()}
    f32 = np.dtype(np.float32)
    assert shapes == {"rgb": ((2, 4, 6, 3), f32), "sparse": ((2, 4, 6, 1), f32), "gt": ((2, 4, 6, 1), f32),
                      "K": ((2, 3, 3), f32), "rgb_adj": ((2, 2, 4, 6, 3), f32), "pose": ((2, 2, 4, 4), f32),
                      "pose_valid": ((2, 2), f32), "index": ((2,), np.dtype(np.int32))}


def test_pose_join_and_adjacent_frames_without_augmentation(void_root, fake_table):
    config = make_config(void_root, augment=False)
    reader = VoidDataset(void_root, "train", (-1, 1))
    poses = FakePoses(reader)
    seen_invalid = False
    for batch in take(pipeline.make_train_iterator(config), 4):
        for b, i in enumerate(batch["index"]):
            frame = reader.load(int(i))
            np.testing.assert_array_equal(batch["rgb"][b], frame["rgb"][1:5, 1:7])  # centre crop of 6x8
            np.testing.assert_array_equal(batch["sparse"][b], frame["sparse"][1:5, 1:7])
            np.testing.assert_allclose(batch["K"][b], frame["K"] - np.array([[0, 0, 1], [0, 0, 1], [0, 0, 0]]))
            for k, j in enumerate(reader.adjacent_index(int(i))):
                np.testing.assert_array_equal(batch["rgb_adj"][b, k], reader.load_rgb(j)[1:5, 1:7])
                T, valid = poses.lookup(reader.frame_key(int(i)), reader.frame_key(j))
                assert batch["pose_valid"][b, k] == float(valid)
                np.testing.assert_allclose(batch["pose"][b, k], T if valid else np.eye(4), atol=1e-6)
                seen_invalid |= not valid
    assert seen_invalid  # the identity rule was exercised


def test_flipped_samples_carry_the_mirrored_pose(void_root, fake_table):
    config = make_config(void_root, flip_prob=1.0)
    reader = VoidDataset(void_root, "train", (-1, 1))
    poses = FakePoses(reader)
    batch = next(pipeline.make_train_iterator(config))
    for b, i in enumerate(batch["index"]):
        for k, j in enumerate(reader.adjacent_index(int(i))):
            T, valid = poses.lookup(reader.frame_key(int(i)), reader.frame_key(j))
            np.testing.assert_allclose(batch["pose"][b, k], F @ T @ F if valid else np.eye(4), atol=1e-6)


def test_same_seed_same_batches_and_epochs_drop_the_remainder(void_root, fake_table):
    config = make_config(void_root)
    first = take(pipeline.make_train_iterator(config), 6)
    assert_batches_equal(first, take(pipeline.make_train_iterator(config), 6))
    other = take(pipeline.make_train_iterator(dataclasses.replace(config, seed=1)), 6)
    assert not all(np.array_equal(a["index"], b["index"]) for a, b in zip(first, other))
    # 9 frames, batch 2: an epoch is 4 batches of 8 distinct frames; the next epoch is reshuffled.
    epoch = np.concatenate([b["index"] for b in first[:4]])
    assert len(set(epoch.tolist())) == 8
    assert pipeline.steps_per_epoch(config) == 4


def test_start_step_and_state_resume(void_root, fake_table):
    config = make_config(void_root, read_threads=2, prefetch=2)
    iterator = pipeline.make_train_iterator(config)
    reference = take(iterator, 3)
    state = iterator.get_state()
    following = take(iterator, 2)
    resumed = pipeline.make_train_iterator(config)
    resumed.set_state(state)
    assert_batches_equal(following, take(resumed, 2))
    assert_batches_equal(reference[2:] + following, take(pipeline.make_train_iterator(config, start_step=2), 3))


def test_worker_processes_give_the_same_batches(void_root):
    config = make_config(void_root)
    reader = VoidDataset(void_root, "train", (-1, 1))
    dataset = pipeline.build_train_dataset(reader, FakePoses(reader), config.data, 2, seed=0)
    in_process = take(pipeline.iterate(dataset, config.data), 3)
    workers = pipeline.iterate(dataset, dataclasses.replace(config.data, num_workers=1, prefetch=1))
    assert_batches_equal(in_process, take(workers, 3))


def test_real_pose_table_is_joined_and_checked(void_root):
    from jaxdc.poses.table import DatasetId, PoseTable

    config = make_config(void_root, augment=False, pose_table=f"{void_root}/poses_train_test.npz")
    with pytest.raises(InputDataError, match="pose table not found"):
        pipeline.make_train_iterator(config)
    reader = VoidDataset(void_root, "train", (-1, 1))
    fake = FakePoses(reader)
    pairs = sorted({(reader.frame_key(i), reader.frame_key(j)) for i in range(len(reader))
                    for j in reader.adjacent_index(i)})
    dataset = DatasetId.of_reader(reader, "train")
    rows = [(a, b, *fake.lookup(a, b), {"status": "ok"}) for a, b in pairs]
    PoseTable.from_rows(dataset, {}, [], rows[1:]).save(config.data.pose_table)
    with pytest.raises(InputDataError, match="no pose for frame"):
        pipeline.make_train_iterator(config)
    PoseTable.from_rows(dataset, {}, [], rows).save(config.data.pose_table)
    batch = next(pipeline.make_train_iterator(config))
    i, j = int(batch["index"][0]), reader.adjacent_index(int(batch["index"][0]))[1]
    T, valid = fake.lookup(reader.frame_key(i), reader.frame_key(j))
    np.testing.assert_allclose(batch["pose"][0, 1], T if valid else np.eye(4), atol=1e-6)


def test_adjacent_frame_with_other_intrinsics_is_refused(tmp_path, write_void_release):
    root, _ = write_void_release(tmp_path)
    np.savetxt(f"{root}/data/seqA/K2.txt", [[30.0, 0, 3.4], [0, 30.0, 2.5], [0, 0, 1]])
    with open(f"{root}/train_intrinsics.txt") as f:
        lines = f.read().split()
    lines[1] = lines[1].replace("K.txt", "K2.txt")  # frame 1, the adjacent frame of frame 0
    with open(f"{root}/train_intrinsics.txt", "w") as f:
        f.write("\n".join(lines) + "\n")
    loader = pipeline.TrainSampleLoader(VoidDataset(root, "train", (-1, 1)), None, make_config(root).data)
    with pytest.raises(InputDataError, match="adjacent frame has other intrinsics"):
        loader(0, np.random.default_rng(0))


def test_void_eval_batches_pick_the_density_and_pad(tmp_path, write_void_release):
    root_500, _ = write_void_release(tmp_path, density=500, seed=0)
    root_150, frames_150 = write_void_release(tmp_path, density=150, seed=1)
    config = make_config(root_500, eval_batch_size=4)
    batches = pipeline.make_eval_batches(config, None, "train", 150)
    assert batches.reader.root == root_150 and len(batches) == 3 and batches.num_images == 9
    out = list(batches)
    assert len(out) == 3 and out[0]["rgb"].shape == (4, 6, 8, 3)
    assert set(out[0]) == {"rgb", "sparse", "gt", "K", "index"}
    np.testing.assert_array_equal(out[2]["index"], [8, -1, -1, -1])
    np.testing.assert_array_equal(out[1]["sparse"][0, ..., 0], frames_150[4]["sparse16"] / np.float32(256))
    cropped = next(iter(pipeline.make_eval_batches(dataclasses.replace(
        config, data=dataclasses.replace(config.data, eval_height=4, eval_width=4)), None, "train", None)))
    assert cropped["rgb"].shape == (4, 4, 4, 3)
    half_set = dataclasses.replace(config, data=dataclasses.replace(config.data, eval_height=4))
    with pytest.raises(ValueError, match="set both"):
        pipeline.make_eval_batches(half_set, None, "train", None)
    with pytest.raises(InputDataError, match="void_1500"):
        pipeline.make_eval_batches(config, None, "train", 1500)


def test_synthetic_eval_batches_use_the_variant(tmp_path):
    from jaxdc.data import synth

    root = synth.render_dataset(tmp_path, scenes=2, frames=3, height=24, width=32, seed=0, test_scenes=1)
    config = make_config(root, dataset="synthetic")
    for sparsity, count in ((200, 200), ("features_150", 150), (None, 500)):
        batch = next(iter(pipeline.make_eval_batches(config, root, "test", sparsity)))
        assert np.count_nonzero(batch["sparse"][0]) == count


def test_nyu_eval_draws_are_fixed_per_image(tmp_path, write_nyu):
    write_nyu(tmp_path, split="val", scenes=(("official", ("00001", "00002")),))
    config = make_config(str(tmp_path), dataset="nyu", eval_batch_size=2)
    config = dataclasses.replace(config, eval=dataclasses.replace(config.eval, seed=5))
    first = list(pipeline.make_eval_batches(config, None, "test", 200))
    again = list(pipeline.make_eval_batches(config, None, "test", 200))
    assert len(first) == 1 and first[0]["rgb"].shape == (2, 228, 304, 3)
    assert np.count_nonzero(first[0]["sparse"][0]) == np.count_nonzero(first[0]["sparse"][1]) == 200
    assert_batches_equal(first, again)
    assert not np.array_equal(first[0]["sparse"][0] > 0, first[0]["sparse"][1] > 0)
    other_seed = dataclasses.replace(config, eval=dataclasses.replace(config.eval, seed=6))
    other = next(iter(pipeline.make_eval_batches(other_seed, None, "test", 200)))  # the draws follow eval.seed
    assert not np.array_equal(other["sparse"][0] > 0, first[0]["sparse"][0] > 0)


def warp_error(batch, pose, warp_numpy):
    """Mean |rgb_i - rgb_adj_0 warped into view i| over co-visible pixels (gt depth, numpy bilinear)."""
    errors = []
    for n in range(len(batch["rgb"])):
        warped, _, inside = warp_numpy(batch["rgb_adj"][n, 0], batch["gt"][n, ..., 0], batch["K"][n], pose[n, 0])
        errors.append(np.abs(warped - batch["rgb"][n])[inside].mean())
    return float(np.mean(errors))


def test_augmented_synthetic_batches_are_photometrically_consistent(tmp_path, warp_numpy):
    """End to end: rendered frames, GT poses, scale + crop + flip + jitter; the warp with the batch's pose
    and K matches the frame, the identity or the un-mirrored pose does not."""
    from jaxdc.data import synth

    root = synth.render_dataset(tmp_path, scenes=1, frames=6, height=96, width=128, seed=0)
    reader = VoidDataset(root, "train", (-3, 3))
    data = DataConfig(dataset="synthetic", root=root, height=64, width=96, adjacent_offsets=(-3, 3),
                      scale_range=(1.0, 1.5), flip_prob=1.0, read_threads=0, prefetch=0)
    dataset = pipeline.build_train_dataset(reader, FakePoses(reader, invalid=None), data, 3, seed=0)
    batch = next(pipeline.iterate(dataset, data))
    assert np.all(batch["pose_valid"][:, 0] == 1)
    correct = warp_error(batch, batch["pose"], warp_numpy)
    identity = warp_error(batch, np.broadcast_to(np.eye(4, dtype=np.float32), batch["pose"].shape), warp_numpy)
    unmirrored = warp_error(batch, F @ batch["pose"] @ F, warp_numpy)
    assert correct < 0.7 * identity and correct < 0.7 * unmirrored, (correct, identity, unmirrored)


def test_training_leaves_out_the_validation_sequence_and_joins_the_whole_lists_pose_table(void_root):
    from jaxdc.poses.table import DatasetId, PoseTable

    whole = VoidDataset(void_root, "train", (-1, 1))  # seqA (5 frames), seqB (4)
    fake = FakePoses(whole, invalid=None)
    pairs = sorted({(whole.frame_key(i), whole.frame_key(j)) for i in range(len(whole))
                    for j in whole.adjacent_index(i)})
    dataset = DatasetId.of_reader(whole, "train")
    table = f"{void_root}/poses_train_whole.npz"
    PoseTable.from_rows(dataset, {}, [], [(a, b, *fake.lookup(a, b), {"status": "ok"}) for a, b in pairs]).save(table)
    config = make_config(void_root, augment=False, pose_table=table, val_scenes=1)
    train = pipeline.open_reader(config.data, "train")
    assert {train.frame_key(i).split("/")[0] for i in range(len(train))} == {"seqA"}
    assert pipeline.steps_per_epoch(config) == 5 // 2
    iterator = pipeline.make_train_iterator(config)  # the whole list's table is accepted
    seen = {int(i) for _ in range(4) for i in next(iterator)["index"]}
    assert seen <= set(range(len(train)))  # indices into the train reader: seqA only
    assert pipeline.steps_per_epoch(make_config(void_root)) == 9 // 2  # negative control: without hold-out
