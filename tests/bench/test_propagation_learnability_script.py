"""benchmarks/propagation_learnability.py: its scenes, and a smoke run that trains every variant and the width rows."""

import json

import numpy as np
import pytest
from benchmark_scripts import load_benchmark_script


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("propagation_learnability.py")


def test_scenes_are_two_planes_blurred_and_the_side_channel_marks_the_near_one(script):
    data = script.scenes(3, 16, 24, 4, seed=0, side_channel=True)
    gt, d0, side = (np.asarray(data[key]) for key in ("gt", "d0", "guidance"))
    for image in range(3):
        depths = np.unique(gt[image])
        assert len(depths) == 2 and depths[0] < 2.5 < 3.5 < depths[1]
        np.testing.assert_array_equal(side[image, ..., 0] > 0, gt[image, ..., 0] == depths[0])
    # The blur mixes depths at the edge only: D0 is between the two planes and differs from the truth somewhere.
    assert np.all(d0 >= gt.min() - 1e-5) and np.all(d0 <= gt.max() + 1e-5) and np.abs(d0 - gt).max() > 0.5
    noise = np.asarray(script.scenes(3, 16, 24, 4, seed=0, side_channel=False)["guidance"])
    assert np.abs(noise).max() < 1.0  # noise of std 0.1 only: no side channel
    # "shift": every D0 on one of the two true planes, the near plane grown into the far one (never the other way).
    shifted = np.asarray(script.scenes(3, 16, 24, 4, seed=0, side_channel=True, d0_error="shift")["d0"])
    for image in range(3):
        near, far = np.unique(gt[image])
        assert set(np.unique(shifted[image])) == {near, far}
        assert np.all(shifted[image][gt[image] == near] == near) and np.sum(shifted[image] != gt[image]) > 0


def test_quick_run_trains_every_variant_and_writes_both_files(script, tmp_path):
    assert script.main(["--quick", "--out", str(tmp_path)]) == 0
    with open(tmp_path / "propagation_learnability.json") as f:
        result = json.load(f)["result"]
    variants = result["variants"]
    assert [(v["d0_error"], v["neighbours"], v["guidance"]) for v in variants] == list(script.VARIANTS)
    for v in variants:
        if (v["d0_error"], v["neighbours"]) == ("shift", "3-D"):
            # A pixel's 8 nearest in 3-D lie on its own D0 plane (but where its window holds fewer than 8 of that
            # plane), so the reach, the untrained and the trained depths are D0's to 0.5 % (the 2-D set repairs
            # ~20 % of the same D0 in this run), and the loss has almost nothing to follow.
            for key in ("one_step_reach_rmse", "untrained_rmse", "trained_rmse"):
                np.testing.assert_allclose(v[key], v["d0_rmse"], rtol=5e-3)
        else:
            assert v["train_loss_last"] < v["train_loss_first"]  # training moved the parameters downhill
        same_d0 = next(w for w in variants if w["d0_error"] == v["d0_error"])
        assert v["d0_rmse"] == same_d0["d0_rmse"]  # the same evaluation scenes
    # With the side channel, the 3-D propagation's trained error is below its untrained error (the same initial
    # parameters: an untrained network would equal it) and below D0's.
    three_d_side = variants[0]
    assert three_d_side["trained_rmse"] < three_d_side["untrained_rmse"] < three_d_side["d0_rmse"]
    # The shifted edge is within the 2-D set's reach: there the propagation does move D0 (the control of the 3-D
    # rows' 0.5 % above).
    shift_2d = next(v for v in variants if (v["d0_error"], v["neighbours"], v["guidance"]) == ("shift", "2-D", "side"))
    assert shift_2d["trained_rmse"] < 0.95 * shift_2d["d0_rmse"]
    assert "| blur | 3-D | side |" in (tmp_path / "propagation_learnability.md").read_text()
    # The width rows: every width once, in order, the main table's width being that table's own run.
    widths = result["blur_widths"]
    assert [w["blur_px"] for w in widths] == sorted(script.WIDER_BLURS_PX + (script.BLUR_PX,))
    assert next(w for w in widths if w["blur_px"] == script.BLUR_PX) == next(
        v for v in variants if (v["d0_error"], v["neighbours"], v["guidance"]) == ("blur", "3-D", "noise"))
    assert all(w["d0_rmse"] < v["d0_rmse"] for w, v in zip(widths, widths[1:]))  # wider blur, larger D0 error
    # The kinds: a blur makes mixed depths and never a depth on the other plane; a shift does only that.
    kinds = {row["d0"]: row["kinds"] for row in result["d0_kinds"]}
    for name, row in kinds.items():
        np.testing.assert_allclose(sum(k["pixel_share"] for k in row.values()), 1.0, rtol=1e-9)
        assert row["other surface"]["pixel_share"] == 0 if name.startswith("blur") else row["between"]["pixel_share"] == 0
    assert kinds["shift 2 px"]["other surface"]["error_share"] == 1.0 and kinds["blur 1 px"]["between"]["pixel_share"] > 0
    assert "## D0's error by kind" in (tmp_path / "propagation_learnability.md").read_text()
