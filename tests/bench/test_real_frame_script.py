"""benchmarks/real_frame.py on frames the test writes in scikit-image's layout and in RPX's: a quick run reports
every method against linear interpolation and the frame's statistics (RPX's with the pose stage's estimate in place
of the pose it lacks, or none where the stage refuses); a missing frame is a clear error and writes nothing.
(The reading, the stereo geometry and the crop: tests/data/test_middlebury.py and tests/data/test_rpx.py.)"""

import json

import cv2
import numpy as np
import pytest
from benchmark_scripts import load_benchmark_script

from jaxdc.data import middlebury, rpx
from jaxdc.poses import estimate as pose_estimate
from jaxdc.pretrained import SHIPPED_MODELS


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("real_frame.py")


def ramp_image(h, w):
    """(h,w,3) uint8 BGR: red rising to the right, blue rising downwards, green constant."""
    x = np.arange(w)[None, :].repeat(h, 0)
    image = np.stack([x / w * 255, np.full((h, w), 90.0), (np.arange(h)[:, None] / h * 255).repeat(w, 1)], -1)
    return np.uint8(np.round(image))[..., ::-1]


def write_frame(folder):
    """scikit-image's three files: a colour ramp in both views and a slanted plane's disparity with a hole."""
    folder.mkdir()
    h, w = middlebury.SKIMAGE_SHAPE
    for name in middlebury.SKIMAGE_FILES[:2]:
        cv2.imwrite(str(folder / name), ramp_image(h, w))
    disparity = 40.0 + 0.02 * np.arange(w)[None, :] + 0.01 * np.arange(h)[:, None]
    disparity[100:140, 200:260] = np.inf
    np.savez(folder / middlebury.SKIMAGE_FILES[2], np.float32(disparity))
    return folder


def write_rpx_frame(folder):
    """RPX's three files: a colour ramp in the view and the next frame, a slanted plane's depth with a hole."""
    folder.mkdir()
    h, w = rpx.SHAPE
    for name in rpx.FILES[:2]:
        cv2.imwrite(str(folder / name), ramp_image(h, w))
    depth = 1.5 + 0.002 * np.arange(w)[None, :] + 0.001 * np.arange(h)[:, None]
    depth[100:140, 200:260] = 0.0
    cv2.imwrite(str(folder / rpx.FILES[2]), rpx.encode_colour_depth(depth)[..., ::-1])
    return folder


def test_quick_run_reports_every_method_against_linear_interpolation(script, tmp_path):
    data = write_frame(tmp_path / "frame")
    out = tmp_path / "out"
    assert script.main(["--quick", "--data", str(data), "--out", str(out),
                        "--checkpoint", SHIPPED_MODELS["furnished"]]) == 0
    report = json.loads((out / "real_frame.json").read_text())
    (size,) = report["sizes"]
    assert (size["height"], size["width"]) == (24, 32)
    methods = {r["method"]: r for r in size["results"]}
    assert {script.LINEAR, "Ours (shipped furnished model)"} <= set(methods)
    assert all(r["num_images"] == 2 and np.isfinite(r["metrics"]["rmse"]) for r in size["results"])
    # The plane is smooth, so interpolating 500 of its 768 pixels must be nearly exact: the data reached the metrics.
    assert methods[script.LINEAR]["metrics"]["rest_mae"] < 0.01
    # Each ratio to linear interpolation comes with its interval over the two draws, from the draws' own metrics.
    assert methods[script.LINEAR]["ratio_to_linear"] == {"mae": [1.0, 1.0, 1.0], "rmse": [1.0, 1.0, 1.0]}
    for r in size["results"]:
        ratio, low, high = r["ratio_to_linear"]["mae"]
        assert low <= ratio <= high and len(r["per_draw"]["mae"]) == 2
        assert ratio == pytest.approx(r["metrics"]["mae"] / methods[script.LINEAR]["metrics"]["mae"])
    stats = size["statistics"]
    assert 0.95 < stats["valid_fraction"] < 1 and 2.0 < stats["depth_percentiles_m"]["50"] < 4.0
    assert stats["photometric_pixels"] > 0 and stats["photometric_true_depth"] >= 0
    poses = size["poses"]
    assert poses["pairs"] == 2 and 0 <= poses["valid"] <= 2 and len(poses["statuses"]) == 2
    assert poses["baseline_m"] == pytest.approx(middlebury.SKIMAGE_MOTORCYCLE.baseline_m)
    markdown = (out / "real_frame.md").read_text()
    assert "| Linear interpolation |" in markdown and "MAE / linear" in markdown and "SIFT keypoints" in markdown
    assert "1.000 [1.000, 1.000]" in markdown and "90% interval over the draws" in markdown
    assert report["figure"] is None or (out / report["figure"]).is_file()


def test_draws_and_sizes_reach_the_run(script, tmp_path):
    out = tmp_path / "out"
    assert script.main(["--quick", "--draws", "3", "--sizes", "30x40", "--data", str(write_frame(tmp_path / "frame")),
                        "--out", str(out), "--checkpoint", SHIPPED_MODELS["furnished"]]) == 0
    report = json.loads((out / "real_frame.json").read_text())
    (size,) = report["sizes"]
    assert report["settings"]["draws"] == 3 and (size["height"], size["width"]) == (30, 40)
    assert all(r["num_images"] == 3 and len(r["per_draw"]["rmse"]) == 3 for r in size["results"])
    assert "--quick --draws 3 --sizes 30x40" in (out / "real_frame.md").read_text()


@pytest.mark.parametrize("argument, message", [(["--draws", "1"], "--draws must be at least 2"),
                                               (["--sizes", "96x128,12x16"], "sides of at least 16"),
                                               (["--sizes", "96by128"], "expected sizes as HxW")])
def test_too_few_draws_or_a_malformed_size_is_refused(script, tmp_path, capsys, argument, message):
    with pytest.raises(SystemExit):
        script.main(argument + ["--out", str(tmp_path / "out")])
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_missing_frame_is_an_error_and_writes_nothing(script, tmp_path, capsys):
    assert script.main(["--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")]) == 2
    assert "motorcycle_disp.npz: file not found" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("accepted", [True, False])
def test_quick_rpx_run_warps_the_next_frame_by_the_estimated_pose(script, tmp_path, monkeypatch, accepted):
    # The pose stage stands in for itself with a fixed answer: what is checked is that its estimate, not a true
    # pose the data lacks, moves the next frame, and that a refused pair leaves the contrast out (no crash).
    T = np.eye(4)
    T[0, 3] = 0.03
    estimate = pose_estimate.PoseEstimate(T if accepted else np.eye(4), accepted, {"status": "ok" if accepted
                                                                                    else "too_few_matches"})
    monkeypatch.setattr(script, "estimate_relative_pose", lambda *args: estimate)
    out = tmp_path / "out"
    assert script.main(["--frame", "rpx", "--quick", "--data", str(write_rpx_frame(tmp_path / "frame")), "--out",
                        str(out), "--checkpoint", SHIPPED_MODELS["furnished"]]) == 0
    report = json.loads((out / "real_frame.json").read_text())
    (size,) = report["sizes"]
    methods = {r["method"]: r for r in size["results"]}
    assert methods[script.LINEAR]["metrics"]["rest_mae"] < 0.01  # the decoded plane reached the metrics
    stats, poses = size["statistics"], size["poses"]
    assert 1.4 < stats["depth_percentiles_m"]["50"] < 2.6 and stats["photometric_pose"] == "estimated"
    assert poses["kind"] == "estimate" and poses["baseline_m"] is None and poses["valid"] == (2 if accepted else 0)
    if accepted:
        assert stats["photometric_pixels"] > 0 and stats["photometric_true_depth"] >= 0
        assert poses["translation_estimate_m_median"] == pytest.approx(0.03)
    else:
        assert stats["photometric_true_depth"] is None and stats["photometric_pixels"] == 0
    markdown = (out / "real_frame.md").read_text()
    assert "RPX scene049" in markdown and "--frame rpx" in markdown and "translation estimated" in markdown
    assert "no true pose to compare with" in markdown and "rpx_benchmark " in markdown


def test_a_missing_rpx_frame_is_an_error_and_writes_nothing(script, tmp_path, capsys):
    assert script.main(["--frame", "rpx", "--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")]) == 2
    assert "scene049-rgb.png: file not found" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
