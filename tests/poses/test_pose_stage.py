"""The pose stage: all pairs of a reader, resume without recomputation, determinism, dataset poses."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from jaxdc.data.sparse import sample_uniform
from jaxdc.data.synth import render_sequence
from jaxdc.errors import InputDataError
from jaxdc.poses import estimate, stage
from jaxdc.poses.config import PoseConfig
from jaxdc.poses.table import PoseTable, PoseTableMismatch

FRAMES, HEIGHT, WIDTH, OFFSETS = 5, 96, 128, (-2, 2)


class TinyReader:
    """A dataset reader over one rendered sequence, with VoidDataset's methods and adjacency rule."""

    def __init__(self, seed: int = 3, keys_prefix: str = "seq"):
        self.sequence = render_sequence(seed, FRAMES, HEIGHT, WIDTH)
        self.sparse = [sample_uniform(d, 500, np.random.default_rng(k))[..., None]
                       for k, d in enumerate(self.sequence.depth)]
        self.prefix = keys_prefix

    def __len__(self) -> int:
        return FRAMES

    def frame_key(self, i: int) -> str:
        return f"{self.prefix}/{i:06d}"

    def adjacent_index(self, i: int) -> tuple[int, ...]:
        return tuple(i + o if 0 <= i + o < FRAMES else i - o for o in OFFSETS)

    def source_files(self, i: int) -> tuple[str, ...]:
        return ()  # rendered in memory: no files for the content digest

    def load(self, i: int) -> dict:
        return {"rgb": self.sequence.rgb[i], "sparse": self.sparse[i], "K": self.sequence.K.astype(np.float32),
                "cam_to_world": self.sequence.cam_to_world[i]}


def same_reader(reader: TinyReader) -> TinyReader:
    """Module-level, so that functools.partial(same_reader, reader) pickles into spawned workers."""
    return reader


@pytest.fixture(scope="module")
def reader():
    return TinyReader()


def _settings(source="sift_pnp", config=PoseConfig()):
    return stage.pose_settings(source, "synthetic", OFFSETS, config)


def _build(reader, out=None, workers=1, source="sift_pnp", config=PoseConfig()):
    return stage.build_pose_table(functools.partial(same_reader, reader), "/data/tiny", "train",
                                  _settings(source, config), config, workers=workers, out=out, progress=False)


@pytest.fixture(scope="module")
def table(reader):
    return _build(reader)


def _assert_same(a: PoseTable, b: PoseTable) -> None:
    np.testing.assert_array_equal(a.frame_keys, b.frame_keys)
    np.testing.assert_array_equal(a.adjacent_keys, b.adjacent_keys)
    np.testing.assert_array_equal(a.T, b.T)
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_array_equal(a.status, b.status)
    assert a.qc.keys() == b.qc.keys()
    for name in a.qc:
        np.testing.assert_array_equal(a.qc[name], b.qc[name])


def test_every_adjacent_pair_gets_an_accurate_pose(reader, table):
    assert len(table) == len(stage.enumerate_pairs(reader)) == 6
    for i in range(FRAMES):
        for j in reader.adjacent_index(i):
            T, valid = table.lookup(reader.frame_key(i), reader.frame_key(j))
            assert valid
            truth = np.linalg.inv(reader.sequence.cam_to_world[j]) @ reader.sequence.cam_to_world[i]
            np.testing.assert_allclose(T, truth, atol=0.05)  # 96x128: ~1-3 cm errors (test_pose_estimate)
    # the stage records each valid pair's error against the dataset's own poses
    assert np.all(table.qc["reference_rotation_error_deg"] < 1.0)
    assert np.all(table.qc["reference_translation_error_m"] < 0.05)
    assert table.summary()["success_rate"] == 1.0


def test_resume_computes_only_missing_pairs(reader, table, tmp_path, monkeypatch):
    calls = []
    real = estimate.estimate_from_features

    def counting(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(estimate, "estimate_from_features", counting)
    out = str(tmp_path / "poses_train.npz")
    # an interrupted run: the table holds only the first 4 of 6 pairs
    PoseTable.from_rows(table.dataset, table.settings, stage.QC_FIELDS,
                        [table.row(f, a) for f, a in zip(table.frame_keys[:4], table.adjacent_keys[:4])]).save(out)
    resumed = _build(reader, out=out)
    assert len(calls) == 2
    _assert_same(resumed, table)
    _assert_same(PoseTable.load(out), table)
    calls.clear()
    _build(reader, out=out)
    assert calls == []


def test_resume_refuses_other_settings_or_dataset(reader, table, tmp_path):
    out = str(tmp_path / "poses_train.npz")
    table.save(out)
    with pytest.raises(PoseTableMismatch, match="other settings.*pose_config"):
        _build(reader, out=out, config=PoseConfig(ratio=0.7))
    with pytest.raises(PoseTableMismatch, match="another dataset: fingerprint"):
        stage.build_pose_table(functools.partial(same_reader, TinyReader(keys_prefix="other")), "/data/tiny", "train",
                               _settings(), PoseConfig(), workers=1, out=out, progress=False)


def test_runs_are_deterministic_whatever_the_worker_count(reader, table, monkeypatch):
    _assert_same(_build(reader), table)
    monkeypatch.setattr(stage, "MIN_FRAMES_PER_WORKER", 1)  # use the worker pool even for 5 frames
    monkeypatch.setattr(stage, "PairSolver", None)  # proves the pairs are solved in the (fresh) workers
    _assert_same(_build(reader, workers=2), table)


def test_dataset_source_uses_the_dataset_poses(reader):
    gt = _build(reader, source="dataset")
    assert gt.settings["source"] == "dataset" and "pose_config" not in gt.settings
    assert gt.valid.all()
    for f, a, T in zip(gt.frame_keys, gt.adjacent_keys, gt.T):
        i, j = int(f.split("/")[1]), int(a.split("/")[1])
        truth = np.linalg.inv(reader.sequence.cam_to_world[j]) @ reader.sequence.cam_to_world[i]
        np.testing.assert_allclose(T, truth, rtol=0, atol=1e-12)


def test_pairs_are_enumerated_in_frame_then_offset_order(reader):
    # frames 0, 1, 3, 4 see the same frame for both offsets (clipping): one pair each, not two
    assert stage.enumerate_pairs(reader) == [(0, 2), (1, 3), (2, 0), (2, 4), (3, 1), (4, 2)]


def test_poses_command_end_to_end(tmp_path, capsys):
    from jaxdc.cli import main
    from jaxdc.data.synth import render_dataset
    from jaxdc.data.void import VoidDataset
    from jaxdc.poses.table import DatasetId

    root = render_dataset(tmp_path / "synth", scenes=1, frames=4, height=HEIGHT, width=WIDTH, seed=0, test_scenes=0)
    assert main(["poses", "--data", root, "--split", "train", "--workers", "1"]) == 0
    void = VoidDataset(root, "train", adjacent_offsets=OFFSETS)
    expected = DatasetId.of_reader(void, "train")
    table = PoseTable.load(f"{root}/poses_train.npz", expect_dataset=expected)
    assert len(table) == len(stage.enumerate_pairs(void)) and table.valid.mean() >= 0.75
    assert table.settings["adjacent_offsets"] == list(OFFSETS)  # configs/synthetic.py's adjacency
    assert np.nanmax(table.qc["reference_translation_error_m"]) < 0.05
    capsys.readouterr()
    assert main(["poses", "--data", root, "--summary"]) == 0
    assert "pairs 6, valid" in capsys.readouterr().out
    gt_path = str(tmp_path / "gt.npz")
    assert main(["poses", "--data", root, "--source", "dataset", "--out", gt_path]) == 0
    gt = PoseTable.load(gt_path, expect_dataset=expected)
    T, valid = gt.lookup(void.frame_key(0), void.frame_key(2))
    truth = np.linalg.inv(void.load(2)["cam_to_world"]) @ void.load(0)["cam_to_world"]
    assert valid
    np.testing.assert_allclose(T, truth, atol=1e-6)


def test_nyu_dataset_is_read_with_the_nyu_reader(tmp_path):
    import cv2
    import h5py

    from jaxdc.config import apply_overrides, load_config

    sequence = render_sequence(1, 3, 240, 320)
    scene = tmp_path / "nyu" / "train" / "kitchen_0001"
    scene.mkdir(parents=True)
    for k in range(3):  # the release's raw 480x640 frames, numbered in steps of 5
        rgb = cv2.resize(np.round(sequence.rgb[k] * 255).astype(np.uint8), (640, 480), interpolation=cv2.INTER_LINEAR)
        depth = cv2.resize(sequence.depth[k], (640, 480), interpolation=cv2.INTER_NEAREST)
        with h5py.File(scene / f"{5 * k + 1:05d}.h5", "w") as f:
            f["rgb"] = rgb.transpose(2, 0, 1)
            f["depth"] = depth.astype(np.float32)
    config = apply_overrides(load_config("nyu"), ["poses.workers=1"])
    out = str(tmp_path / "poses.npz")
    assert stage.run_pose_command(config, data=str(tmp_path / "nyu"), split="train", out=out, workers=None,
                                  source=None, summary_only=False) == 0
    table = PoseTable.load(out)
    assert set(zip(table.frame_keys, table.adjacent_keys)) == {
        ("kitchen_0001/00001", "kitchen_0001/00006"), ("kitchen_0001/00006", "kitchen_0001/00001"),
        ("kitchen_0001/00006", "kitchen_0001/00011"), ("kitchen_0001/00011", "kitchen_0001/00006")}
    assert table.settings["sparse"] == {"num_sparse": 500, "seed": config.seed}
    assert table.valid.any()  # the NYU K differs a little from the renderer's, so not every pair must pass
    with pytest.raises(InputDataError, match="no camera pose"):
        stage.run_pose_command(config, data=str(tmp_path / "nyu"), split="train", out=str(tmp_path / "gt.npz"),
                               workers=1, source="dataset", summary_only=False)
