import numpy as np
import pytest

from jaxdc.eval.edge_errors import KINDS, ErrorKinds, error_kinds, error_kinds_markdown
from jaxdc.eval.metrics import EdgeBand, get_protocol

RIGHT, OTHER, BETWEEN, BEYOND = range(4)


def _two_planes(height=5, width=12):
    """True depth 1 m left of column 6, 3 m from it on."""
    return np.where(np.arange(width) < 6, 1.0, 3.0) * np.ones((height, 1))


def test_each_kind_is_told_apart_by_the_window_truth():
    gt = _two_planes()
    depth = gt.copy()
    depth[1, 5] = 3.0  # the edge drawn one pixel too far left: the far plane, which its window sees
    depth[2, 5] = 2.0  # a mixed depth between the planes
    depth[3, 5] = 5.0  # beyond both planes
    depth[2, 0] = 3.0  # the far plane's depth, but 6 px from it: its 3 x 3 window sees only the near plane
    depth[2, 8] = 3.1  # within 5 % of its own truth
    valid = np.ones(gt.shape, bool)
    kinds = error_kinds(depth, gt, valid, radius=1)
    assert kinds[1, 5] == OTHER and kinds[2, 5] == BETWEEN and kinds[3, 5] == BEYOND
    assert kinds[2, 0] == BEYOND and kinds[2, 8] == RIGHT
    assert np.all(kinds[depth == gt] == RIGHT)
    # Control: a window too small to see the far plane calls the misplaced pixel's error beyond (and the mixed
    # one's: its range is its own truth), a wide one sees the far plane from column 0 as well; dilation spaces
    # the window out the same way.
    assert error_kinds(depth, gt, valid, radius=0)[1, 5] == BEYOND
    assert error_kinds(depth, gt, valid, radius=0)[2, 5] == BEYOND
    assert error_kinds(depth, gt, valid, radius=6)[2, 0] == OTHER
    assert error_kinds(depth, gt, valid, radius=1, dilation=6)[2, 0] == OTHER
    # The tolerance decides "right": 3.1 is 3.3 % off its truth of 3.
    assert error_kinds(depth, gt, valid, radius=1, tolerance=0.02)[2, 8] != RIGHT


def test_pixels_without_truth_are_neither_scored_nor_seen_in_windows():
    gt = _two_planes()
    depth = gt.copy()
    depth[2, 5] = 3.0
    valid = np.ones(gt.shape, bool)
    valid[:, 6] = False  # the far plane's column next to the misplaced pixel has no truth
    kinds = error_kinds(depth, gt, valid, radius=1)
    assert np.all(kinds[:, 6] == -1)
    assert kinds[2, 5] == BEYOND  # its window's only far-plane pixels lost their truth


def test_error_kinds_pools_counts_and_squared_errors_per_region_and_kind():
    gt = _two_planes(height=8, width=16)
    depth = gt.copy()
    depth[:, 5] = 3.0  # the edge one column too far left
    depth[:, 4] = 2.0  # and a blurred column before it
    band = EdgeBand(threshold=0.1, radius=1)
    kinds = ErrorKinds(get_protocol("synthetic"), band, radius=2, dilation=1, tolerance=0.05,
                       labels=["input", "truth"])
    kinds.add_batch({"input": depth[None, ..., None], "truth": gt[None, ..., None]}, gt[None, ..., None])
    record = kinds.record()
    rows = {(row["region"], row["kind"]): row for row in record["rows"]}
    assert [row["kind"] for row in record["rows"]] == list(KINDS + ("all",)) * 2
    # The band: columns 4-7 (within 1 px of the jump between columns 5 and 6), 8 rows each.
    assert rows["edge band", "all"]["pixels"] == 32 and rows["rest", "all"]["pixels"] == 8 * 16 - 32
    assert rows["edge band", "other surface"]["pixels"] == 8 and rows["edge band", "between"]["pixels"] == 8
    assert rows["edge band", "right surface"]["pixels"] == 16
    # Pooled RMSE: sqrt of mean squared error over the kind's pixels; shares of the input's squared error.
    np.testing.assert_allclose(rows["edge band", "other surface"]["rmse"]["input"], 2.0, rtol=1e-12)
    np.testing.assert_allclose(rows["edge band", "between"]["rmse"]["input"], 1.0, rtol=1e-12)
    np.testing.assert_allclose(rows["edge band", "all"]["rmse"]["input"], np.sqrt((8 * 4 + 8 * 1) / 32), rtol=1e-12)
    np.testing.assert_allclose(rows["edge band", "other surface"]["error_share"], 0.8, rtol=1e-12)
    assert rows["edge band", "other surface"]["rmse"]["truth"] == 0.0
    assert rows["rest", "between"]["pixels"] == 0 and rows["rest", "between"]["rmse"]["input"] is None
    # Control: the same image with the input right everywhere puts every pixel in "right surface".
    right = ErrorKinds(get_protocol("synthetic"), band, 2, 1, 0.05, ["input"])
    right.add({"input": gt}, gt)
    assert all(row["pixels"] == 0 for row in right.record()["rows"] if row["kind"] not in ("right surface", "all"))
    text = error_kinds_markdown(record, "m")
    assert "| edge band | other surface | 8 (25.0 %) | 80.0 % | 2.0000 | 0.0000 |" in text
    assert "| rest | between | 0 (0.0 %) | – | – | – |" in text


@pytest.mark.parametrize("protocol", ["synthetic", "void"])
def test_rmse_is_in_the_protocols_unit_and_its_range_decides_validity(protocol):
    gt = _two_planes()
    depth = gt + 0.5
    kinds = ErrorKinds(get_protocol(protocol), EdgeBand(), 1, 1, 0.05, ["input"])
    kinds.add({"input": depth}, gt)
    rows = {(row["region"], row["kind"]): row for row in kinds.record()["rows"]}
    expected = 0.5 * get_protocol(protocol).depth_scale
    np.testing.assert_allclose(rows["edge band", "all"]["rmse"]["input"], expected, rtol=1e-9)
