"""Pose table file format: round trip, lookups, version / dataset checks, summary."""

from __future__ import annotations

import json

import numpy as np
import pytest

from jaxdc.errors import InputDataError
from jaxdc.poses.table import FORMAT_VERSION, DatasetId, MissingPoseError, PoseTable, PoseTableMismatch

KEYS = ["seq/000000", "seq/000001", "seq/000002"]
QC = ("num_inliers", "translation_m")


def _pose(tx: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = [[np.cos(0.1), 0, np.sin(0.1)], [0, 1, 0], [-np.sin(0.1), 0, np.cos(0.1)]]
    T[:3, 3] = [tx, 0.01, -0.02]
    return T


def _table(root="/data/synth") -> PoseTable:
    rows = [("seq/000000", "seq/000001", _pose(0.1), True, {"num_inliers": 40, "translation_m": 0.1, "status": "ok"}),
            ("seq/000001", "seq/000000", _pose(-0.1), True, {"num_inliers": 20, "translation_m": 0.1, "status": "ok"}),
            ("seq/000001", "seq/000002", np.eye(4), False,
             {"num_inliers": 3, "translation_m": np.nan, "status": "too_few_inliers"}),
            ("seq/000002", "seq/000001", np.eye(4), False,
             {"num_inliers": np.nan, "translation_m": np.nan, "status": "no_sparse_depth"})]
    return PoseTable.from_rows(DatasetId.of(root, "train", KEYS), {"source": "sift_pnp", "adjacent_offsets": [-1, 1]},
                               QC, rows)


def test_round_trip_and_lookup(tmp_path):
    table = _table()
    path = table.save(tmp_path / "poses_train.npz")
    loaded = PoseTable.load(path, expect_dataset=DatasetId.of("/elsewhere/synth", "train", KEYS))
    assert len(loaded) == 4 and loaded.dataset == table.dataset and loaded.settings == table.settings
    np.testing.assert_array_equal(loaded.T, table.T)
    np.testing.assert_array_equal(loaded.valid, [True, True, False, False])
    np.testing.assert_array_equal(loaded.status, table.status)
    for name in QC:
        np.testing.assert_array_equal(loaded.qc[name], table.qc[name])
    T, valid = loaded.lookup("seq/000001", "seq/000000")
    assert T.dtype == np.float32 and T.shape == (4, 4) and valid is True
    np.testing.assert_allclose(T, _pose(-0.1), rtol=1e-6)
    T, valid = loaded.lookup("seq/000001", "seq/000002")
    assert valid is False
    np.testing.assert_array_equal(T, np.eye(4))
    # plain numpy can read the file without pickles, and the header is self-describing JSON
    with np.load(path, allow_pickle=False) as archive:
        header = json.loads(str(archive["header"]))
        assert archive["T"].shape == (4, 4, 4)
    assert header["version"] == FORMAT_VERSION and header["dataset"]["split"] == "train"
    assert header["qc_fields"] == list(QC) and "opencv" in header["software"]


def test_missing_entry_is_a_clear_key_error(tmp_path):
    table = PoseTable.load(_table().save(tmp_path / "t.npz"))
    with pytest.raises(MissingPoseError, match=r"t\.npz.*'seq/000000' -> adjacent 'seq/000002'") as info:
        table.lookup("seq/000000", "seq/000002")
    assert isinstance(info.value, KeyError) and isinstance(info.value, InputDataError)


def test_version_mismatch_is_refused(tmp_path):
    path = _table().save(tmp_path / "t.npz")
    with np.load(path, allow_pickle=False) as archive:
        arrays = {name: archive[name] for name in archive.files}
    header = json.loads(str(arrays["header"]))
    header["version"] = FORMAT_VERSION + 98
    arrays["header"] = np.array(json.dumps(header))
    np.savez(path, **arrays)
    with pytest.raises(PoseTableMismatch, match=f"version {FORMAT_VERSION + 98}"):
        PoseTable.load(path)


@pytest.mark.parametrize("other, field", [
    (DatasetId.of("/data/synth", "test", KEYS), "split"),
    (DatasetId.of("/data/synth", "train", KEYS[:2] + ["seq/000009"]), "fingerprint"),
    (DatasetId.of("/data/void_150", "train", KEYS), "name"),
])
def test_dataset_mismatch_is_refused(tmp_path, other, field):
    path = _table().save(tmp_path / "t.npz")
    with pytest.raises(PoseTableMismatch, match=f"another dataset: {field}"):
        PoseTable.load(path, expect_dataset=other)


def test_unreadable_files_are_input_errors(tmp_path):
    with pytest.raises(InputDataError, match="no such pose table"):
        PoseTable.load(tmp_path / "missing.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(InputDataError, match=r"not a jaxdc pose table \(a .npz of \['x'\], without a header\)"):
        PoseTable.load(tmp_path / "other.npz")
    (tmp_path / "garbage.npz").write_bytes(b"not a zip")
    with pytest.raises(InputDataError, match="not a NumPy .npz archive"):
        PoseTable.load(tmp_path / "garbage.npz")


def test_duplicate_pairs_are_refused():
    row = ("a", "b", np.eye(4), True, {"status": "ok"})
    with pytest.raises(InputDataError, match="duplicate"):
        PoseTable.from_rows(DatasetId.of("r", "train", ["a", "b"]), {}, (), [row, row])


def test_summary_reports_success_rate_failures_and_qc_quantiles():
    table = _table()
    summary = table.summary()
    assert summary["pairs"] == 4 and summary["valid"] == 2
    np.testing.assert_allclose(summary["success_rate"], 0.5)
    assert summary["status_counts"] == {"ok": 2, "too_few_inliers": 1, "no_sparse_depth": 1}
    inliers = summary["qc_of_valid_pairs"]["num_inliers"]  # over the valid pairs only: 40 and 20
    np.testing.assert_allclose([inliers["median"], inliers["p10"], inliers["max"]], [30.0, 22.0, 40.0])
    text = table.format_summary()
    assert "valid 2 (50.0 %)" in text and "too_few_inliers" in text and "num_inliers" in text


def test_fingerprint_depends_on_the_frame_list_and_its_order():
    a = DatasetId.of("/x/synth", "train", KEYS)
    assert a == DatasetId.of("/y/synth/", "train", list(KEYS))
    assert a.fingerprint != DatasetId.of("/x/synth", "train", KEYS[::-1]).fingerprint
    assert a.name == "synth" and a.num_frames == 3
