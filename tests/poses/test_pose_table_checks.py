"""A pose table is refused when it is stale, damaged or holds unusable poses: one clear error each."""

from __future__ import annotations

import os
import pickle

import numpy as np
import pytest

from jaxdc.config import load_config
from jaxdc.data.synth import render_dataset
from jaxdc.data.void import VoidDataset
from jaxdc.errors import InputDataError
from jaxdc.poses import stage
from jaxdc.poses.table import DatasetId, PoseTable, PoseTableMismatch

KEYS = ["seq/000000", "seq/000001"]


def rotation_y(degrees):
    a = np.radians(degrees)
    T = np.eye(4)
    T[:3, :3] = [[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]
    return T


def table_with(T, valid=True, settings=None):
    rows = [("seq/000000", "seq/000001", rotation_y(2.0), True, {"status": "ok"}),
            ("seq/000001", "seq/000000", T, valid, {"status": "ok" if valid else "too_few_inliers"})]
    return PoseTable.from_rows(DatasetId.of("/d/synth", "train", KEYS),
                               settings or {"source": "sift_pnp", "pose_config": {"max_translation_m": 1.0,
                                                                                  "max_rotation_deg": 30.0}},
                               (), rows)


def translated(t):
    T = rotation_y(1.0)
    T[:3, 3] = t
    return T


@pytest.mark.parametrize("T, problem", [
    (np.full((4, 4), np.nan), "has a non-finite T"),
    (translated([1e30, 0, 0]), "moves 1e\\+30 m, beyond the table's limit of 1 m"),
    (translated([0.0, 1.5, 0]), "moves 1.5 m"),
    (rotation_y(45.0), "turns 45 deg, beyond the table's limit of 30 deg"),
    (np.diag([2.0, 2.0, 2.0, 1.0]), "has a T that is not a rigid transform"),
    (np.diag([-1.0, 1.0, 1.0, 1.0]), "has a T that is not a rigid transform"),  # a reflection, det -1
])
def test_unusable_poses_are_refused_naming_the_pair(tmp_path, T, problem):
    path = table_with(T).save(tmp_path / "t.npz")
    with pytest.raises(InputDataError, match=f"pair 'seq/000001' -> 'seq/000000' \\(row 1, 1 such rows\\) {problem}"):
        PoseTable.load(path)


def test_usable_poses_pass_and_invalid_rows_are_not_judged(tmp_path):
    # negative controls: a pose just inside the limits loads, and so does a far-off T on an invalid row
    # (the pipeline uses the identity for it); NaN stays refused even there
    PoseTable.load(table_with(translated([0.0, 0.99, 0])).save(tmp_path / "inside.npz"))
    PoseTable.load(table_with(rotation_y(29.9)).save(tmp_path / "turn.npz"))
    PoseTable.load(table_with(translated([5.0, 0, 0]), valid=False).save(tmp_path / "invalid.npz"))
    with pytest.raises(InputDataError, match="non-finite T"):
        PoseTable.load(table_with(np.full((4, 4), np.nan), valid=False).save(tmp_path / "nan.npz"))


def test_dataset_pose_tables_use_the_default_limits(tmp_path):
    settings = {"source": "dataset"}
    with pytest.raises(InputDataError, match="beyond the table's limit of 1 m"):
        PoseTable.load(table_with(translated([2.0, 0, 0]), settings=settings).save(tmp_path / "gt.npz"))


def test_summary_refuses_an_unusable_table(tmp_path, capsys):
    from jaxdc.cli import main

    path = table_with(translated([1e30, 0, 0])).save(tmp_path / "t.npz")
    with pytest.raises(SystemExit) as exit_:
        main(["poses", "--data", str(tmp_path), "--out", path, "--summary"])
    assert exit_.value.code == 1
    err = capsys.readouterr().err
    assert "moves 1e+30 m" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_truncated_and_foreign_files_are_one_clear_error(tmp_path):
    path = table_with(rotation_y(1.0)).save(tmp_path / "t.npz")
    data = open(path, "rb").read()
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputDataError, match="truncated.npz: not a pose table: not a NumPy .npz archive"):
        PoseTable.load(truncated)
    pickled = tmp_path / "pickled.npz"
    pickled.write_bytes(pickle.dumps({"T": 1}))
    with pytest.raises(InputDataError, match="pickled.npz: not a pose table: not a NumPy .npz archive") as error:
        PoseTable.load(pickled)
    assert "pickled data" not in str(error.value)
    damaged = tmp_path / "damaged.npz"  # the zip directory is intact, a member's bytes are not
    member = data.index(b"T.npy") + 200
    damaged.write_bytes(data[:member] + bytes(64) + data[member + 64:])
    with pytest.raises(InputDataError, match="damaged.npz: "):
        PoseTable.load(damaged)
    with pytest.raises(InputDataError, match="is a folder, not a pose table file"):
        PoseTable.load(tmp_path)


def test_a_table_of_files_rendered_again_is_refused(tmp_path):
    """Re-rendering into the same folder with another seed keeps every frame name: only the content digest
    tells the old table from a new one."""
    root = str(tmp_path / "synth")
    config = load_config("synthetic", ["data.adjacent_offsets=(-1, 1)"])

    def make_table():
        return stage.run_pose_command(config, data=root, split="train", out=None, workers=1, source="dataset",
                                      summary_only=False)

    render_dataset(root, scenes=1, frames=3, height=24, width=32, seed=0, test_scenes=0)
    make_table()
    reader = VoidDataset(root, "train", (-1, 1))
    PoseTable.load(os.path.join(root, "poses_train.npz"), expect_dataset=DatasetId.of_reader(reader, "train"))
    render_dataset(root, scenes=1, frames=3, height=24, width=32, seed=1, test_scenes=0)
    expected = DatasetId.of_reader(reader, "train")
    with pytest.raises(PoseTableMismatch, match="made for other files \\(the dataset changed since\\): content"):
        PoseTable.load(os.path.join(root, "poses_train.npz"), expect_dataset=expected)
    with pytest.raises(PoseTableMismatch, match="made for other files"):
        make_table()  # the pose stage refuses to resume it too


def test_dataset_source_marks_pairs_beyond_the_limits_invalid():
    from jaxdc.poses.config import PoseConfig

    class TwoFrames:
        root = "/d/synth"

        def __len__(self):
            return 2

        def frame_key(self, i):
            return f"seq/{i:06d}"

        def adjacent_index(self, i):
            return (1 - i,)

        def source_files(self, i):
            return ()

        def load(self, i):
            pose = np.eye(4)
            pose[0, 3] = 2.0 * i  # 2 m between the frames: beyond max_translation_m = 1
            return {"rgb": np.zeros((8, 8, 3)), "sparse": np.zeros((8, 8, 1)), "K": np.eye(3), "cam_to_world": pose}

    settings = stage.pose_settings("dataset", "synthetic", (1,), PoseConfig())
    table = stage.build_pose_table(TwoFrames, "/d/synth", "train", settings, PoseConfig(), workers=1, progress=False)
    assert not table.valid.any() and set(table.status) == {"implausible_translation"}
