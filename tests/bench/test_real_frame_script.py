"""benchmarks/real_frame.py on a frame the test writes in scikit-image's layout: a quick run reports every method
against linear interpolation and the frame's statistics; a missing frame is a clear error and writes nothing.
(The reading, the stereo geometry and the crop are jaxdc.data.middlebury's: tests/data/test_middlebury.py.)"""

import json

import cv2
import numpy as np
import pytest
from benchmark_scripts import load_benchmark_script

from jaxdc.data import middlebury
from jaxdc.pretrained import SHIPPED_MODELS


@pytest.fixture(scope="module")
def script():
    return load_benchmark_script("real_frame.py")


def write_frame(folder):
    """scikit-image's three files: a colour ramp in both views and a slanted plane's disparity with a hole."""
    folder.mkdir()
    h, w = middlebury.SKIMAGE_SHAPE
    x = np.arange(w)[None, :].repeat(h, 0)
    image = np.stack([x / w * 255, np.full((h, w), 90.0), (np.arange(h)[:, None] / h * 255).repeat(w, 1)], -1)
    for name in middlebury.SKIMAGE_FILES[:2]:
        cv2.imwrite(str(folder / name), np.uint8(np.round(image))[..., ::-1])
    disparity = 40.0 + 0.02 * np.arange(w)[None, :] + 0.01 * np.arange(h)[:, None]
    disparity[100:140, 200:260] = np.inf
    np.savez(folder / middlebury.SKIMAGE_FILES[2], np.float32(disparity))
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
    stats = size["statistics"]
    assert 0.95 < stats["valid_fraction"] < 1 and 2.0 < stats["depth_percentiles_m"]["50"] < 4.0
    assert stats["photometric_pixels"] > 0 and stats["photometric_true_depth"] >= 0
    poses = size["poses"]
    assert poses["pairs"] == 2 and 0 <= poses["valid"] <= 2 and len(poses["statuses"]) == 2
    assert poses["baseline_m"] == pytest.approx(middlebury.SKIMAGE_MOTORCYCLE.baseline_m)
    markdown = (out / "real_frame.md").read_text()
    assert "| Linear interpolation |" in markdown and "MAE / linear" in markdown and "SIFT keypoints" in markdown
    assert report["figure"] is None or (out / report["figure"]).is_file()


def test_a_missing_frame_is_an_error_and_writes_nothing(script, tmp_path, capsys):
    assert script.main(["--data", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")]) == 2
    assert "motorcycle_disp.npz: file not found" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
